"""Intertwiner bases: all W with rho_out(g) W = W rho_in(g) for every g (SPEC §2).

It suffices to impose the constraint on the generators. Row-major vec(W) gives
    vec(rho_out W) = (rho_out ⊗ I) vec(W),  vec(W rho_in) = (I ⊗ rho_in^T) vec(W),
so the basis is the nullspace of the stacked (rho_out(s) ⊗ I − I ⊗ rho_in(s)^T), solved by a
float64 SVD. Bases are orthonormal in the Frobenius inner product and cached per pair.
"""

from __future__ import annotations

import numpy as np
import torch

from stable_metarl.symmetry.representation import Representation, check_same_group

_NULL_TOL = 1e-9
_CACHE: dict[tuple[str, str], torch.Tensor] = {}


def intertwiner_basis(rho_in: Representation, rho_out: Representation) -> torch.Tensor:
    """Orthonormal basis of Hom_G(rho_in, rho_out), float64 tensor of shape (r, d_out, d_in)."""
    check_same_group(rho_in, rho_out, "intertwiner_basis")
    key = (rho_in.key, rho_out.key)
    cached = _CACHE.get(key)
    if cached is not None:
        return cached
    d_in, d_out = rho_in.dim, rho_out.dim
    constraints = [
        np.kron(a_out, np.eye(d_in)) - np.kron(np.eye(d_out), a_in.T)
        for a_in, a_out in zip(rho_in.generator_matrices, rho_out.generator_matrices, strict=True)
    ]
    if constraints:
        stacked = np.concatenate(constraints, axis=0)
        _, sing, vt = np.linalg.svd(stacked, full_matrices=True)
        rank = int(np.sum(sing > _NULL_TOL * max(1.0, sing.max(initial=0.0))))
        null = vt[rank:]
    else:  # trivial group: every matrix intertwines
        null = np.eye(d_out * d_in)
    basis = torch.from_numpy(np.ascontiguousarray(null.reshape(-1, d_out, d_in)))
    _CACHE[key] = basis
    return basis


def clear_basis_cache() -> None:
    _CACHE.clear()
