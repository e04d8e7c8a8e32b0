"""B copies of a simulator env stepped one ``step`` call at a time, with the batched-env interface.

The reference that ``BatchedMujocoEnv`` must match exactly and beat in speed
(benchmarks/bench_envs.py); the collector uses the batched env.
"""

from __future__ import annotations

import numpy as np


class LoopedBatchEnv:
    def __init__(self, env_cls, num_envs: int, **kwargs) -> None:
        if isinstance(num_envs, bool) or not isinstance(num_envs, int) or num_envs < 1:
            raise ValueError(f"num_envs={num_envs!r}: expected an integer >= 1")
        self.envs = [env_cls(**kwargs) for _ in range(num_envs)]
        self.num_envs = num_envs
        self.horizon = self.envs[0].horizon
        self.observation_space, self.action_space = self.envs[0].observation_space, self.envs[0].action_space
        self.t = 0
        self._seed = 0

    def set_tasks(self, tasks) -> None:
        if len(tasks) != self.num_envs:
            raise ValueError(f"set_tasks: got {len(tasks)} tasks for num_envs={self.num_envs}")
        for env, task in zip(self.envs, tasks, strict=True):
            env.set_task(task)
        self.tasks = list(tasks)

    def reset(self) -> np.ndarray:
        self.t = 0
        obs = [env.reset(seed=self._seed + i)[0] for i, env in enumerate(self.envs)]
        self._seed += self.num_envs
        return np.stack(obs)

    def active_targets(self) -> tuple[np.ndarray, np.ndarray]:
        return np.array([t.family for t in self.tasks]), np.stack([np.asarray(t.target) for t in self.tasks])

    def active_task_index(self) -> np.ndarray:
        return np.zeros(self.num_envs, dtype=np.int64)

    def step(self, actions: np.ndarray):
        out = [env.step(a) for env, a in zip(self.envs, actions, strict=True)]
        self.t += 1
        return np.stack([o[0] for o in out]), np.array([o[1] for o in out]), self.t >= self.horizon
