"""Equivariant linear maps with learned coefficients over a cached intertwiner basis (SPEC §2)."""

from __future__ import annotations

import math

import torch
from torch import nn
from torch.nn import functional as F

from stable_metarl.nn.basis import intertwiner_basis
from stable_metarl.symmetry.representation import Representation, check_same_group

#: blocks whose input field is shorter than this expand by a gather (see EquivariantWeight)
_GATHER_MAX_RUN = 4


class EquivariantWeight(nn.Module):
    """Produces W: rho_in -> rho_out (and an invariant bias) from learned basis coefficients.

    For every pair of blocks (fields) (rho_i with multiplicity m_i) -> (rho_j, m_j) one basis
    B_ij of shape (r, d_j, d_i) is solved once and tiled: coefficients theta_ij (m_j, m_i, r)
    give the (m_j d_j, m_i d_i) block einsum('oir,rab->oaib'). Cost does not grow with the
    basis of the whole space. With ``ensemble=E`` every tensor gets a leading axis of E
    independent members (used for the twin critics).

    When every entry of the block is covered by at most one basis element (true for the
    regular, permutation and signed-permutation representations that hidden layers use), the
    block is one gather of the coefficients straight into the final layout, times a fixed
    (d_out, d_in) pattern of basis values. This avoids the copy-major transpose, whose tiny
    contiguous runs (d_in floats) made it the most expensive op of a training step.

    Expanded tensors are cached while parameters are unchanged and no graph is being built
    (eval, acting, target networks); in training they are rebuilt once per forward.
    """

    def __init__(
        self,
        rho_in: Representation,
        rho_out: Representation,
        *,
        bias: bool = True,
        ensemble: int | None = None,
    ) -> None:
        super().__init__()
        check_same_group(rho_in, rho_out, "EquivariantWeight")
        self.rho_in, self.rho_out = rho_in, rho_out
        self.ensemble = ensemble
        lead = () if ensemble is None else (ensemble,)
        self._pairs: list[tuple[int, int, str]] = []  # (in block, out block, param name)
        # float64 bases live outside the buffer system so that .float()/.double() round trips
        # never degrade them; they are cast per (device, dtype) on use.
        self._bases: dict[str, torch.Tensor] = {}
        self._cast: dict[tuple, torch.Tensor] = {}
        # name -> (which r, value) per entry (a, b), and the value if it is the same everywhere
        self._gather: dict[str, tuple[torch.Tensor, torch.Tensor, float | None]] = {}
        self._gather_index: dict[tuple, torch.Tensor] = {}
        # Match nn.Linear's entry variance 1/(3 fan_in) in expectation (SPEC §2: same scale).
        target_var = 1.0 / (3.0 * rho_in.dim)
        for j, (b_out, m_out) in enumerate(rho_out.blocks):
            for i, (b_in, m_in) in enumerate(rho_in.blocks):
                basis = intertwiner_basis(b_in, b_out)
                if basis.shape[0] == 0:
                    continue
                name = f"{i}_{j}"
                self._bases[name] = basis
                sparse = _disjoint_support(basis)
                # measured: the gather wins when the transpose's contiguous runs are short (C2's
                # 2 floats), the matmul when they are long enough to copy fast (D4's 8)
                if sparse is not None and b_in.dim < _GATHER_MAX_RUN:
                    which, value = sparse
                    same = bool(torch.all(value == value.flatten()[0]))
                    self._gather[name] = (which, value, float(value.flatten()[0]) if same else None)
                std = math.sqrt(target_var * b_out.dim * b_in.dim / basis.shape[0])
                coef = torch.randn(*lead, m_out, m_in, basis.shape[0], dtype=torch.float64) * std
                self.register_parameter(f"coef_{name}", nn.Parameter(coef.float()))
                self._pairs.append((i, j, name))
        self._bias_blocks: list[tuple[int, str]] = []
        if bias:
            for j, (b_out, m_out) in enumerate(rho_out.blocks):
                inv = intertwiner_basis(Representation.trivial(b_out.group), b_out)[:, :, 0]
                if inv.shape[0] == 0:
                    continue
                self._bases[f"bias_{j}"] = inv
                std = math.sqrt(target_var * b_out.dim / inv.shape[0])
                coef = torch.randn(*lead, m_out, inv.shape[0], dtype=torch.float64) * std
                self.register_parameter(f"bias_coef_{j}", nn.Parameter(coef.float()))
                self._bias_blocks.append((j, f"bias_coef_{j}"))
        self.has_bias = bias
        self._cache: tuple[tuple, torch.Tensor, torch.Tensor | None] | None = None

    # ------------------------------------------------------------------ expansion
    def _basis(self, name: str, like: torch.Tensor, source: torch.Tensor | None = None) -> torch.Tensor:
        key = (name, like.device, like.dtype)
        out = self._cast.get(key)
        if out is None:
            out = (self._bases[name] if source is None else source).to(device=like.device, dtype=like.dtype)
            self._cast[key] = out
        return out

    def _flat_index(self, name: str, coef: torch.Tensor, which: torch.Tensor) -> torch.Tensor:
        """Index into coef.flatten() of every entry of the block, in the ([E,] o, a, i, b) layout."""
        key = (name, tuple(coef.shape), coef.device)
        index = self._gather_index.get(key)
        if index is None:
            *lead, m_out, m_in, r = coef.shape
            o = torch.arange(m_out)[:, None, None, None]
            i = torch.arange(m_in)[None, None, :, None]
            per_member = (o * m_in + i) * r + which[None, :, None, :]  # (m_out, d_out, m_in, d_in)
            members = torch.arange(lead[0] if lead else 1).reshape(-1, 1, 1, 1, 1) * (m_out * m_in * r)
            index = (members + per_member).reshape(*lead, -1).to(coef.device)
            self._gather_index[key] = index
        return index

    def _expand_weight(self) -> torch.Tensor:
        lead = () if self.ensemble is None else (self.ensemble,)
        ref = next(self.parameters(), None)
        dtype = ref.dtype if ref is not None else torch.float32
        device = ref.device if ref is not None else torch.device("cpu")
        blocks_in = self.rho_in.blocks
        blocks_out = self.rho_out.blocks
        if len(blocks_in) == 1 and len(blocks_out) == 1 and self._pairs:
            return self._pair_block(*self._pairs[0], lead)
        grid: dict[tuple[int, int], torch.Tensor] = {}
        for i, j, name in self._pairs:
            grid[(i, j)] = self._pair_block(i, j, name, lead)
        rows = []
        for j, (b_out, m_out) in enumerate(blocks_out):
            cols = []
            for i, (b_in, m_in) in enumerate(blocks_in):
                blk = grid.get((i, j))
                if blk is None:
                    blk = torch.zeros(*lead, m_out * b_out.dim, m_in * b_in.dim, dtype=dtype, device=device)
                cols.append(blk)
            rows.append(torch.cat(cols, dim=-1))
        return torch.cat(rows, dim=-2)

    def _pair_block(self, i: int, j: int, name: str, lead: tuple) -> torch.Tensor:
        coef = getattr(self, f"coef_{name}")
        m_out, m_in, r = coef.shape[-3:]
        if name in self._gather:
            which, value, uniform = self._gather[name]
            d_out, d_in = which.shape
            index = self._flat_index(name, coef, which)
            # one value (orbit indicators of equal size): scale the coefficients, d_out d_in / r
            # times fewer entries than the block, the same op count
            src = coef * uniform if uniform is not None else coef
            # index_select: its backward (index_add_) is ~2.7x faster on CPU than take's (put_)
            w = src.reshape(-1).index_select(0, index.reshape(-1)).view(index.shape)
            if uniform is None:  # a contiguous full-size pattern: a broadcast over (.., 2, .., 2) views is slow
                pattern = value[None, :, None, :].expand(m_out, d_out, m_in, d_in).reshape(-1)
                w = w * self._basis(f"gather_{name}", coef, pattern)  # broadcasts over the ensemble axis
            return w.view(*lead, m_out * d_out, m_in * d_in)
        basis = self._basis(name, coef)
        d_out, d_in = basis.shape[1], basis.shape[2]
        # one matmul (m_out m_in, r) @ (r, d_out d_in), then the copy-major layout
        flat = coef.reshape(*lead, m_out * m_in, r) @ basis.reshape(r, d_out * d_in)
        return flat.view(*lead, m_out, m_in, d_out, d_in).transpose(-3, -2).reshape(*lead, m_out * d_out, m_in * d_in)

    def _expand_bias(self) -> torch.Tensor | None:
        if not self.has_bias:
            return None
        lead = () if self.ensemble is None else (self.ensemble,)
        ref = next(self.parameters(), None)
        dtype = ref.dtype if ref is not None else torch.float32
        device = ref.device if ref is not None else torch.device("cpu")
        if len(self.rho_out.blocks) == 1 and self._bias_blocks:
            coef = getattr(self, self._bias_blocks[0][1])
            return (coef @ self._basis("bias_0", coef)).reshape(*lead, self.rho_out.dim)
        have = dict(self._bias_blocks)
        parts = []
        for j, (b_out, m_out) in enumerate(self.rho_out.blocks):
            if j in have:
                coef = getattr(self, have[j])
                basis = self._basis(f"bias_{j}", coef)
                parts.append((coef @ basis).reshape(*lead, m_out * b_out.dim))
            else:
                parts.append(torch.zeros(*lead, m_out * b_out.dim, dtype=dtype, device=device))
        return torch.cat(parts, dim=-1)

    def forward(self) -> tuple[torch.Tensor, torch.Tensor | None]:
        """Returns (W of shape ([E,] d_out, d_in), bias of shape ([E,] d_out) or None)."""
        if self.training and torch.is_grad_enabled():
            self._cache = None
            return self._expand_weight(), self._expand_bias()
        # own parameters only (no submodules); dtype/device changes go through _apply
        state = tuple((p._version, p.data_ptr()) for p in self._parameters.values())
        if self._cache is None or self._cache[0] != state:
            with torch.no_grad():
                self._cache = (state, self._expand_weight(), self._expand_bias())
        return self._cache[1], self._cache[2]

    def train(self, mode: bool = True) -> EquivariantWeight:
        self._cache = None
        return super().train(mode)

    def _apply(self, fn, recurse=True):  # .to(), .double(), .cuda() invalidate the cache
        self._cache = None
        self._gather_index.clear()
        return super()._apply(fn, recurse)


