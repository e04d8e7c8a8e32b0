"""Batched Toy1D steps/s against Gymnasium's SyncVectorEnv of the same env, in the same run.

Writes benchmarks/results/envs.json and prints a table (median of --repeats).

    python benchmarks/bench_envs.py
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
import time
from pathlib import Path

import gymnasium as gym
import numpy as np

import stable_metarl  # noqa: F401  (registers the envs)
from stable_metarl.envs import Toy1D
from stable_metarl.utils.io import strict_dumps

RESULTS = Path(__file__).parent / "results" / "envs.json"


def batched_rate(B: int, steps: int) -> float:
    env = Toy1D()
    b = env.batched(B)
    b.set_tasks(env.sample_tasks(B, "train", 0))
    actions = np.random.default_rng(0).uniform(-1, 1, (steps, B, 1))
    b.reset()
    t = time.perf_counter()
    for i in range(steps):
        b.step(actions[i])
        if b.t >= b.horizon:
            b.reset()
    return B * steps / (time.perf_counter() - t)


def sync_vector_rate(B: int, steps: int) -> float:
    tasks = Toy1D().sample_tasks(B, "train", 0)

    def factory(task):
        def make():
            e = Toy1D()
            e.set_task(task)
            return e

        return make

    venv = gym.vector.SyncVectorEnv([factory(t) for t in tasks])
    venv.reset(seed=0)
    actions = np.random.default_rng(0).uniform(-1, 1, (steps, B, 1))
    t = time.perf_counter()
    for i in range(steps):
        venv.step(actions[i])
    return B * steps / (time.perf_counter() - t)


def mujoco_rate(name: str, steps: int) -> float:
    from stable_metarl.envs import make_env

    env = make_env(name)
    env.set_task(env.sample_tasks(1, "train", 0)[0])
    env.reset(seed=0)
    actions = np.random.default_rng(0).uniform(-1, 1, (steps, *env.action_space.shape))
    t = time.perf_counter()
    for i in range(steps):
        _, _, term, trunc, _ = env.step(actions[i])
        if term or trunc:
            env.reset()
    return steps / (time.perf_counter() - t)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--repeats", type=int, default=5)
    args = parser.parse_args(argv)
    rows = []
    for B in (1, 100, 1000):
        steps = max(200, 200_000 // B)
        sync_steps = max(50, 20_000 // B)
        ours = [batched_rate(B, steps) for _ in range(args.repeats)]
        sync = [sync_vector_rate(B, sync_steps) for _ in range(args.repeats)]
        rows.append(
            {
                "num_envs": B,
                "batched_steps_per_s": statistics.median(ours),
                "batched_spread": max(ours) - min(ours),
                "sync_vector_steps_per_s": statistics.median(sync),
                "sync_spread": max(sync) - min(sync),
                "ratio": statistics.median(ours) / statistics.median(sync),
            }
        )
    mujoco = {
        name: statistics.median(mujoco_rate(name, 4000) for _ in range(args.repeats))
        for name in ("cheetah-vel", "cheetah-multi", "ant-goal")
    }
    out = {"repeats": args.repeats, "cpu_count": os.cpu_count(), "rows": rows, "mujoco_steps_per_s": mujoco}
    RESULTS.parent.mkdir(parents=True, exist_ok=True)
    tmp = RESULTS.with_suffix(".tmp")
    tmp.write_text(strict_dumps(out, indent=2))
    os.replace(tmp, RESULTS)
    print("| B | batched steps/s | SyncVectorEnv steps/s | ratio |")
    print("|---|---|---|---|")
    for r in rows:
        ours, sync = r["batched_steps_per_s"], r["sync_vector_steps_per_s"]
        print(f"| {r['num_envs']} | {ours:,.0f} | {sync:,.0f} | {r['ratio']:.1f} |")
    for name, rate in mujoco.items():
        print(f"MuJoCo {name}: {rate:,.0f} steps/s (one env, random actions)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
