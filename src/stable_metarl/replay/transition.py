"""The one definition of a stored transition as the encoders read it.

Full layout (STABLE's GRU): (s, a, r, s', mask, r - r_prev), ``2L + A + 3`` numbers; the mask is
1 for a real step and 0 for padding before the episode start, and r_prev is the previous step's
reward of the same episode (r itself at the first step, so no change). The core, (s, a, r, s'),
is its first ``2L + A + 1`` numbers: what PEARL's per-transition encoder reads.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch


@dataclass(frozen=True)
class TransitionLayout:
    obs_dim: int
    act_dim: int

    @property
    def dim(self) -> int:
        return 2 * self.obs_dim + self.act_dim + 3

    @property
    def core_dim(self) -> int:
        return 2 * self.obs_dim + self.act_dim + 1

    @property
    def obs(self) -> slice:
        return slice(0, self.obs_dim)

    @property
    def next_obs(self) -> slice:
        return slice(self.obs_dim + self.act_dim + 1, self.core_dim)

    @property
    def mask(self) -> int:
        return self.core_dim

    @property
    def reward_change(self) -> int:
        return self.core_dim + 1

    def core(self, transitions: torch.Tensor) -> torch.Tensor:
        """The (s, a, r, s') part of full-layout transitions."""
        return transitions[..., : self.core_dim]

    def pack_core(self, obs, act, rew, next_obs) -> torch.Tensor:
        """(..., L), (..., A), (...), (..., L) -> (s, a, r, s') of shape (..., core_dim)."""
        return torch.cat([obs, act, rew[..., None], next_obs], dim=-1)

    def pack(self, obs, act, rew, next_obs, rew_prev) -> torch.Tensor:
        """The full layout (..., dim) of real steps (mask 1)."""
        change = (rew - rew_prev)[..., None]
        return torch.cat([self.pack_core(obs, act, rew, next_obs), torch.ones_like(change), change], dim=-1)

    def per_field(self, *, state: float, action: float, reward: float, mask: float, reward_change: float):
        """A (dim,) vector holding one value per field: per-field input scales."""
        d, a = self.obs_dim, self.act_dim
        return torch.cat(
            [
                torch.full((d,), state),
                torch.full((a,), action),
                torch.tensor([reward]),
                torch.full((d,), state),
                torch.tensor([mask]),
                torch.tensor([reward_change]),
            ]
        )
