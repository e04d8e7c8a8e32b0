"""Equivariant linear maps with learned coefficients over a cached intertwiner basis (SPEC §2)."""

from __future__ import annotations

import math
from collections.abc import Callable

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

    A field-major block (``rep.copies(n, layout="field-major")``, what ``regular_hidden``
    gives) is tiled the same way over its n copies, with the basis solved on its base; the
    block is then built as (d_out, d_in, m_out, m_in) and its copy axes moved inward, a copy
    whose contiguous runs are m_in floats long instead of d_in.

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
        if ensemble is not None and (isinstance(ensemble, bool) or not isinstance(ensemble, int) or ensemble < 1):
            raise ValueError(f"ensemble={ensemble!r}: expected an integer >= 1, or None for a single layer")
        self.rho_in, self.rho_out = rho_in, rho_out
        self.ensemble = ensemble
        lead = () if ensemble is None else (ensemble,)
        self._pairs: list[tuple[int, int, str]] = []  # (in block, out block, param name)
        fields_in, fields_out = _fields(rho_in), _fields(rho_out)
        self._fields_in, self._fields_out = fields_in, fields_out
        # float64 bases live outside the buffer system so that .float()/.double() round trips
        # never degrade them; each plan casts them to its parameters' dtype and device.
        self._bases: dict[str, torch.Tensor] = {}
        # name -> (which r, value) per entry (a, b), and the value if it is the same everywhere
        self._gather: dict[str, tuple[torch.Tensor, torch.Tensor, float | None]] = {}
        # Match nn.Linear's entry variance 1/(3 fan_in) in expectation (SPEC §2: same scale).
        target_var = 1.0 / (3.0 * rho_in.dim)
        for j, (b_out, outer_out, inner_out) in enumerate(fields_out):
            for i, (b_in, outer_in, inner_in) in enumerate(fields_in):
                basis = intertwiner_basis(b_in, b_out)
                if basis.shape[0] == 0:
                    continue
                name = f"{i}_{j}"
                m_out, m_in = outer_out * inner_out, outer_in * inner_in
                self._bases[name] = basis
                sparse = _disjoint_support(basis)
                # measured: the gather wins when the transpose's contiguous runs are short (C2's
                # 2 floats), the matmul when they are long enough to copy fast (D4's 8)
                copy_major = inner_in == inner_out == 1
                if copy_major and sparse is not None and b_in.dim < _GATHER_MAX_RUN:
                    which, value = sparse
                    same = bool(torch.all(value == value.flatten()[0]))
                    self._gather[name] = (which, value, float(value.flatten()[0]) if same else None)
                std = math.sqrt(target_var * b_out.dim * b_in.dim / basis.shape[0])
                coef = (torch.randn(*lead, m_out, m_in, basis.shape[0], dtype=torch.float64) * std).float()
                if inner_in > 1:
                    # same shape and values, stored basis-major, so that the expansion's
                    # movedim(-1, -3) is one contiguous (r, m_out m_in) operand (grads and
                    # optimiser state follow a parameter's strides)
                    coef = coef.movedim(-1, -3).contiguous().movedim(-3, -1)
                self.register_parameter(f"coef_{name}", nn.Parameter(coef))
                self._pairs.append((i, j, name))
        self._bias_blocks: list[tuple[int, str]] = []
        if bias:
            for j, (b_out, outer_out, inner_out) in enumerate(fields_out):
                m_out = outer_out * inner_out
                inv = intertwiner_basis(Representation.trivial(b_out.group), b_out)[:, :, 0]
                if inv.shape[0] == 0:
                    continue
                self._bases[f"bias_{j}"] = inv
                std = math.sqrt(target_var * b_out.dim / inv.shape[0])
                coef = (torch.randn(*lead, m_out, inv.shape[0], dtype=torch.float64) * std).float()
                if inner_out > 1:  # stored transposed: read as (k, copies)
                    coef = coef.transpose(-1, -2).contiguous().transpose(-1, -2)
                self.register_parameter(f"bias_coef_{j}", nn.Parameter(coef))
                self._bias_blocks.append((j, f"bias_coef_{j}"))
        self.has_bias = bias
        self._cache: tuple[tuple, torch.Tensor, torch.Tensor | None] | None = None
        self._plan: tuple[Callable[[dict], torch.Tensor], Callable[[dict], torch.Tensor | None]] | None = None

    # ------------------------------------------------------------------ expansion
    # Each block pair's expansion is planned once per dtype and device: a closure holding the
    # cast bases, index tables and shapes, so that a training step runs only the tensor ops.
    # At these sizes Python bookkeeping per call costs as much as the ops (bench_layers.py).
    def _flat_index(self, coef: torch.Tensor, which: torch.Tensor) -> torch.Tensor:
        """Index into coef.flatten() of every entry of the block, in the ([E,] o, a, i, b) layout."""
        *lead, m_out, m_in, r = coef.shape
        o = torch.arange(m_out)[:, None, None, None]
        i = torch.arange(m_in)[None, None, :, None]
        per_member = (o * m_in + i) * r + which[None, :, None, :]  # (m_out, d_out, m_in, d_in)
        members = torch.arange(lead[0] if lead else 1).reshape(-1, 1, 1, 1, 1) * (m_out * m_in * r)
        return (members + per_member).reshape(*lead, -1).to(coef.device)

    def _pair_plan(self, i: int, j: int, name: str, lead: tuple) -> Callable[[torch.Tensor], torch.Tensor]:
        coef = self._parameters[f"coef_{name}"]
        m_out, m_in, r = coef.shape[-3:]
        basis = self._bases[name]
        d_out, d_in = basis.shape[1], basis.shape[2]
        shape = (*lead, m_out * d_out, m_in * d_in)
        if name in self._gather:
            which, value, uniform = self._gather[name]
            index = self._flat_index(coef, which)
            flat_index, index_shape = index.reshape(-1), index.shape
            # index_select: its backward (index_add_) is ~2.7x faster on CPU than take's (put_)
            if uniform is not None:
                # one value (orbit indicators of equal size): scale the coefficients, d_out d_in / r
                # times fewer entries than the block, the same op count
                return lambda c: (c * uniform).reshape(-1).index_select(0, flat_index).view(shape)
            # a contiguous full-size pattern: a broadcast over (.., 2, .., 2) views is slow
            pattern = value[None, :, None, :].expand(m_out, d_out, m_in, d_in).reshape(-1).to(coef)
            return lambda c: (c.reshape(-1).index_select(0, flat_index).view(index_shape) * pattern).view(shape)
        _, outer_out, inner_out = self._fields_out[j]
        _, outer_in, inner_in = self._fields_in[i]
        n = len(lead)
        if inner_in == 1:
            # one matmul (m_out m_in, r) @ (r, d_out d_in), then copy o = o1 * inner_out + o2
            # to unit (o1, a, o2): runs of d_in floats stay contiguous
            b = basis.reshape(r, d_out * d_in).to(coef)
            mm = (*lead, m_out * m_in, r)
            if inner_out == 1:  # copy-major both sides
                grid = (*lead, m_out, m_in, d_out, d_in)
                return lambda c: (c.reshape(mm) @ b).view(grid).transpose(-3, -2).reshape(shape)
            grid = (*lead, outer_out, inner_out, m_in, d_out, d_in)
            order = (*range(n), n, n + 3, n + 1, n + 2, n + 4)
            return lambda c: (c.reshape(mm) @ b).view(grid).permute(order).reshape(shape)
        # field-major input: (d_out d_in, r) @ (r, m_out m_in) keeps runs of the input's inner
        # copies contiguous; the coefficients are stored basis-major, so the operand is a view
        bt = basis.reshape(r, d_out * d_in).t().contiguous().to(coef)
        mm = (*lead, r, m_out * m_in)
        grid = (*lead, d_out, d_in, outer_out, inner_out, outer_in, inner_in)
        order = (*range(n), n + 2, n, n + 3, n + 4, n + 1, n + 5)
        return lambda c: (bt @ c.movedim(-1, -3).reshape(mm)).view(grid).permute(order).reshape(shape)

    def _bias_plan(self, j: int, lead: tuple) -> Callable[[torch.Tensor], torch.Tensor]:
        coef = self._parameters[f"bias_coef_{j}"]
        b_out, outer, inner = self._fields_out[j]
        basis = self._bases[f"bias_{j}"].to(coef)  # (k, d)
        size = (*lead, outer * inner * b_out.dim)
        if inner == 1:
            return lambda c: (c @ basis).reshape(size)  # ([E,] copies, d), copy-major
        # field-major: copy o = o1 * inner + o2 sits at unit (o1, a, o2); (d, k) @ (k, copies)
        # lays out a single tile without a copy (the coefficients are stored transposed)
        bt = basis.t().contiguous()
        if not lead and outer == 1:
            return lambda c: F.linear(bt, c).view(-1)  # one call: bt @ c.T
        grid = (*lead, b_out.dim, outer, inner)
        return lambda c: (bt @ c.transpose(-1, -2)).view(grid).transpose(-3, -2).reshape(size)

    def _build_plan(self) -> tuple[Callable[[dict], torch.Tensor], Callable[[dict], torch.Tensor | None]]:
        """(weight(params), bias(params)); parameters are passed in, never captured, so that a
        copied module can never compute with its original's parameters."""
        lead = () if self.ensemble is None else (self.ensemble,)
        ref = next(iter(self._parameters.values()), None)
        dtype, device = (ref.dtype, ref.device) if ref is not None else (torch.float32, torch.device("cpu"))
        params = self._parameters
        pairs = [
            (i, j, f"coef_{name}", _reshape_if_same(self._pair_plan(i, j, name, lead), params[f"coef_{name}"]))
            for i, j, name in self._pairs
        ]
        biases = {j: (key, _reshape_if_same(self._bias_plan(j, lead), params[key])) for j, key in self._bias_blocks}
        fields_in, fields_out = self._fields_in, self._fields_out
        if len(self.rho_in.blocks) == 1 and len(self.rho_out.blocks) == 1 and pairs:
            weight = _reads(*pairs[0][2:])
        else:  # a grid of blocks; a pair without a basis is a zero block, made once here
            blocks = {(i, j): _reads(key, plan) for i, j, key, plan in pairs}
            grid = [
                [
                    blocks.get((i, j))
                    or _constant(torch.zeros(*lead, mo * no * bo.dim, mi * ni * bi.dim, dtype=dtype, device=device))
                    for i, (bi, mi, ni) in enumerate(fields_in)
                ]
                for j, (bo, mo, no) in enumerate(fields_out)
            ]

            def weight(params: dict) -> torch.Tensor:
                return torch.cat([torch.cat([cell(params) for cell in row], dim=-1) for row in grid], dim=-2)

        if not self.has_bias:
            bias = _constant(None)
        elif len(self.rho_out.blocks) == 1 and biases:
            bias = _reads(*biases[0])
        else:
            parts = [
                _reads(*biases[j])
                if j in biases
                else _constant(torch.zeros(*lead, mo * no * bo.dim, dtype=dtype, device=device))
                for j, (bo, mo, no) in enumerate(fields_out)
            ]

            def bias(params: dict) -> torch.Tensor | None:
                return torch.cat([part(params) for part in parts], dim=-1)

        return weight, bias

    def _expand(self) -> tuple[torch.Tensor, torch.Tensor | None]:
        if self._plan is None:
            self._plan = self._build_plan()
        weight, bias = self._plan
        return weight(self._parameters), bias(self._parameters)

    def __getstate__(self) -> dict:
        # plans are closures over cast bases: rebuilt on use, never pickled or deep-copied
        state = self.__dict__.copy()
        state["_plan"] = None
        state["_cache"] = None
        return state

    def forward(self) -> tuple[torch.Tensor, torch.Tensor | None]:
        """Returns (W of shape ([E,] d_out, d_in), bias of shape ([E,] d_out) or None)."""
        if self.training and torch.is_grad_enabled():
            if self._cache is not None:
                self._cache = None
            return self._expand()
        # own parameters only (no submodules); dtype/device changes go through _apply
        state = tuple((p._version, p.data_ptr()) for p in self._parameters.values())
        if self._cache is None or self._cache[0] != state:
            with torch.no_grad():
                self._cache = (state, *self._expand())
        return self._cache[1], self._cache[2]

    def train(self, mode: bool = True) -> EquivariantWeight:
        self._cache = None
        return super().train(mode)

    def _apply(self, fn, recurse=True):  # .to(), .double(), .cuda() invalidate the cache and plan
        self._cache = None
        self._plan = None
        return super()._apply(fn, recurse)


