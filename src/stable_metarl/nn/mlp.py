"""Equivariant multilayer perceptron (SPEC §2)."""

from __future__ import annotations

from collections.abc import Sequence

import torch
from torch import nn

from stable_metarl.nn.linear import EquivariantLinear
from stable_metarl.symmetry.representation import Representation

_ACTIVATIONS = {"relu": nn.ReLU, "tanh": nn.Tanh, "elu": nn.ELU, "silu": nn.SiLU}


def check_pointwise_safe(rep: Representation, where: str) -> None:
    """Only permutation representations commute with pointwise nonlinearities."""
    if not rep.is_permutation():
        raise ValueError(
            f"{where}: representation {rep.name!r} is not a permutation representation, so a "
            "pointwise nonlinearity would break equivariance; use copies of the regular representation"
        )


class EquivariantMLP(nn.Module):
    """rho_in -> hidden_reps[0] -> ... -> rho_out, activation between layers (not after the last).

    Input (..., rho_in.dim), output (..., rho_out.dim); ``ensemble=E`` adds a leading member axis.
    """

    def __init__(
        self,
        rho_in: Representation,
        hidden_reps: Sequence[Representation],
        rho_out: Representation,
        *,
        activation: str = "relu",
        ensemble: int | None = None,
    ) -> None:
        super().__init__()
        if activation not in _ACTIVATIONS:
            raise ValueError(f"activation={activation!r}: expected one of {sorted(_ACTIVATIONS)}")
        for k, rep in enumerate(hidden_reps):
            check_pointwise_safe(rep, f"EquivariantMLP hidden layer {k}")
        reps = [rho_in, *hidden_reps, rho_out]
        layers: list[nn.Module] = []
        for k in range(len(reps) - 1):
            layers.append(EquivariantLinear(reps[k], reps[k + 1], ensemble=ensemble))
            if k < len(reps) - 2:
                layers.append(_ACTIVATIONS[activation]())
        self.net = nn.Sequential(*layers)
        self.rho_in, self.rho_out = rho_in, rho_out

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.net(x)


def regular_hidden(group, width: int, *, layout: str = "field-major") -> Representation:
    """Copies of the regular representation with about ``width`` units (at least one copy).

    Field-major by default: the same space as copy-major up to a permutation of units, and
    cheaper to train through (``Representation.copies``)."""
    copies = max(1, round(width / group.order))
    return Representation.regular(group).copies(copies, layout=layout)
