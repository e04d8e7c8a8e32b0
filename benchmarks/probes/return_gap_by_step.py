"""Where in the episode does a run lose return to the oracle? Both last checkpoints are evaluated
on their evaluation tasks (the same tasks: the two runs must share env and seed), and the
per-step reward gap, oracle minus run, is summed over stretches of the episode and averaged over
tasks. A gap in the first steps is the cost of finding the task; one spread over the rest of
the episode is where the agent settles short of the goal.

    python benchmarks/probes/return_gap_by_step.py RUN_DIR ORACLE_RUN_DIR [--edges 0 10 40 200]
        [--out FILE]
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np
import torch

from stable_metarl.algorithms.runner import load_experiment
from stable_metarl.utils.io import atomic_write_text, strict_dumps


def per_step_rewards(exp) -> dict[str, np.ndarray]:
    """Split -> (tasks, H) rewards of the run's evaluation episodes (fixed evaluation noise)."""
    torch.manual_seed(0)
    _, rollouts = exp.evaluate()
    return {split: ro.rew.cpu().numpy().astype(np.float64) for split, ro in rollouts.items()}


def same_tasks(run, oracle) -> None:
    for split, tasks in run.eval_tasks.items():
        theirs = oracle.eval_tasks.get(split)
        if (
            theirs is None
            or len(theirs) != len(tasks)
            or any(
                not np.allclose(np.asarray(a.target), np.asarray(b.target)) for a, b in zip(tasks, theirs, strict=True)
            )
        ):
            raise ValueError(
                f"the {split} tasks differ between the run and the oracle run: expected runs of the same env "
                f"and train.seed (got seeds {run.cfg.train.seed} and {oracle.cfg.train.seed})"
            )


def gap_by_stretch(run_rewards: np.ndarray, oracle_rewards: np.ndarray, edges: list[int]) -> dict:
    """The mean over tasks of the summed reward gap in each stretch [edges[i], edges[i+1])."""
    gap = oracle_rewards - run_rewards
    stretches = {f"{a}-{b}": float(gap[:, a:b].sum(1).mean()) for a, b in zip(edges[:-1], edges[1:], strict=True)}
    total = float(gap.sum(1).mean())
    return {
        "run_return": float(run_rewards.sum(1).mean()),
        "oracle_return": float(oracle_rewards.sum(1).mean()),
        "gap": total,
        "gap_by_steps": stretches,
        "share_by_steps": {k: v / total if total else None for k, v in stretches.items()},
    }


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("run_dir")
    parser.add_argument("oracle_run_dir")
    parser.add_argument("--edges", type=int, nargs="+", default=[0, 10, 40, 200], help="stretch boundaries (steps)")
    parser.add_argument("--out", type=Path)
    args = parser.parse_args(argv)
    run, oracle = load_experiment(args.run_dir), load_experiment(args.oracle_run_dir)
    same_tasks(run, oracle)
    mine, theirs = per_step_rewards(run), per_step_rewards(oracle)
    horizon = next(iter(mine.values())).shape[1]
    edges = args.edges
    if edges[0] != 0 or edges[-1] != horizon or any(b <= a for a, b in zip(edges[:-1], edges[1:], strict=False)):
        parser.error(f"--edges {edges}: expected increasing step counts from 0 to the horizon {horizon}")
    record = {"run_dir": Path(args.run_dir).name, "oracle_run_dir": Path(args.oracle_run_dir).name}
    for split in mine:
        record[split] = r = gap_by_stretch(mine[split], theirs[split], edges)
        by_steps = ", ".join(f"steps {k}: {v:.1f}" for k, v in r["gap_by_steps"].items())
        print(
            f"{split}: return {r['run_return']:.1f} against the oracle's {r['oracle_return']:.1f}; "
            f"gap {r['gap']:.1f}, {by_steps}"
        )
    if args.out:
        atomic_write_text(args.out, strict_dumps(record, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
