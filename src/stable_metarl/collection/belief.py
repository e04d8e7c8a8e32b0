"""What an agent knows about its task while it acts: the one interface the collector talks to.

A belief tracks B episodes at once. ``initial(B)`` gives the state before any step,
``update(state, transition)`` folds in one step's transitions (B, layout.dim) in the layout of
``replay.transition``, and ``encode(state)`` gives what the policy reads and what plots show.
STABLE's inferred belief, the oracle's true task and PEARL's product of Gaussian factors are
three implementations; the collector never asks which one it has.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Protocol

import torch


@dataclass
class Readout:
    """enc (B, E): the policy's task input; probs (B, M) and means (B, M, n): the belief's
    components and their weights (one component, weight 1, where the belief is a point)."""

    enc: torch.Tensor
    probs: torch.Tensor
    means: torch.Tensor


class Belief(Protocol):
    def initial(self, batch: int) -> Any: ...

    def update(self, state: Any, transition: torch.Tensor) -> Any: ...

    def encode(self, state: Any) -> Readout: ...

    def episode_noise(self, state: Any) -> torch.Tensor:
        """(B, noise_dim): the randomness drawn once per episode, stored so relabeling can reuse it."""
        ...
