"""Decoders f_state(s, a, c, z) -> s' (rep L) and f_rew(s, a, c, z) -> r (invariant) (SPEC §4)."""

from __future__ import annotations

import torch
from torch import nn

from stable_metarl.nn import EquivariantMLP, regular_hidden
from stable_metarl.spaces import AgentSpaces
from stable_metarl.symmetry import direct_sum


class TransitionDecoder(nn.Module):
    """Predicts s' = s + f_state(.) (a residual in L) and r = f_rew(.), both from (s, a, onehot c, z)."""

    def __init__(
        self, spaces: AgentSpaces, hidden: int, *, state_scale: float = 1.0, reward_scale: float = 1.0
    ) -> None:
        super().__init__()
        # The networks work in scaled units (the encoder's input scales): Toy1D's states reach 40
        # and rewards -25, which an MLP at its initial output scale of ~1 would need thousands of
        # Adam steps just to reach. Scalars commute with every representation.
        self.state_scale, self.reward_scale = float(state_scale), float(reward_scale)
        rep_in = direct_sum(spaces.state, spaces.action, spaces.channels, spaces.latent)
        h = regular_hidden(spaces.group, hidden)
        self.state_net = EquivariantMLP(rep_in, [h, h], spaces.state)
        self.reward_net = EquivariantMLP(rep_in, [h, h], spaces.trivial)

    def forward(
        self, s: torch.Tensor, a: torch.Tensor, c_onehot: torch.Tensor, z: torch.Tensor
    ) -> tuple[torch.Tensor, torch.Tensor]:
        """(..., L), (..., K), (..., C), (..., n) -> s' (..., L), r (...)."""
        x = torch.cat([s * self.state_scale, a, c_onehot, z], dim=-1)
        return s + self.state_net(x) / self.state_scale, self.reward_net(x).squeeze(-1) / self.reward_scale
