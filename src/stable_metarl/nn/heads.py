"""Output heads: equivariant tanh-Gaussian policy and invariant scalars (SPEC §2, §4)."""

from __future__ import annotations

import math

import torch
from torch import nn

from stable_metarl.nn.linear import EquivariantLinear
from stable_metarl.symmetry.representation import Representation

# log-std clamped to [-20, 2] as in SpinningUp's SAC.
LOG_STD_MIN, LOG_STD_MAX = -20.0, 2.0


class TanhGaussianHead(nn.Module):
    """hidden -> (mean in K, log_std in abs(K)); actions tanh(mean + std * eps).

    K must be a signed permutation: then the diagonal Gaussian, tanh and clamp are equivariant
    and the log-probability is invariant.
    """

    def __init__(self, rho_hidden: Representation, rho_action: Representation) -> None:
        super().__init__()
        if not rho_action.is_monomial():
            raise ValueError(f"action representation {rho_action.name!r} must be a signed permutation (monomial)")
        self.mean = EquivariantLinear(rho_hidden, rho_action)
        self.log_std = EquivariantLinear(rho_hidden, rho_action.abs())

    def forward(self, h: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """Returns (mean (..., A), log_std (..., A))."""
        return self.mean(h), self.log_std(h).clamp(LOG_STD_MIN, LOG_STD_MAX)


def tanh_gaussian_sample(
    mean: torch.Tensor, log_std: torch.Tensor, *, deterministic: bool = False, noise: torch.Tensor | None = None
) -> tuple[torch.Tensor, torch.Tensor]:
    """Reparameterised tanh-Gaussian sample and its log-probability (..., A), (...)."""
    std = log_std.exp()
    if deterministic:
        u = mean
    else:
        eps = torch.randn_like(mean) if noise is None else noise
        u = mean + std * eps
    action = torch.tanh(u)
    log_prob = (-0.5 * ((u - mean) / std) ** 2 - log_std - 0.5 * math.log(2 * math.pi)).sum(-1)
    # log|d tanh(u)/du| = 2 (log 2 - u - softplus(-2u)), the numerically stable form (SpinningUp).
    log_prob = log_prob - (2 * (math.log(2) - u - nn.functional.softplus(-2 * u))).sum(-1)
    return action, log_prob


class InvariantHead(nn.Module):
    """hidden -> scalar invariant (e.g. a Q-value): (..., H) -> (...)."""

    def __init__(self, rho_hidden: Representation, *, ensemble: int | None = None) -> None:
        super().__init__()
        self.linear = EquivariantLinear(rho_hidden, Representation.trivial(rho_hidden.group), ensemble=ensemble)

    def forward(self, h: torch.Tensor) -> torch.Tensor:
        return self.linear(h).squeeze(-1)