def _disjoint_support(basis: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor] | None:
    """(which basis element, its value) per entry (d_out, d_in) if no entry has two, else None."""
    nonzero = basis.abs() > 1e-12
    if int(nonzero.sum(0).max()) > 1:
        return None
    which = basis.abs().argmax(0)
    value = torch.gather(basis, 0, which[None]).squeeze(0)
    return which, value


class EquivariantLinear(nn.Module):
    """y = W x + b with rho_out(g) W = W rho_in(g) and b invariant.

    Input (..., rho_in.dim) -> output (..., rho_out.dim). With ``ensemble=E`` the input is
    (E, ..., d_in) and member e uses its own weights.
    """

    def __init__(
        self, rho_in: Representation, rho_out: Representation, bias: bool = True, *, ensemble: int | None = None
    ) -> None:
        super().__init__()
        self.rho_in, self.rho_out = rho_in, rho_out
        self.ensemble = ensemble
        self.weight_source = EquivariantWeight(rho_in, rho_out, bias=bias, ensemble=ensemble)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        w, b = self.weight_source()
        if self.ensemble is None:
            return F.linear(x, w, b)
        shape = x.shape
        flat = x.reshape(shape[0], -1, shape[-1])
        out = (
            torch.bmm(flat, w.transpose(1, 2)) if b is None else torch.baddbmm(b.unsqueeze(1), flat, w.transpose(1, 2))
        )
        return out.reshape(*shape[:-1], w.shape[1])

    def extra_repr(self) -> str:
        return f"{self.rho_in.name} -> {self.rho_out.name}, ensemble={self.ensemble}"
