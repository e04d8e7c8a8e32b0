"""Non-stationary meta-environments: the task changes inside an episode (SPEC §3).

A non-stationary task is a ``TaskSchedule``: a sequence of base tasks, switched every
``period`` steps ("time") or whenever the agent has moved ``distance`` away from where the last
change happened ("position", as CEMRL's change points). The active task is in ``info``.
"""

from __future__ import annotations

from dataclasses import dataclass

import gymnasium as gym
import numpy as np

from stable_metarl.envs.task import EnvSymmetry, Task


@dataclass(frozen=True)
class TaskSchedule:
    tasks: tuple[Task, ...]


class NonStationaryEnv(gym.Env):
    """Wraps a meta-env ``base`` (with sample_tasks/set_task and a ``horizon``) into a longer
    episode whose task follows a schedule."""

    metadata = {"render_modes": []}

    def __init__(
        self,
        base: gym.Env,
        *,
        mode: str = "time",
        period: int = 200,
        distance: float = 5.0,
        horizon: int = 600,
        tasks_per_episode: int | None = None,
    ) -> None:
        if mode not in ("time", "position"):
            raise ValueError(f"mode={mode!r}: expected 'time' or 'position'")
        if period < 1 or distance <= 0:
            raise ValueError(f"period={period} must be >= 1 and distance={distance} > 0")
        self.base = base
        base.horizon = horizon  # the wrapper owns the episode length
        self.mode, self.period, self.distance, self.horizon = mode, int(period), float(distance), int(horizon)
        self.tasks_per_episode = tasks_per_episode or (-(-horizon // period) if mode == "time" else 8)
        self.observation_space = base.observation_space
        self.action_space = base.action_space
        self._schedule = self.sample_tasks(1, "train", 0)[0]
        self._index = 0
        self._t = 0
        self._anchor = None

    def sample_tasks(self, n: int, split: str, seed: int) -> list[TaskSchedule]:
        flat = self.base.sample_tasks(n * self.tasks_per_episode, split, seed)
        k = self.tasks_per_episode
        return [TaskSchedule(tuple(flat[i * k : (i + 1) * k])) for i in range(n)]

    def set_task(self, task: TaskSchedule) -> None:
        if not isinstance(task, TaskSchedule) or not task.tasks:
            raise ValueError("NonStationaryEnv.set_task expects a non-empty TaskSchedule")
        for t in task.tasks:
            self.base.validate_task(t)
        self._schedule = task
        self.base.set_task(task.tasks[0])

    def get_sim_state(self) -> np.ndarray:
        return self.base.get_sim_state()

    def set_sim_state(self, state: np.ndarray) -> None:
        self.base.set_sim_state(state)

    def validate_task(self, task: TaskSchedule) -> None:
        for t in task.tasks:
            self.base.validate_task(t)

    @property
    def active_task(self) -> Task:
        return self._schedule.tasks[self._index]

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        if options and "task" in options:
            self.set_task(options["task"])
        self._index, self._t = 0, 0
        self.base.set_task(self._schedule.tasks[0])
        obs, info = self.base.reset(seed=seed)
        self._anchor = np.array(obs, copy=True)
        return obs, {"task": self.active_task, "task_index": 0}

    def step(self, action):
        obs, reward, terminated, _, info = self.base.step(action)
        # info reports the task that produced this reward; a switch applies from the next step
        info = dict(info, task=self.active_task, task_index=self._index)
        self._t += 1
        if self.mode == "time":
            index = min(self._t // self.period, len(self._schedule.tasks) - 1)
        else:
            index = self._index
            if np.linalg.norm(np.asarray(obs) - self._anchor) >= self.distance:
                index = min(self._index + 1, len(self._schedule.tasks) - 1)
                self._anchor = np.array(obs, copy=True)
        if index != self._index:
            self._index = index
            self.base.set_task(self._schedule.tasks[index])
        return obs, reward, terminated, self._t >= self.horizon, info

    @property
    def symmetry(self) -> EnvSymmetry:
        base = self.base.symmetry
        return EnvSymmetry(
            base.group,
            base.state_rep,
            base.action_rep,
            lambda g, sched: TaskSchedule(tuple(base.act_on_task(g, t) for t in sched.tasks)),
        )

    def still_return(self, schedule: TaskSchedule) -> float:
        """Return of the zero action, by simulation."""
        return self._rollout(schedule, lambda obs, task: np.zeros(self.action_space.shape))

    def oracle_return(self, schedule: TaskSchedule) -> float:
        """Return of the base env's scripted oracle that always knows the active task."""
        return self._rollout(schedule, self.base.oracle_action)

    def _rollout(self, schedule: TaskSchedule, policy) -> float:
        saved = (self._schedule, self._index, self._t, self._anchor)
        obs, info = self.reset(options={"task": schedule})
        total, done = 0.0, False
        while not done:
            obs, r, term, trunc, info = self.step(policy(obs, info["task"]))
            total += r
            done = term or trunc
        self._schedule, self._index, self._t, self._anchor = saved
        self.base.set_task(self.active_task)
        return total

    def batched(self, num_envs: int):
        from stable_metarl.envs.batched import BatchedToyEnv

        return BatchedToyEnv(self.base, num_envs, schedule=self)
