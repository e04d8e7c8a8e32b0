"""B MuJoCo meta-envs stepped together, with the batched-env interface the collector uses.

A loop of Gymnasium ``step`` calls spends part of its time in Python around the physics
(action checks, info dicts, per-env reward code). Here each step sets every env's controls, runs
``mj_step`` on each env's own ``MjData`` (optionally on a thread pool: MuJoCo releases the GIL
while it simulates) and computes observations and rewards for the whole batch in NumPy, with the
env class's own ``batch_obs`` and ``batch_rewards``, the functions its single ``step`` calls.
Each env keeps its simulator state between steps (the solver's warm start included), so the batch
produces exactly what a loop of single envs would (tests/test_envs.py).
"""

from __future__ import annotations

import os
from concurrent.futures import ThreadPoolExecutor

import mujoco
import numpy as np

from stable_metarl.envs.looped import LoopedBatchEnv


def available_cpus() -> int:
    """CPUs this process may run on (a worker pinned with taskset gets 1)."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # not on Linux
        return os.cpu_count() or 1


class BatchedMujocoEnv(LoopedBatchEnv):
    """``num_envs`` instances of ``env_cls`` (built with ``env_kwargs``); ``threads`` simulate them
    (None: the CPUs this process may run on, at most one per env). Tasks and resets are the
    loop's; only the step differs.

    One thread by default: a thread pays off only where the physics outweighs the Python around
    it. At 20 envs with the agent's inference, one thread collected at 1.27x the loop's rate on
    cheetah-vel and 1.18x on ant-goal, two threads at 1.10x and 1.18x
    (benchmarks/results/envs.json); the inference takes most of a step."""

    def __init__(self, env_cls, num_envs: int, *, threads: int | None = 1, **env_kwargs) -> None:
        if threads is not None and (isinstance(threads, bool) or not isinstance(threads, int) or threads < 1):
            raise ValueError(f"threads={threads!r}: expected an integer >= 1, or None for the available CPUs")
        super().__init__(env_cls, num_envs, **env_kwargs)
        self._action_dim = self.envs[0].model.nu
        self.threads = min(num_envs, threads if threads is not None else available_cpus())
        # env k is simulated by thread k % threads: contiguous work per thread, same order always
        self._shares = [list(range(k, num_envs, self.threads)) for k in range(self.threads)]
        self._pool = ThreadPoolExecutor(self.threads) if self.threads > 1 else None

    def set_tasks(self, tasks) -> None:
        super().set_tasks(tasks)
        self._targets = np.stack([np.asarray(t.target, dtype=np.float64) for t in self.tasks])
        self._families = np.array([t.family for t in self.tasks])

    def _simulate(self, share: list[int], actions: np.ndarray) -> None:
        post = self.envs[0].reads_contact_forces
        for k in share:
            env = self.envs[k]
            model, data = env.model, env.data
            data.ctrl[:] = actions[k]
            mujoco.mj_step(model, data, nstep=env.frame_skip)
            if post:  # what Gymnasium's do_simulation adds after the steps
                mujoco.mj_rnePostConstraint(model, data)
            env._t += 1

    def step(self, actions: np.ndarray) -> tuple[np.ndarray, np.ndarray, bool]:
        """actions (B, nu) -> (obs (B, D), rewards (B,), truncated)."""
        actions = np.asarray(actions, dtype=np.float64)
        if actions.shape != (self.num_envs, self._action_dim):
            raise ValueError(f"actions have shape {actions.shape}, expected ({self.num_envs}, {self._action_dim})")
        qpos_before = np.stack([env.data.qpos for env in self.envs])
        if self._pool is None:
            self._simulate(self._shares[0], actions)
        else:
            for done in [self._pool.submit(self._simulate, share, actions) for share in self._shares]:
                done.result()  # re-raises a simulation error here
        qpos = np.stack([env.data.qpos for env in self.envs])
        qvel = np.stack([env.data.qvel for env in self.envs])
        first = self.envs[0]
        forces = np.stack([env.data.cfrc_ext for env in self.envs]) if first.reads_contact_forces else None
        rewards = first.batch_rewards(qpos_before, qpos, qvel, actions, self._targets, self._families, forces)
        self.t += 1
        return first.batch_obs(qpos, qvel), rewards, self.t >= self.horizon

    def close(self) -> None:
        if self._pool is not None:
            self._pool.shutdown(wait=True)
            self._pool = None

    def __del__(self) -> None:
        pool = getattr(self, "_pool", None)
        if pool is not None:
            pool.shutdown(wait=False)
