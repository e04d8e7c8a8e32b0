"""How large are the encoder's tie-breaking inputs on an env, and what makes up the reward's change?

Steps a few training tasks with random actions (a new one every step; ``--held`` holds one per
episode, as ``train.warmup_actions=persistent`` does) and prints the medians of |xy displacement|,
|r - r_prev| and their product per step: what ``encoder.reward_change_scale`` and
``encoder.reward_gradient_scale`` multiply. On ant-goal it also splits the reward's change into its
distance term (-L1(xy - goal)) and its control term (-0.1 |a|^2).

    python benchmarks/probes/reward_change_scales.py ENV [--held] [--tasks 5] [--out FILE]
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

from stable_metarl.envs.registry import make_env
from stable_metarl.utils.io import atomic_write_text, strict_dumps


def measure(env_name: str, held: bool, num_tasks: int, seed: int = 0) -> dict:
    env = make_env(env_name)
    rng = np.random.default_rng(seed)
    shift, change, product, dist_change, ctrl_change = [], [], [], [], []
    for task in env.sample_tasks(num_tasks, "train", seed):
        obs, _ = env.reset(seed=seed + 1, options={"task": task})
        goal = np.asarray(task.target, dtype=np.float64)
        d = goal.size
        action = rng.uniform(-1, 1, size=env.action_space.shape)
        prev = None
        done = False
        while not done:
            if not held:
                action = rng.uniform(-1, 1, size=env.action_space.shape)
            nxt, r, term, trunc, _ = env.step(action)
            done = term or trunc
            # ant-goal's reward terms: -L1(xy - goal) and -0.1 |a|^2
            terms = (-np.abs(nxt[:d] - goal).sum(), -0.1 * float(np.sum(action**2)))
            if prev is not None:
                step = np.abs(nxt[:d] - obs[:d])
                shift.append(step.mean())
                change.append(abs(r - prev[0]))
                product.append((step * abs(r - prev[0])).mean())
                dist_change.append(abs(terms[0] - prev[1][0]))
                ctrl_change.append(abs(terms[1] - prev[1][1]))
            prev, obs = (r, terms), nxt
    out = {
        "env": env_name,
        "held_actions": held,
        "tasks": num_tasks,
        "median_abs_xy_displacement": float(np.median(shift)),
        "median_abs_reward_change": float(np.median(change)),
        "median_abs_displacement_times_change": float(np.median(product)),
    }
    if env_name == "ant-goal":
        out["median_abs_change_of_distance_term"] = float(np.median(dist_change))
        out["median_abs_change_of_control_term"] = float(np.median(ctrl_change))
    return out


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("env")
    parser.add_argument("--held", action="store_true", help="one random action held per episode")
    parser.add_argument("--tasks", type=int, default=5)
    parser.add_argument("--out", type=Path)
    args = parser.parse_args(argv)
    if args.tasks < 1:
        parser.error(f"--tasks={args.tasks}: expected an integer >= 1")
    out = measure(args.env, args.held, args.tasks)
    for key, value in out.items():
        print(f"{key}: {value}")
    if args.out:
        atomic_write_text(args.out, strict_dumps(out, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
