"""Point-mass toy meta-environments: Toy1D, Toy2D (C4, D4), Toy1D-multi (SPEC §3).

x_0 = 0, x <- x + step * clip(a, -1, 1), reward on the new position:
    goal family:      -||x' - g||
    velocity family:  -||(x' - x) / step - v||
The dynamics live in ``toy_dynamics.toy_step`` (vectorised over any leading batch axis) and are
shared by the single Gymnasium env and the batched env, so both step exactly the same arithmetic.
"""

from __future__ import annotations

import gymnasium as gym
import numpy as np

from stable_metarl.envs.batched import BatchedToyEnv
from stable_metarl.envs.task import EnvSymmetry, Task, TaskHolder, split_rng
from stable_metarl.envs.toy_dynamics import FAMILY_NAMES, GOAL, VELOCITY, toy_step
from stable_metarl.symmetry import Representation, cyclic, dihedral
from stable_metarl.symmetry.group import FiniteGroup


class ToyMetaEnv(TaskHolder, gym.Env):
    """A point in R^d with goal (and optionally velocity) tasks.

    Subclasses define the task distribution (``_sample_targets``) and the symmetry.
    """

    metadata = {"render_modes": []}
    dim = 1
    families: tuple[int, ...] = (GOAL,)
    #: largest |target| per family, for validation (goal radius, velocity bound)
    target_bound = {GOAL: 25.0, VELOCITY: 1.0}

    def __init__(self, step_size: float = 0.2, horizon: int = 200) -> None:
        self.step_size = float(step_size)
        self.horizon = int(horizon)
        bound = self.step_size * self.horizon + max(self.target_bound.values())
        self.observation_space = gym.spaces.Box(-bound, bound, shape=(self.dim,), dtype=np.float64)
        self.action_space = gym.spaces.Box(-1.0, 1.0, shape=(self.dim,), dtype=np.float64)
        self._task = self.sample_tasks(1, "train", seed=0)[0]
        self._x = np.zeros(self.dim)
        self._t = 0

    # ------------------------------------------------------------------ tasks
    def sample_tasks(self, n: int, split: str, seed: int) -> list[Task]:
        rng = split_rng(seed, split)
        fams = rng.choice(np.array(self.families), size=n)
        return [Task(int(f), self._sample_target(int(f), split, rng), FAMILY_NAMES[int(f)]) for f in fams]

    def _sample_target(self, family: int, split: str, rng: np.random.Generator) -> np.ndarray:
        raise NotImplementedError

    def validate_task(self, task: Task) -> None:
        if task.family not in self.families:
            raise ValueError(
                f"task.family={task.family}: {type(self).__name__} has families "
                f"{[FAMILY_NAMES[f] for f in self.families]}"
            )
        target = np.asarray(task.target)
        if target.shape != (self.dim,):
            raise ValueError(f"task.target has shape {target.shape}, expected ({self.dim},)")
        bound = self.target_bound[task.family]
        if not np.all(np.isfinite(target)) or np.linalg.norm(target) > bound + 1e-12:
            raise ValueError(
                f"task.target={target.tolist()} is outside the {FAMILY_NAMES[task.family]} family's "
                f"range (norm <= {bound})"
            )

    # ------------------------------------------------------------------ Gymnasium API
    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        if options and "task" in options:
            self.set_task(options["task"])
        self._x = np.zeros(self.dim)
        self._t = 0
        return self._x.copy(), {"task": self._task}

    def step(self, action):
        action = np.asarray(action, dtype=np.float64)
        if action.shape != (self.dim,):
            raise ValueError(f"action has shape {action.shape}, expected ({self.dim},)")
        self._x, reward = toy_step(self._x, action, np.int64(self._task.family), self._task.target, self.step_size)
        self._t += 1
        return self._x.copy(), float(reward), False, self._t >= self.horizon, {"task": self._task}

    def get_sim_state(self) -> np.ndarray:
        return self._x.copy()

    def set_sim_state(self, state: np.ndarray) -> None:
        self._x = np.asarray(state, dtype=np.float64).reshape(self.dim).copy()

    # ------------------------------------------------------------------ reference returns
    def oracle_return(self, task: Task) -> float:
        """Best possible return: every coordinate moves toward the target at full speed."""
        target = np.asarray(task.target, dtype=np.float64)
        if task.family == VELOCITY:
            excess = np.clip(np.abs(target) - 1.0, 0.0, None)
            return -self.horizon * float(np.linalg.norm(excess))
        t = np.arange(1, self.horizon + 1)[:, None]
        remaining = np.clip(np.abs(target)[None, :] - self.step_size * t, 0.0, None)
        return -float(np.sum(np.linalg.norm(remaining, axis=1)))

    def still_return(self, task: Task) -> float:
        """Return of the zero action."""
        return -self.horizon * float(np.linalg.norm(task.target))

    def oracle_action(self, x: np.ndarray, task: Task) -> np.ndarray:
        """The scripted oracle policy's action."""
        if task.family == VELOCITY:
            return np.clip(task.target, -1.0, 1.0)
        return np.clip((task.target - x) / self.step_size, -1.0, 1.0)

    # ------------------------------------------------------------------ symmetry
    @property
    def symmetry(self) -> EnvSymmetry:
        group = self._group()
        rep = Representation.defining(group)
        # Goals and velocities live in the state space: g acts on them like on x.
        return EnvSymmetry(group, rep, rep, lambda g, task: _act_on_target(rep, g, task))

    def _group(self) -> FiniteGroup:
        raise NotImplementedError

    def batched(self, num_envs: int) -> BatchedToyEnv:
        return BatchedToyEnv(self, num_envs)


