"""Measuring equivariance: max over every group element of |f(rho_in(g) x) - rho_out(g) f(x)|."""

from __future__ import annotations

from collections.abc import Callable, Sequence

import torch

from stable_metarl.symmetry.representation import Representation


def act(rep: Representation, g: int, x: torch.Tensor) -> torch.Tensor:
    """rho(g) applied to the last axis of x (a 1-D rep may also act on scalars, shape (...))."""
    m = torch.as_tensor(rep.matrices[g], dtype=x.dtype, device=x.device)
    if rep.dim == 1 and (x.dim() == 0 or x.shape[-1] != 1):
        return x * m[0, 0]
    return x @ m.T


def equivariance_error(
    fn: Callable[..., torch.Tensor | Sequence[torch.Tensor]],
    reps_in: Sequence[Representation],
    reps_out: Sequence[Representation],
    inputs: Sequence[torch.Tensor],
    *,
    relative: bool = False,
) -> float:
    """Largest deviation from equivariance over all group elements and all outputs.

    ``fn(*inputs)`` returns one tensor or a tuple, output i living in reps_out[i]; input i
    lives in reps_in[i]. With ``relative`` the error is divided by the output's max magnitude.
    """
    group = reps_in[0].group
    with torch.no_grad():
        base = fn(*inputs)
        base = (base,) if isinstance(base, torch.Tensor) else tuple(base)
        worst = 0.0
        for g in range(group.order):
            moved = fn(*(act(r, g, x) for r, x in zip(reps_in, inputs, strict=True)))
            moved = (moved,) if isinstance(moved, torch.Tensor) else tuple(moved)
            for r, y0, y1 in zip(reps_out, base, moved, strict=True):
                err = (act(r, g, y0) - y1).abs().max().item()
                if relative:
                    err /= max(y0.abs().max().item(), 1e-12)
                worst = max(worst, err)
    return worst
