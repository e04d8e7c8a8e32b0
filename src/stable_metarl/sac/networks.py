"""Equivariant SAC networks: tanh-Gaussian policy (mean in K) and an invariant twin-critic ensemble."""

from __future__ import annotations

import torch
from torch import nn

from stable_metarl.nn import EquivariantMLP, TanhGaussianHead, regular_hidden, tanh_gaussian_sample
from stable_metarl.spaces import AgentSpaces
from stable_metarl.symmetry import Representation, direct_sum


class Policy(nn.Module):
    """pi(a | s, e): (B, L) x (B, E) -> action (B, A) and log-prob (B,)."""

    def __init__(self, spaces: AgentSpaces, encoding: Representation, hidden: int, layers: int) -> None:
        super().__init__()
        h = regular_hidden(spaces.group, hidden)
        self.trunk = EquivariantMLP(direct_sum(spaces.state, encoding), [h] * (layers - 1), h)
        self.head = TanhGaussianHead(h, spaces.action)

    def distribution(self, s: torch.Tensor, e: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """mean (B, A) in K, log-std (B, A) in abs(K), before the tanh."""
        return self.head(torch.relu(self.trunk(torch.cat([s, e], dim=-1))))

    def forward(self, s, e, *, deterministic: bool = False) -> tuple[torch.Tensor, torch.Tensor]:
        mean, log_std = self.distribution(s, e)
        return tanh_gaussian_sample(mean, log_std, deterministic=deterministic)


def encoding_channel(e: torch.Tensor, channels: int) -> torch.Tensor:
    """(...,) the task channel an encoding (..., E) names: the index of its leading one-hot, as
    the "sample" and "oracle" policy inputs open with it."""
    return e[..., :channels].argmax(-1)


class EnsembleCritic(nn.Module):
    """Twin Q(s, a, e), invariant, evaluated as one batched ensemble: -> (members, B).

    ``channels`` > 1: a twin per task channel, all evaluated as one ensemble; each transition
    reads (and so trains) only the twin of the channel its encoding names in its leading one-hot
    (the "sample" and "oracle" encodings), so families whose returns span very different ranges
    never share a fit (on Toy1D-multi, where goal returns spread 30-40 times as wide as velocity
    ones, it did not help the velocities: docs/findings.md). The channel is invariant, so each
    twin is.
    """

    def __init__(
        self,
        spaces: AgentSpaces,
        encoding: Representation,
        hidden: int,
        layers: int,
        members: int = 2,
        channels: int = 1,
    ) -> None:
        super().__init__()
        if channels < 1 or channels > encoding.dim:
            raise ValueError(f"channels={channels}: expected 1 to the encoding's dimension {encoding.dim}")
        h = regular_hidden(spaces.group, hidden)
        rep_in = direct_sum(spaces.state, spaces.action, encoding)
        self.members, self.channels = members, channels
        self.net = EquivariantMLP(rep_in, [h] * layers, spaces.trivial, ensemble=members * channels)

    def forward(self, s: torch.Tensor, a: torch.Tensor, e: torch.Tensor) -> torch.Tensor:
        x = torch.cat([s, a, e], dim=-1)
        q = self.net(x.unsqueeze(0).expand(self.members * self.channels, *x.shape)).squeeze(-1)
        if self.channels == 1:
            return q
        q = q.reshape(self.channels, self.members, *q.shape[1:])  # (C, members, B)
        c = encoding_channel(e, self.channels)  # (B,)
        return q.gather(0, c.expand(1, self.members, *c.shape)).squeeze(0)
