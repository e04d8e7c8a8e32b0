"""Tasks and the symmetry an environment declares (SPEC §3)."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from stable_metarl.symmetry.group import FiniteGroup
from stable_metarl.symmetry.representation import Representation

SPLITS = ("train", "test", "ood")
_SPLIT_STREAM = {"train": 0, "test": 1, "ood": 2}


@dataclass(frozen=True)
class Task:
    """One task of a meta-environment.

    family: index of the qualitatively distinct task family (e.g. 0 = reach goal,
        1 = target velocity); the encoder's channel c should recover it.
    target: the family's parameter (goal position, target velocity, ...), shape (d,).
    """

    family: int
    target: np.ndarray = field(compare=False)
    family_name: str = "goal"

    def __eq__(self, other: object) -> bool:
        return isinstance(other, Task) and self.family == other.family and np.array_equal(self.target, other.target)

    def __hash__(self) -> int:
        return hash((self.family, self.target.tobytes()))


@dataclass(frozen=True)
class EnvSymmetry:
    """A declared symmetry: group G, state rep L, action rep K, and g acting on tasks.

    Stepping (L_g s, K_g a) in task g.task must give (L_g s', r): ``check_symmetry`` verifies it.
    """

    group: FiniteGroup
    state_rep: Representation
    action_rep: Representation
    act_on_task: Callable[[int, Task], Task]
    #: how g acts on the task parameter (goal, velocity); the default latent representation J.
    #: None: the same as the state representation (toy envs, where goals live in state space).
    task_rep: Representation | None = None

    @property
    def parameter_rep(self) -> Representation:
        return self.task_rep if self.task_rep is not None else self.state_rep

    def __post_init__(self) -> None:
        for name, rep in (("state_rep", self.state_rep), ("action_rep", self.action_rep)):
            if not rep.group.same_as(self.group):
                raise ValueError(f"EnvSymmetry.{name} {rep.name!r} is not a representation of {self.group.name!r}")
        if not self.action_rep.is_monomial():
            raise ValueError(
                f"EnvSymmetry.action_rep {self.action_rep.name!r} must be a signed permutation so that "
                "diagonal Gaussian policies and tanh squashing stay equivariant"
            )


class TaskHolder:
    """The current task of a meta-env: ``set_task`` validates (``validate_task``) then stores it."""

    _task: Task

    def validate_task(self, task: Task) -> None:
        raise NotImplementedError

    def set_task(self, task: Task) -> None:
        self.validate_task(task)
        self._task = task

    @property
    def task(self) -> Task:
        return self._task


def split_rng(seed: int, split: str) -> np.random.Generator:
    """A private generator per (seed, split): task sampling never touches global RNGs."""
    if split not in _SPLIT_STREAM:
        raise ValueError(f"split={split!r}: expected one of {list(SPLITS)}")
    return np.random.default_rng([int(seed), _SPLIT_STREAM[split]])
