"""What the latent noise of evaluation changes: each run's last checkpoint evaluated with z
sampled around its component's mean (noise 1, as the recipe trains) and with the mean itself (0).

The policy input "sample" reads z = mean + noise * std * eps of a component drawn from the
posterior, with eps drawn once per episode. The component draw breaks the mirror symmetry; the
Gaussian offset moves the goal the policy heads for by a std-sized amount for the whole episode.
Both evaluations of a run draw the same random numbers (the same components, the same eps), so
they differ by the offset alone. Per run and split: the mean score at each noise and the tasks
that change most.

    python benchmarks/probes/eval_latent_noise.py RUN_DIR ... [--noise 1 0] [--out FILE]
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

from stable_metarl.algorithms.runner import load_experiment
from stable_metarl.utils.io import atomic_write_json


def evaluate_at(run_dir: Path, noise: float) -> dict:
    exp = load_experiment(run_dir)  # the checkpoint's random state: every noise draws the same
    exp.cfg.train.eval_latent_noise = noise
    results, _ = exp.evaluate()
    return {split: [float(s) for s in r["scores"]] for split, r in results.items()}


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("run_dirs", nargs="+", type=Path)
    parser.add_argument("--noise", nargs="+", type=float, default=[1.0, 0.0])
    parser.add_argument("--out", type=Path, default=None)
    args = parser.parse_args(argv)
    if any(n < 0 for n in args.noise):
        raise SystemExit(f"--noise {args.noise}: expected values >= 0")
    runs = []
    for run_dir in args.run_dirs:
        scores = {f"{n:g}": evaluate_at(run_dir, n) for n in args.noise}
        first, *rest = args.noise
        row = {"run": "/".join(run_dir.parts[-3:]), "splits": {}}  # env/method/seed in a suite's runs
        for split in scores[f"{first:g}"]:
            means = {k: float(np.mean(v[split])) for k, v in scores.items()}
            base = np.array(scores[f"{first:g}"][split])
            changes = {f"{n:g}": np.array(scores[f"{n:g}"][split]) - base for n in rest}
            row["splits"][split] = {"mean_score": means, "task_scores": {k: v[split] for k, v in scores.items()}}
            print(
                f"{row['run']}  {split:4s} "
                + "  ".join(f"noise {k}: {m:.3f}" for k, m in means.items())
                + "".join(f"  (largest task change at {k}: {c[np.argmax(np.abs(c))]:+.2f})" for k, c in changes.items())
            )
        runs.append(row)
    summary = {}
    for n in args.noise[1:]:
        diffs = [
            r["splits"][s]["mean_score"][f"{n:g}"] - r["splits"][s]["mean_score"][f"{args.noise[0]:g}"]
            for r in runs
            for s in r["splits"]
        ]
        summary[f"{n:g}"] = {
            "splits": len(diffs),
            "higher": int(sum(d > 0 for d in diffs)),
            "lower": int(sum(d < 0 for d in diffs)),
            "median_change": float(np.median(diffs)),
            "min_change": float(np.min(diffs)),
            "max_change": float(np.max(diffs)),
        }
        print(f"noise {n:g} against {args.noise[0]:g}: {summary[f'{n:g}']}")
    if args.out is not None:
        atomic_write_json(args.out, {"noise": args.noise, "summary": summary, "runs": runs})
    return 0


if __name__ == "__main__":
    sys.exit(main())
