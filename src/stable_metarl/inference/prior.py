"""p(z | c, k): cluster (j, l) has mean J_{h_l} mu_{c,j} and variance abs(J_{h_l}) sigma^2_{c,j} (SPEC §4).

Base means lie on a grid inside a fundamental region (here: along the diagonal of
[0, prior_range]^n, which lies in one orthant); the group copies them to the other regions, so
the mixture is symmetric by construction. The sign bug of the reference code (SPEC §9) cannot
occur: every cluster's mean is computed from its group element's matrix.
"""

from __future__ import annotations

import math

import torch
from torch import nn

from stable_metarl.spaces import AgentSpaces


class SymmetricPrior(nn.Module):
    def __init__(self, spaces: AgentSpaces, *, sigma: float, grid_range: float, learn: bool) -> None:
        super().__init__()
        self.spaces = spaces
        C, O, n = spaces.num_channels, spaces.num_orbits, spaces.latent.dim
        # base means: orbit j at (j + 1/2) / O * range along the diagonal, the same for all channels
        base = torch.tensor([(j + 0.5) / O * grid_range for j in range(O)]).reshape(1, O, 1).expand(C, O, n)
        base_log_std = torch.full((C, O, n), math.log(sigma))
        if learn:
            self.base_means = nn.Parameter(base.clone())
            self.base_log_std = nn.Parameter(base_log_std)
        else:
            self.register_buffer("base_means", base.clone())
            self.register_buffer("base_log_std", base_log_std)
        self.register_buffer("J", torch.as_tensor(spaces.latent.matrices, dtype=torch.float32))
        self.register_buffer("absJ", torch.as_tensor(abs(spaces.latent.matrices), dtype=torch.float32))

    def forward(self) -> tuple[torch.Tensor, torch.Tensor]:
        """Means and variances (C, K, n) with cluster index k = j * |G| + l."""
        C, O, n = self.base_means.shape
        G = self.J.shape[0]
        J, absJ = self.J.to(self.base_means.dtype), self.absJ.to(self.base_means.dtype)
        means = torch.einsum("lab,cjb->cjla", J, self.base_means).reshape(C, O * G, n)
        var = torch.einsum("lab,cjb->cjla", absJ, (2 * self.base_log_std).exp()).reshape(C, O * G, n)
        return means, var
