"""Where the time of a STABLE epoch goes, measured in one run.

Writes benchmarks/results/train_throughput.json: collection env-steps/s with 100 parallel Toy1D
tasks (encoder and policy inference included), SAC updates/s, ELBO steps/s, the share of epoch
time spent in each, and the wall clock of one epoch at the reference code's per-epoch work
(100 tasks x 200 transitions, 128 ELBO steps, 2048 SAC steps, equivariant, 300-wide SAC nets).
The reference code takes about 8 500 s for such an epoch on this kind of machine
(shared/reference/anchors.md).

    python benchmarks/bench_train.py [--sac-steps 2048] [--elbo-steps 128]
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
import time
from pathlib import Path

import torch

from stable_metarl.algorithms.stable import StableExperiment
from stable_metarl.collection import rollout
from stable_metarl.config import ExperimentConfig, apply_overrides
from stable_metarl.utils.io import strict_dumps

RESULTS = Path(__file__).parent / "results" / "train_throughput.json"


def measure(sac_steps: int, elbo_steps: int, repeats: int) -> dict:
    cfg = apply_overrides(
        ExperimentConfig(),
        {"train.tasks_per_epoch": 100, "sac.hidden": 300, "env.num_train_tasks": 100, "train.buffer_episodes": 400},
    )
    exp = StableExperiment(cfg)
    tasks = exp.train_tasks
    collect = []
    for _ in range(repeats):
        t = time.perf_counter()
        ro = rollout(exp.agent, exp.agent.belief(exp.collector_env), exp.collector_env, tasks, deterministic=False)
        collect.append(time.perf_counter() - t)
        exp.replay.add(ro.obs, ro.act, ro.rew, ro.next_obs, torch.arange(100), ro.enc, ro.noise)
    steps = 100 * exp.collector_env.horizon
    t = time.perf_counter()
    for _ in range(elbo_steps):
        exp.elbo.step(exp.replay)
    elbo_s = time.perf_counter() - t
    t = time.perf_counter()
    exp.relabel()
    relabel_s = time.perf_counter() - t
    t = time.perf_counter()
    for _ in range(sac_steps):
        exp.agent.sac.update(exp.sac_batch())
    sac_s = time.perf_counter() - t
    collect_s = statistics.median(collect)
    epoch_s = collect_s + elbo_s + relabel_s + sac_s
    return {
        "collect_env_steps_per_s": steps / collect_s,
        "collect_spread_s": max(collect) - min(collect),
        "elbo_steps_per_s": elbo_steps / elbo_s,
        "sac_updates_per_s": sac_steps / sac_s,
        "epoch_s_reference_work": epoch_s,
        "epoch_s_scaled_to_2048_sac_128_elbo": collect_s
        + relabel_s
        + elbo_s * 128 / elbo_steps
        + sac_s * 2048 / sac_steps,
        "share": {
            "collect": collect_s / epoch_s,
            "elbo": elbo_s / epoch_s,
            "relabel": relabel_s / epoch_s,
            "sac": sac_s / epoch_s,
        },
        "sac_steps": sac_steps,
        "elbo_steps": elbo_steps,
    }


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--sac-steps", type=int, default=2048)
    parser.add_argument("--elbo-steps", type=int, default=128)
    parser.add_argument("--repeats", type=int, default=3)
    args = parser.parse_args(argv)
    torch.manual_seed(0)
    out = measure(args.sac_steps, args.elbo_steps, args.repeats)
    out.update({"torch_threads": torch.get_num_threads(), "cpu_count": os.cpu_count(), "reference_epoch_s": 8500})
    RESULTS.parent.mkdir(parents=True, exist_ok=True)
    tmp = RESULTS.with_suffix(".tmp")
    tmp.write_text(strict_dumps(out, indent=2))
    os.replace(tmp, RESULTS)
    print(strict_dumps(out, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
