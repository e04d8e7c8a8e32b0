"""Does the inference model fit the warm-up data? ELBO steps alone, no policy learning.

Collects a preset's warm-up epochs (held random actions, as in training), then runs ELBO steps
on that fixed buffer and prints the reconstruction and KL terms. Comparing ``env.group=declared``
with ``env.group=trivial`` separates a capacity or symmetry problem of the equivariant encoder
from one of the RL loop (how the Toy2D preset's encoder width was chosen). With several
task channels it also prints q(c) per task family over the buffer's second half-episodes, and
the separation (1 = each family its own channel, 1/C = none), as the suite does for Toy1D-multi.

    python benchmarks/probes/elbo_fit.py PRESET [key=value ...] [--steps 1200] [--every 200]
"""

from __future__ import annotations

import argparse
import sys
import time

import numpy as np
import torch

from stable_metarl.algorithms.stable import StableExperiment
from stable_metarl.config import apply_overrides, load_preset, parse_overrides
from stable_metarl.eval.channels import channel_probabilities


@torch.no_grad()
def channel_report(exp: StableExperiment, every: int = 10) -> str:
    """q(c) per family at every ``every``-th step of each stored episode (second half, as the suite)."""
    replay, agent = exp.replay, exp.agent
    C = agent.spaces.num_channels
    rows = torch.arange(replay.size)
    times = torch.arange(every, replay.horizon + 1, every).expand(replay.size, -1)
    agent.encoder.eval()
    probs = agent.posterior_at(replay, rows, times).probs.flatten(-2).numpy()  # (N, M, C*K)
    agent.encoder.train()
    families = np.array([exp.train_tasks[int(i)].family for i in replay.task_id[: replay.size]])
    table, sep = channel_probabilities(probs, families, C, from_step=probs.shape[1] // 2)
    fams = "  ".join(f"family {f}: q(c)=" + "/".join(f"{q:.2f}" for q in qs) for f, qs in table.items())
    return f"{fams}  separation {sep:.2f}"


def warmup_experiment(preset: str, overrides: dict) -> StableExperiment:
    """A preset's experiment after its warm-up epochs, which only collect (no ELBO step, no SAC
    update): the fixed buffer the ELBO steps of a probe then run on."""
    fixed = {"train.threads": 1, "train.recon_steps": 0, "train.policy_steps": 0, "train.initial_recon_steps": 0}
    cfg = apply_overrides(load_preset(preset), {**fixed, **overrides}).validate()
    exp = StableExperiment(cfg)
    for _ in range(cfg.train.initial_epochs):
        exp.run_epoch()
    return exp


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("preset")
    parser.add_argument("overrides", nargs="*", metavar="KEY=VALUE")
    parser.add_argument("--steps", type=int, default=1200)
    parser.add_argument("--every", type=int, default=200)
    args = parser.parse_args(argv)
    exp = warmup_experiment(args.preset, parse_overrides(args.overrides))
    cfg = exp.cfg
    t0 = time.perf_counter()
    for step in range(1, args.steps + 1):
        stats = exp.elbo.step(exp.replay)
        if step % args.every == 0:
            terms = "  ".join(f"{k.removeprefix('elbo/')} {v:7.3f}" for k, v in stats.items())
            print(f"{cfg.env.group:>8}  step {step:5d}  {terms}  ({time.perf_counter() - t0:.0f} s)", flush=True)
            if cfg.encoder.num_channels > 1:
                print(f"{'':>8}  {channel_report(exp)}", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
