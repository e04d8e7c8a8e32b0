"""Does the posterior carry the task parameter? ELBO steps alone on a preset's warm-up data.

Collects a preset's warm-up epochs, then runs ELBO steps on that fixed buffer. Every ``--every``
steps it prints the state and reward decoders' errors and, after t steps of every stored episode,
how much of the task parameter (cheetah-vel's v*, Toy1D's goal) a read-out of the posterior
explains: R^2 on held-out tasks of a nearest-neighbour fit on (q, q*mean) per mixture component,
trained on the other half of the tasks. 1: the posterior names the task; 0 or below: nothing.
The read-out needs many episodes per mixture component: with a symmetry group's orbit of
components (Toy2D's four) and a warm-up buffer of 100 episodes it reads nothing even where the
reconstruction is good, so there a low R^2 is no evidence (decode the goal instead, as
``toy2d_goal_precision.py`` does).

    python benchmarks/probes/task_inference_probe.py PRESET [key=value ...] [--steps 1200] [--every 200] [--out FILE]
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np
import torch
from elbo_fit import warmup_experiment  # a sibling probe (run as python benchmarks/probes/...)

from stable_metarl.algorithms.stable import StableExperiment
from stable_metarl.config import parse_overrides
from stable_metarl.utils.io import atomic_write_text, strict_dumps

#: steps of the episode after which the posterior is read
READ_STEPS = (1, 5, 20, 100, 200)


def posterior_features(probs: np.ndarray, means: np.ndarray) -> np.ndarray:
    """(N, CK), (N, CK, n) -> (N, F): each component's probability and q * mean per latent axis."""
    return np.concatenate([probs, (probs[..., None] * means).reshape(len(probs), -1)], axis=1)


def heldout_r2(features: np.ndarray, targets: np.ndarray, task_ids: np.ndarray, k: int = 5) -> float:
    """R^2, averaged over the target's axes, of a k-nearest-neighbour read-out (standardised
    features) fitted on the even tasks and scored on the odd ones, and back: two folds by task,
    so a read-out cannot memorise an episode's task, and its predictions stay within the
    targets' range whatever the latent's scale."""
    folds = task_ids % 2 == 0
    x = (features - features.mean(0)) / (features.std(0) + 1e-8)
    residual = total = 0.0
    for train in (folds, ~folds):
        test = ~train
        dist = ((x[test][:, None] - x[train][None]) ** 2).sum(-1)
        nearest = np.argsort(dist, axis=1)[:, :k]
        pred = targets[train][nearest].mean(1)
        residual += float(((pred - targets[test]) ** 2).sum(0).mean())
        total += float(((targets[test] - targets[test].mean(0)) ** 2).sum(0).mean())
    return 1.0 - residual / max(total, 1e-12)


@torch.no_grad()
def task_r2(exp: StableExperiment, steps=READ_STEPS) -> dict[str, float]:
    """Held-out R^2 of the task parameter from the posterior after each of ``steps`` steps."""
    replay, agent = exp.replay, exp.agent
    steps = [t for t in steps if t <= replay.horizon]
    rows = torch.arange(replay.size)
    times = torch.tensor(steps).expand(replay.size, -1)
    agent.encoder.eval()
    post = agent.posterior_at(replay, rows, times)
    agent.encoder.train()
    probs = post.probs.flatten(-2).cpu().numpy()  # (N, S, CK)
    means = post.means.flatten(-3, -2).cpu().numpy()  # (N, S, CK, n)
    task_ids = replay.task_id[: replay.size].cpu().numpy()
    targets = np.stack([np.asarray(exp.train_tasks[int(i)].target, dtype=np.float64) for i in task_ids])
    return {
        f"task_r2_t{t}": heldout_r2(posterior_features(probs[:, j], means[:, j]), targets, task_ids)
        for j, t in enumerate(steps)
    }


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("preset")
    parser.add_argument("overrides", nargs="*", metavar="KEY=VALUE")
    parser.add_argument("--steps", type=int, default=1200)
    parser.add_argument("--every", type=int, default=200)
    parser.add_argument("--out", type=Path)
    args = parser.parse_args(argv)
    overrides = parse_overrides(args.overrides)
    exp = warmup_experiment(args.preset, overrides)  # every ELBO step below runs on its fixed buffer
    rows, t0 = [], time.perf_counter()
    for step in range(1, args.steps + 1):
        stats = exp.elbo.step(exp.replay)
        if step % args.every == 0:
            row = {"elbo_step": step, **{k.removeprefix("elbo/"): v for k, v in stats.items()}, **task_r2(exp)}
            rows.append(row)
            print("  ".join(f"{k} {v:.3f}" if isinstance(v, float) else f"{k} {v}" for k, v in row.items()))
            print(f"  ({time.perf_counter() - t0:.0f} s)", flush=True)
    if args.out:
        record = {"preset": args.preset, "overrides": overrides, "episodes": exp.replay.size, "rows": rows}
        atomic_write_text(args.out, strict_dumps(record) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
