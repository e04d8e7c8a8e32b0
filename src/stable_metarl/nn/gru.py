"""Equivariant GRU: a torch.nn.GRU whose weights are parametrised by intertwiner bases (SPEC §2).

With the hidden state in a permutation representation every gate (sigmoid, tanh, elementwise
products) commutes with the group action, so equivariant input and recurrent maps suffice.
"""

from __future__ import annotations

import torch
from torch import nn
from torch.func import functional_call

from stable_metarl.nn.gru_scan import gru_sequence
from stable_metarl.nn.linear import EquivariantWeight
from stable_metarl.nn.mlp import check_pointwise_safe
from stable_metarl.symmetry.representation import Representation


class EquivariantGRU(nn.Module):
    """Single-layer batch-first GRU: input (B, T, rho_in.dim) -> (outputs (B, T, H), h_T (B, H))."""

    def __init__(self, rho_in: Representation, rho_hidden: Representation) -> None:
        super().__init__()
        check_pointwise_safe(rho_hidden, "EquivariantGRU hidden state")
        self.rho_in, self.rho_hidden = rho_in, rho_hidden
        # torch's gate order: reset, update, new.
        self.input_maps = nn.ModuleList(EquivariantWeight(rho_in, rho_hidden) for _ in range(3))
        self.hidden_maps = nn.ModuleList(EquivariantWeight(rho_hidden, rho_hidden) for _ in range(3))
        self._gru = nn.GRU(rho_in.dim, rho_hidden.dim, batch_first=True)
        for p in list(self._gru.parameters()):
            p.requires_grad_(False)  # placeholders only; real weights come from the bases

    def _weights(self) -> dict[str, torch.Tensor]:
        wi, bi = zip(*(m() for m in self.input_maps), strict=True)
        wh, bh = zip(*(m() for m in self.hidden_maps), strict=True)
        return {
            "weight_ih_l0": torch.cat(wi, 0),
            "weight_hh_l0": torch.cat(wh, 0),
            "bias_ih_l0": torch.cat(bi, 0),
            "bias_hh_l0": torch.cat(bh, 0),
        }

    def forward(self, x: torch.Tensor, h0: torch.Tensor | None = None) -> tuple[torch.Tensor, torch.Tensor]:
        w = self._weights()
        if torch.is_grad_enabled():
            # training: the hand-written backward takes about half the time of autograd through nn.GRU
            out = gru_sequence(x, w["weight_ih_l0"], w["weight_hh_l0"], w["bias_ih_l0"], w["bias_hh_l0"], h0)
            return out, out[:, -1]
        if x.shape[1] == 1 and h0 is not None:
            # one step while acting: the cell op gives nn.GRU's numbers bit for bit, without the
            # overhead of a functional call on every step
            h = torch.gru_cell(x[:, 0], h0, w["weight_ih_l0"], w["weight_hh_l0"], w["bias_ih_l0"], w["bias_hh_l0"])
            return h[:, None], h
        # inference on sequences (relabeling): torch's fused forward is the fastest
        args = (x,) if h0 is None else (x, h0.unsqueeze(0))
        out, h = functional_call(self._gru, w, args)
        return out, h.squeeze(0)
