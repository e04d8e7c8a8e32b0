"""Per-task scores of finished Toy1D runs: where the task-mean score is lost.

The normalised score of a goal near 0 is unbounded below (standing still costs little there, so
a detour costs many times the oracle's gap), so a few small goals can decide a run's task mean.
For every finished run in runs/bench_<name>/<group>/seed*, this evaluates the final policy once
more (torch seeded, so the first-step latent sample is reproducible) and reports the task mean,
the median and the interquartile mean over seeds x tasks with a 95 % stratified-bootstrap CI,
and the mean score per goal-size bucket. Writes benchmarks/results/<name>_task_scores.json.

    python benchmarks/toy1d_task_scores.py [--name toy1d] [--groups declared trivial]
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np
import torch

from stable_metarl.algorithms.runner import load_experiment
from stable_metarl.eval.metrics import iqm, stratified_bootstrap_ci
from stable_metarl.utils.io import atomic_write_text

HERE = Path(__file__).parent
BUCKETS = [(0.0, 3.0), (3.0, 8.0), (8.0, 25.0)]


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--name", default="toy1d")
    parser.add_argument("--groups", nargs="+", default=["declared", "trivial"])
    args = parser.parse_args(argv)
    out: dict = {"name": args.name, "groups": {}}
    for group in args.groups:
        runs = sorted((HERE.parent / "runs" / f"bench_{args.name}" / group).glob("seed*"))
        runs = [r for r in runs if (r / "summary.json").exists()]
        if not runs:
            continue
        per_split: dict[str, dict] = {"test": {"scores": [], "goals": []}, "ood": {"scores": [], "goals": []}}
        for rd in runs:
            torch.manual_seed(0)
            exp = load_experiment(rd)
            results, _ = exp.evaluate()
            for split in ("test", "ood"):
                per_split[split]["scores"].append(results[split]["scores"])
                per_split[split]["goals"].append([float(t.target[0]) for t in exp.eval_tasks[split]])
        g_out = {"seeds": [r.name for r in runs]}
        for split, d in per_split.items():
            s, g = np.array(d["scores"]), np.abs(np.array(d["goals"]))
            lo, hi = stratified_bootstrap_ci(s)
            g_out[split] = {
                "task_mean_per_seed": s.mean(1).round(4).tolist(),
                "median_of_task_means": float(np.median(s.mean(1))),
                "median_over_seeds_and_tasks": float(np.median(s)),
                "iqm": iqm(s),
                "iqm_ci95": [lo, hi],
                "mean_by_goal_size": {
                    f"|g| in ({a}, {b}]": float(s[(g > a) & (g <= b)].mean())
                    for a, b in BUCKETS
                    if ((g > a) & (g <= b)).any()
                },
            }
        out["groups"][group] = g_out
        print(group, json.dumps({k: v for k, v in g_out.items() if k != "seeds"}, indent=1))
    atomic_write_text(HERE / "results" / f"{args.name}_task_scores.json", json.dumps(out, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
