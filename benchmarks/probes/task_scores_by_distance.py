"""How much of a suite run's final score is lost on goals near the start, seed by seed.

An evaluation's score is the mean of its tasks' normalised scores. For a goal a few tenths from
the start, standing still is almost as good as the oracle, so the normaliser's gap is tiny and
any step taken to find out where the goal lies costs many times it. One such task can decide
whether a seed's mean crosses a threshold. From the suite's result files alone (each seed's
evaluation tasks are rebuilt from its stored config): per seed and split, every task's goal
distance from the start and final score, the mean and IQM, and the mean over the tasks at least
``--near`` from the start.

    python benchmarks/probes/task_scores_by_distance.py RESULTS_DIR --env toy2d --method stable \
        [--near 1.0] [--out FILE]
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

from stable_metarl.algorithms.experiment import task_pools
from stable_metarl.config import config_from_dict
from stable_metarl.envs.registry import make_env
from stable_metarl.eval.metrics import iqm
from stable_metarl.utils.io import atomic_write_text, strict_dumps


def goal_distance(task) -> float:
    """Distance of a goal task's target from the start (the origin)."""
    if getattr(task, "family_name", None) != "goal":
        raise ValueError(f"task {task!r}: expected a goal task (family_name 'goal'); this probe reads goal distances")
    return float(np.linalg.norm(np.asarray(task.target, dtype=np.float64)))


def seed_breakdown(result: dict, near: float) -> dict:
    cfg = config_from_dict(result["config"])
    _, eval_tasks = task_pools(cfg, make_env(cfg.env.name))
    out = {"seed": result["seed"]}
    for split, tasks in eval_tasks.items():
        scores = np.asarray(result[split]["task_scores"], dtype=np.float64)
        if len(scores) != len(tasks):
            raise ValueError(f"seed {result['seed']} {split}: {len(scores)} task scores but {len(tasks)} tasks")
        dist = np.array([goal_distance(t) for t in tasks])
        far = dist >= near
        order = np.argsort(dist)
        out[split] = {
            "mean": float(scores.mean()),
            "iqm": float(iqm(scores)),
            f"mean_at_least_{near:g}": float(scores[far].mean()) if far.any() else None,
            "tasks_nearer": int((~far).sum()),
            "tasks": [{"distance": float(dist[i]), "score": float(scores[i])} for i in order],
        }
    return out


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("results_dir", type=Path, help="a suite results folder (<env>/<method>/seed<S>.json)")
    parser.add_argument("--env", required=True)
    parser.add_argument("--method", required=True)
    parser.add_argument("--near", type=float, default=1.0, help="goals nearer the start than this are left out")
    parser.add_argument("--out", type=Path)
    args = parser.parse_args(argv)
    if args.near <= 0:
        parser.error(f"--near {args.near}: expected a distance > 0")
    files = sorted((args.results_dir / args.env / args.method).glob("seed*.json"))
    if not files:
        parser.error(f"no seed*.json under {args.results_dir / args.env / args.method}")
    seeds = [seed_breakdown(json.loads(f.read_text()), args.near) for f in files]
    for s in seeds:
        for split in ("test", "ood"):
            d = s[split]
            worst = sorted(d["tasks"], key=lambda t: t["score"])[:2]
            far = d[f"mean_at_least_{args.near:g}"]
            print(
                f"seed {s['seed']} {split}: mean {d['mean']:.3f}, IQM {d['iqm']:.3f}, "
                f"mean of goals >= {args.near:g} away {'-' if far is None else f'{far:.3f}'} "
                f"({d['tasks_nearer']} nearer); worst "
                + ", ".join(f"{t['score']:.2f} at {t['distance']:.2f}" for t in worst)
            )
    out = {"results_dir": str(args.results_dir), "env": args.env, "method": args.method, "near": args.near}
    out["seeds"] = seeds
    if args.out:
        atomic_write_text(args.out, strict_dumps(out, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