def _reshape_if_same(plan: Callable[[torch.Tensor], torch.Tensor], coef: torch.Tensor) -> Callable:
    """``plan``, or a plain reshape of the coefficients where that is the same map: a block whose
    basis is the 1x1 identity (every block of the trivial group) would multiply by 1 and copy, a
    large share of a trivial-group SAC update (benchmarks/bench_sac.py). Decided on distinct
    coefficients (1, 2, 3, ...; no random stream is touched), so a reshape is used only where it
    gives exactly the plan's matrix."""
    if coef.numel() >= 2**24:  # beyond float32's exact integers the probe's values could repeat
        return plan
    with torch.no_grad():
        probe = torch.empty_like(coef)  # the parameter's strides: what the plan will see
        probe.copy_(torch.arange(1, coef.numel() + 1, dtype=coef.dtype, device=coef.device).reshape(coef.shape))
        out = plan(probe)
        if out.numel() != probe.numel() or not torch.equal(out, probe.reshape(out.shape)):
            return plan
    shape = out.shape
    return lambda c: c.reshape(shape)


def _reads(key: str, plan: Callable[[torch.Tensor], torch.Tensor]) -> Callable[[dict], torch.Tensor]:
    return lambda params: plan(params[key])


def _constant(t: torch.Tensor | None) -> Callable[[dict], torch.Tensor | None]:
    return lambda params: t


def _fields(rep: Representation) -> list[tuple[Representation, int, int]]:
    """Per block: (the representation a basis is solved on, outer copies, field-major copies).

    Units of a block lie as (outer copy, component, field-major copy); a copy-major block has
    one field-major copy, a field-major tile (``copies(n, layout="field-major")``) n of them.
    """
    out = []
    for block, mult in rep.blocks:
        if block.tile is None:
            out.append((block, mult, 1))
        else:
            base, n = block.tile
            out.append((base, mult, n))
    return out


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
        if x.shape[-1:] != (self.rho_in.dim,):
            raise ValueError(
                f"EquivariantLinear: input of shape {tuple(x.shape)}, expected (..., {self.rho_in.dim}) "
                f"for the input representation {self.rho_in.name!r}"
            )
        if self.ensemble is not None and (x.dim() < 2 or x.shape[0] != self.ensemble):
            raise ValueError(
                f"EquivariantLinear: input of shape {tuple(x.shape)}, expected ({self.ensemble}, ..., "
                f"{self.rho_in.dim}) for an ensemble of {self.ensemble}"
            )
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
