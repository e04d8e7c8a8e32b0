"""B toy tasks stepped at once in NumPy, no Python loop over tasks (SPEC §3).

Used by the trainer's collector. All B episodes run in lockstep (same horizon, no termination),
so one ``truncated`` flag covers the batch. With ``schedule`` (a NonStationaryEnv), each of the
B tasks is a TaskSchedule and switches exactly as the single wrapper does.
"""

from __future__ import annotations

import numpy as np

from stable_metarl.envs.toy_dynamics import toy_step


class BatchedToyEnv:
    """``env``: a toy meta-env (its step size, dimension, horizon and task checks)."""

    def __init__(self, env, num_envs: int, schedule=None) -> None:
        if num_envs < 1:
            raise ValueError(f"num_envs={num_envs}: expected >= 1")
        self.env, self.num_envs, self.schedule = env, int(num_envs), schedule
        self.dim, self.step_size = env.dim, env.step_size
        self.horizon = schedule.horizon if schedule is not None else env.horizon
        self.observation_space, self.action_space = env.observation_space, env.action_space
        self._families = np.zeros((num_envs, 1), dtype=np.int64)
        self._targets = np.zeros((num_envs, 1, self.dim))
        self.x = np.zeros((num_envs, self.dim))
        self.t = 0
        self._index = np.zeros(num_envs, dtype=np.int64)
        self._anchor = np.zeros((num_envs, self.dim))

    def set_tasks(self, tasks) -> None:
        if len(tasks) != self.num_envs:
            raise ValueError(f"set_tasks: got {len(tasks)} tasks for num_envs={self.num_envs}")
        seqs = [t.tasks if self.schedule is not None else (t,) for t in tasks]
        for seq in seqs:
            for task in seq:
                self.env.validate_task(task)
        s = len(seqs[0])
        if any(len(q) != s for q in seqs):
            raise ValueError("set_tasks: all schedules must have the same number of tasks")
        self._families = np.array([[t.family for t in q] for q in seqs], dtype=np.int64)
        self._targets = np.array([[np.asarray(t.target, dtype=np.float64) for t in q] for q in seqs])
        self.tasks = list(tasks)

    def reset(self, start: np.ndarray | None = None) -> np.ndarray:
        """Every episode starts at x = 0, or at ``start`` (B, d) (training with spread starts)."""
        if start is None:
            self.x = np.zeros((self.num_envs, self.dim))
        else:
            start = np.asarray(start, dtype=np.float64)
            if start.shape != (self.num_envs, self.dim):
                raise ValueError(f"reset: start has shape {start.shape}, expected ({self.num_envs}, {self.dim})")
            self.x = start.copy()
        self.t = 0
        self._index[:] = 0
        self._anchor = self.x.copy()
        return self.x.copy()

    def active_task_index(self) -> np.ndarray:
        return self._index.copy()

    def active_targets(self) -> tuple[np.ndarray, np.ndarray]:
        rows = np.arange(self.num_envs)
        return self._families[rows, self._index], self._targets[rows, self._index]

    def step(self, actions: np.ndarray) -> tuple[np.ndarray, np.ndarray, bool]:
        """actions (B, d) -> (obs (B, d), rewards (B,), truncated)."""
        actions = np.asarray(actions, dtype=np.float64)
        if actions.shape != (self.num_envs, self.dim):
            raise ValueError(f"actions have shape {actions.shape}, expected ({self.num_envs}, {self.dim})")
        fam, tgt = self.active_targets()
        self.x, rewards = toy_step(self.x, actions, fam, tgt, self.step_size)
        self.t += 1
        sched = self.schedule
        if sched is not None:
            last = self._families.shape[1] - 1
            if sched.mode == "time":
                self._index[:] = min(self.t // sched.period, last)
            else:
                moved = np.linalg.norm(self.x - self._anchor, axis=-1) >= sched.distance
                self._index = np.where(moved, np.minimum(self._index + 1, last), self._index)
                self._anchor = np.where(moved[:, None], self.x, self._anchor)
        return self.x.copy(), rewards, self.t >= self.horizon
