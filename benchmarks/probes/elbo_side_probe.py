"""How many ELBO steps does the encoder need to infer the goal's side? No policy learning.

Collects a preset's warm-up epochs (as in training), then runs ELBO steps on that fixed buffer
and prints, every ``--every`` steps, the goal-inference probe (stable_metarl.eval.goal_inference)
on the buffer's own episodes: the posterior's probability on the true side and the decoded
goal's error after t transitions. Compares encoder settings in seconds instead of a whole run.

    python benchmarks/probes/elbo_side_probe.py PRESET [key=value ...] [--steps 800] [--every 100]
        [--out FILE]
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path
from types import SimpleNamespace

import torch

from stable_metarl.algorithms.stable import StableExperiment
from stable_metarl.config import apply_overrides, load_preset, parse_overrides
from stable_metarl.eval.goal_inference import goal_inference
from stable_metarl.utils.io import atomic_write_text, strict_dumps


@torch.no_grad()
def side_probe(exp: StableExperiment, rows: torch.Tensor, steps=(2, 5, 20, 200)) -> dict[str, float]:
    agent, replay = exp.agent, exp.replay
    times = torch.tensor(steps)[None].expand(rows.shape[0], -1)
    agent.encoder.eval()
    post = agent.posterior_at(replay, rows, times)
    agent.encoder.train()
    N, M, C, K, n = post.means.shape
    means, probs = post.means.reshape(N, M, C * K, n), post.probs.reshape(N, M, C * K)
    ro = SimpleNamespace(component_means=means, posterior_probs=probs)
    tasks = [exp.train_tasks[int(i)] for i in replay.task_id[rows]]
    out = goal_inference(agent, ro, tasks, steps=range(M))
    return {k.rsplit("_t", 1)[0] + f"_t{steps[int(k.rsplit('_t', 1)[1])]}": v for k, v in out.items()}


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("preset")
    parser.add_argument("overrides", nargs="*", metavar="KEY=VALUE")
    parser.add_argument("--steps", type=int, default=800)
    parser.add_argument("--every", type=int, default=100)
    parser.add_argument("--out", type=Path)
    args = parser.parse_intermixed_args(argv)
    fixed = {"train.threads": 1, "train.recon_steps": 0, "train.policy_steps": 0}
    cfg = apply_overrides(load_preset(args.preset), {**fixed, **parse_overrides(args.overrides)}).validate()
    exp = StableExperiment(cfg)
    for _ in range(cfg.train.initial_epochs):
        exp.run_epoch()
    rows = torch.arange(exp.replay.size)
    curve, t0 = [], time.perf_counter()
    for step in range(1, args.steps + 1):
        exp.elbo.step(exp.replay)
        if step % args.every == 0:
            probe = side_probe(exp, rows)
            curve.append({"step": step, **probe})
            print(
                f"step {step:5d}  "
                + "  ".join(f"{k} {v:.2f}" for k, v in probe.items())
                + f"  ({time.perf_counter() - t0:.0f} s)",
                flush=True,
            )
    if args.out:
        atomic_write_text(args.out, strict_dumps({"preset": args.preset, "overrides": args.overrides, "curve": curve}))
    return 0


if __name__ == "__main__":
    sys.exit(main())
