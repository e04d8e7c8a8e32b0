"""Cache a trained goal-told oracle's returns on a grid of targets as a MuJoCo task's reference.

The oracle run (``train.policy_input=oracle``) is loaded from its last checkpoint and evaluated
deterministically on targets spanning the task's training and OOD range (``--points`` of
them along cheetah-vel's velocity; ant-goal: a polar grid over the whole disc); the
returns go to ``src/stable_metarl/envs/mujoco_oracle_returns.json`` (other tasks' entries kept),
with the run and the command, and from then on every evaluation of that task reports normalised
scores (envs/mujoco_references.py).

    python benchmarks/mujoco_oracle_reference.py RUN_DIR [--points 41] [--repeats 1]
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

from stable_metarl.algorithms.runner import load_experiment
from stable_metarl.envs import Task
from stable_metarl.envs.mujoco_references import ORACLE_FILE
from stable_metarl.eval.evaluator import evaluate
from stable_metarl.utils.io import atomic_write_text, strict_dumps

#: ant-goal's reference grid: goals on circles of these radii at these angles, the whole disc
ANT_RADII = np.linspace(0.0, 3.0, 7)
ANT_ANGLES = np.arange(16) * (2 * np.pi / 16)

#: the targets each task's reference covers: its training range and its OOD side
GRIDS = {
    "cheetah-vel": lambda n: [Task(0, np.array([v]), "velocity") for v in np.linspace(0.0, 4.0, n)],
    "cheetah-dir": lambda n: [Task(0, np.array([d]), "direction") for d in (-1.0, 1.0)],
    "ant-goal": lambda n: [
        Task(0, np.array([r * np.cos(a), r * np.sin(a)]), "goal") for r in ANT_RADII for a in ANT_ANGLES
    ],
}


def table_entry(env_name: str, tasks: list[Task], returns: list[float]) -> dict:
    """The cached grid: targets and returns along a 1-D target, or ant-goal's polar grid."""
    if env_name == "ant-goal":
        grid = np.asarray(returns, dtype=np.float64).reshape(ANT_RADII.size, ANT_ANGLES.size)
        return {"radii": ANT_RADII.tolist(), "angles": ANT_ANGLES.tolist(), "returns": grid.tolist()}
    return {"targets": [float(t.target[0]) for t in tasks], "returns": list(returns)}


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("run_dir", type=Path)
    parser.add_argument("--points", type=int, default=41)
    parser.add_argument(
        "--repeats", type=int, default=1, help="episodes per target, each from its own reset; the mean is cached"
    )
    args = parser.parse_args(argv)
    exp = load_experiment(args.run_dir, device="cpu")
    cfg = exp.cfg
    if cfg.train.policy_input != "oracle":
        parser.error(f"{args.run_dir}: train.policy_input={cfg.train.policy_input!r}, expected 'oracle'")
    if cfg.env.name not in GRIDS:
        parser.error(f"{args.run_dir}: env {cfg.env.name!r} has no reference grid; expected one of {sorted(GRIDS)}")
    if args.repeats < 1:
        parser.error(f"--repeats={args.repeats}: expected an integer >= 1")
    tasks = GRIDS[cfg.env.name](args.points)
    results, _ = evaluate(exp.agent, exp.env, {"grid": tasks * args.repeats}, stochastic_first_action=False)
    returns = np.asarray(results["grid"]["returns"]).reshape(args.repeats, len(tasks)).mean(axis=0).tolist()
    table = json.loads(ORACLE_FILE.read_text()) if ORACLE_FILE.exists() else {}
    table[cfg.env.name] = {
        **table_entry(cfg.env.name, tasks, returns),
        "repeats": args.repeats,
        "run_dir": args.run_dir.name,
        "seed": cfg.train.seed,
        "env_steps": exp.env_steps,
        "command": f"python benchmarks/mujoco_oracle_reference.py RUN_DIR --repeats {args.repeats}",
        "config": cfg.to_dict(),  # the oracle run's whole config: how to train it again
    }
    atomic_write_text(ORACLE_FILE, strict_dumps(table, indent=2) + "\n")
    print(f"{cfg.env.name}: oracle returns at {len(tasks)} targets ({exp.env_steps} env steps) -> {ORACLE_FILE}")
    for t, r in zip(tasks, returns, strict=True):
        print(f"  target ({', '.join(f'{v:5.2f}' for v in t.target)}): {r:9.1f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
