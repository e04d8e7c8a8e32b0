"""What the symmetric start costs on Toy1D: the best score an agent can reach that does not know
on which side of x = 0 its goal lies.

From x = 0 with a belief symmetric in the goal's side, an equivariant agent's first moves cannot
favour a side. The best it can do: two full steps in a random direction (after two rewards the goal
is known exactly: each reward is minus the distance to it), then the oracle's moves. An agent told
the side, as the non-equivariant baselines can learn to assume it from training goals all on one
side, loses nothing. This probe scripts that agent on the test goals (both first directions, so
the mean is the expectation over the coin) and scores it as the evaluation does.

    python benchmarks/probes/symmetric_start_cost.py [--tasks 400] [--out FILE]
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

from stable_metarl.envs import Task, Toy1D
from stable_metarl.eval.metrics import normalized_score
from stable_metarl.utils.io import atomic_write_text, strict_dumps

PROBE_STEPS = 2  #: full steps before the goal is known (one reward leaves the side ambiguous)


def prober_return(env: Toy1D, goal: float, direction: float) -> float:
    """Return of ``PROBE_STEPS`` full steps in ``direction``, then the oracle's actions."""
    env.reset(options={"task": Task(0, np.array([goal]))})
    total, x = 0.0, 0.0
    for t in range(env.horizon):
        a = direction if t < PROBE_STEPS else float(np.clip((goal - x) / env.step_size, -1.0, 1.0))
        obs, reward, _, _, _ = env.step(np.array([a]))
        x, total = float(obs[0]), total + reward
    return total


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--tasks", type=int, default=400)
    parser.add_argument("--out", type=Path, default=None)
    args = parser.parse_args(argv)
    env = Toy1D()
    goals = [float(t.target[0]) for t in env.sample_tasks(args.tasks, "test", 0)]
    scores = []
    for g in goals:
        task = Task(0, np.array([g]))
        oracle, still = env.oracle_return(task), env.still_return(task)
        per_side = [normalized_score(prober_return(env, g, d), oracle, still) for d in (1.0, -1.0)]
        scores.append(float(np.mean(per_side)))
    scores_a, goals_a = np.array(scores), np.array(goals)
    bins = [(0.0, 1.0), (1.0, 5.0), (5.0, 25.0)]
    out = {
        "tasks": args.tasks,
        "probe_steps": PROBE_STEPS,
        "mean_score": float(scores_a.mean()),
        "lowest_score": float(scores_a.min()),
        "by_goal": {
            f"{lo}-{hi}": {"tasks": int(m.sum()), "mean_score": float(scores_a[m].mean())}
            for lo, hi in bins
            if (m := (goals_a > lo) & (goals_a <= hi)).any()
        },
    }
    print(
        f"side-blind agent on {args.tasks} test goals: mean score {out['mean_score']:.4f}, "
        f"lowest {out['lowest_score']:.4f}"
    )
    for k, v in out["by_goal"].items():
        print(f"  goals in ({k}]: {v['tasks']} tasks, mean {v['mean_score']:.4f}")
    if args.out:
        atomic_write_text(args.out, strict_dumps(out, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
