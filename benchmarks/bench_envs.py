"""Batched env steps/s against a loop of single envs, in the same run.

- Toy1D: the NumPy batch against Gymnasium's SyncVectorEnv of the same env.
- MuJoCo (cheetah-vel, ant-goal): collection of 20 episodes at once, the agent's inference
  included (the trainer's ``rollout``), with ``BatchedMujocoEnv`` on 1 and 2 threads against
  ``LoopedBatchEnv`` (one Gymnasium ``step`` call per env per step); alternated, --repeats times.

Writes benchmarks/results/envs.json and prints a table (median of --repeats).

    python benchmarks/bench_envs.py [--repeats 5] [--only mujoco]
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import sys
import time
from pathlib import Path

import gymnasium as gym
import numpy as np

import stable_metarl  # noqa: F401  (registers the envs)
from stable_metarl.envs import Toy1D
from stable_metarl.utils.io import atomic_write_text, strict_dumps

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


def mujoco_collection(name: str, num_envs: int, repeats: int) -> dict:
    """Env steps/s of one collection rollout (inference included) per stepping method."""
    import torch

    from stable_metarl.algorithms.stable import StableExperiment
    from stable_metarl.collection import rollout
    from stable_metarl.config import apply_overrides, load_preset
    from stable_metarl.envs.looped import LoopedBatchEnv

    overrides = {"env.name": name, "train.tasks_per_epoch": num_envs, "train.threads": 1}
    if name == "ant-goal":  # D4: a 2-D goal, one cluster per group element
        overrides |= {"encoder.latent_dim": 2, "encoder.num_clusters": 8}
    exp = StableExperiment(apply_overrides(load_preset("cheetah_vel"), overrides).validate())
    tasks = exp.train_tasks[:num_envs]
    proto = exp.env
    envs = {
        "loop": LoopedBatchEnv(type(proto), num_envs, horizon=proto.horizon),
        "batched_1_thread": proto.batched(num_envs, threads=1),
        "batched_2_threads": proto.batched(num_envs, threads=2),
    }
    rates: dict[str, list[float]] = {k: [] for k in envs}
    for _ in range(repeats):
        for key, env in envs.items():
            t = time.perf_counter()
            rollout(exp.agent, exp.agent.belief(env), env, tasks, deterministic=False)
            rates[key].append(num_envs * env.horizon / (time.perf_counter() - t))
    out: dict = {"num_envs": num_envs, "torch_threads": torch.get_num_threads()}
    for key, r in rates.items():
        out[f"{key}_steps_per_s"] = statistics.median(r)
        if key != "loop":
            ratios = [b / a for a, b in zip(rates["loop"], r, strict=True)]
            out[f"{key}_ratio"] = statistics.median(ratios)
            out[f"{key}_ratio_range"] = [min(ratios), max(ratios)]
    return out


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--only", choices=["toy", "mujoco"], default=None, help="rerun one part, keep the other's")
    args = parser.parse_args(argv)
    old = json.loads(RESULTS.read_text()) if RESULTS.exists() else {}
    if args.only == "mujoco":
        toy = {k: old[k] for k in ("rows", "mujoco_steps_per_s") if k in old}
    else:
        toy = toy_rates(args.repeats)
    if args.only == "toy":
        collection = old.get("mujoco_collection", {})
    else:
        collection = {name: mujoco_collection(name, 20, args.repeats) for name in ("cheetah-vel", "ant-goal")}
    out = {"repeats": args.repeats, "cpu_count": os.cpu_count(), **toy, "mujoco_collection": collection}
    atomic_write_text(RESULTS, strict_dumps(out, indent=2))
    print("| B | batched steps/s | SyncVectorEnv steps/s | ratio |")
    print("|---|---|---|---|")
    for r in out.get("rows", []):
        ours, sync = r["batched_steps_per_s"], r["sync_vector_steps_per_s"]
        print(f"| {r['num_envs']} | {ours:,.0f} | {sync:,.0f} | {r['ratio']:.1f} |")
    for name, rate in out.get("mujoco_steps_per_s", {}).items():
        print(f"MuJoCo {name}: {rate:,.0f} steps/s (one env, random actions)")
    for name, c in collection.items():
        print(
            f"MuJoCo {name}, {c['num_envs']} envs with inference: loop {c['loop_steps_per_s']:,.0f} steps/s, "
            f"batched {c['batched_1_thread_steps_per_s']:,.0f} (1 thread, x{c['batched_1_thread_ratio']:.2f}), "
            f"{c['batched_2_threads_steps_per_s']:,.0f} (2 threads, x{c['batched_2_threads_ratio']:.2f})"
        )
    return 0


def toy_rates(repeats: int) -> dict:
    rows = []
    for B in (1, 100, 1000):
        steps = max(200, 200_000 // B)
        sync_steps = max(50, 20_000 // B)
        ours = [batched_rate(B, steps) for _ in range(repeats)]
        sync = [sync_vector_rate(B, sync_steps) for _ in range(repeats)]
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
        name: statistics.median(mujoco_rate(name, 4000) for _ in range(repeats))
        for name in ("cheetah-vel", "cheetah-multi", "ant-goal")
    }
    return {"rows": rows, "mujoco_steps_per_s": mujoco}


if __name__ == "__main__":
    sys.exit(main())