def _act_on_target(rep: Representation, g: int, task: Task) -> Task:
    return Task(task.family, rep.matrices[g] @ np.asarray(task.target), task.family_name)


def _uniform_half_open(rng: np.random.Generator, high: float, size=None) -> np.ndarray:
    """Uniform on (0, high]."""
    return high * (1.0 - rng.random(size))


class Toy1D(ToyMetaEnv):
    """The report's main environment: goals in (0, 25] for train/test, mirrored [-25, 0) for OOD."""

    dim = 1
    families = (GOAL,)
    #: analyses of stable_metarl.eval.evaluator.ANALYSES that apply to its evaluation episodes
    evaluation_analyses = ("goal_inference",)

    def _sample_target(self, family, split, rng):
        g = _uniform_half_open(rng, self.target_bound[GOAL], 1)
        return -g if split == "ood" else g

    def _group(self):
        return cyclic(2)


class Toy1DMulti(ToyMetaEnv):
    """Broad, non-parametric: reach goal g or move with target velocity v (channel c separates them)."""

    dim = 1
    families = (GOAL, VELOCITY)

    def _sample_target(self, family, split, rng):
        value = _uniform_half_open(rng, self.target_bound[family], 1)
        return -value if split == "ood" else value

    def _group(self):
        return cyclic(2)


class Toy1DVelocity(Toy1DMulti):
    """Toy1D-multi's velocity family alone: move at v in (0, 1] for train/test, mirrored for OOD.
    It separates what makes that family hard from what sharing one agent with goals costs."""

    families = (VELOCITY,)


class Toy2D(ToyMetaEnv):
    """Goals in the disc of radius 10; C4 trains in one quadrant, D4 in one octant; OOD elsewhere."""

    dim = 2
    families = (GOAL,)
    target_bound = {GOAL: 10.0, VELOCITY: 1.0}

    def __init__(self, symmetry: str = "C4", step_size: float = 0.2, horizon: int = 200) -> None:
        if symmetry not in ("C4", "D4"):
            raise ValueError(f"symmetry={symmetry!r}: expected 'C4' or 'D4'")
        self.symmetry_name = symmetry
        super().__init__(step_size, horizon)

    def _sample_target(self, family, split, rng):
        sector = np.pi / 2 if self.symmetry_name == "C4" else np.pi / 4
        radius = self.target_bound[GOAL] * np.sqrt(1.0 - rng.random())
        if split == "ood":
            angle = sector + (2 * np.pi - sector) * rng.random()
        else:
            angle = sector * rng.random()
        return radius * np.array([np.cos(angle), np.sin(angle)])

    def _group(self):
        return cyclic(4) if self.symmetry_name == "C4" else dihedral(4)
