"""Intertwiner bases: all W with rho_out(g) W = W rho_in(g) for every g (SPEC §2).

It suffices to impose the constraint on the generators. Row-major vec(W) gives
    vec(rho_out W) = (rho_out ⊗ I) vec(W),  vec(W rho_in) = (I ⊗ rho_in^T) vec(W),
so the basis is the nullspace of the stacked (rho_out(s) ⊗ I − I ⊗ rho_in(s)^T), solved by a
float64 SVD. Bases are orthonormal in the Frobenius inner product and cached per pair.

Between permutation and signed-permutation representations (regular hidden layers) the space
has a basis of disjoint-support matrices: one (signed) indicator per orbit of the entries. The
reduced row echelon form of any basis recovers it; we return that one when it exists, because
layers can then expand their weights by a gather instead of a matmul and a transpose.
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
    sparse = _disjoint_support_basis(null)
    if sparse is not None:
        null = sparse
    basis = torch.from_numpy(np.ascontiguousarray(null.reshape(-1, d_out, d_in)))
    _CACHE[key] = basis
    return basis


def _disjoint_support_basis(null: np.ndarray) -> np.ndarray | None:
    """Rows of the reduced row echelon form of ``null`` (r, n), normalised, if their supports are
    disjoint; else None."""
    m = null.copy()
    r, n = m.shape
    row = 0
    for col in range(n):
        if row == r:
            break
        pivot = row + int(np.argmax(np.abs(m[row:, col])))
        if abs(m[pivot, col]) < 1e-9:
            continue
        m[[row, pivot]] = m[[pivot, row]]
        m[row] /= m[row, col]
        others = np.arange(r) != row
        m[others] -= np.outer(m[others, col], m[row])
        row += 1
    m[np.abs(m) < 1e-9] = 0.0
    if r == 0 or np.count_nonzero(m, axis=0).max() > 1:
        return None
    return m / np.linalg.norm(m, axis=1, keepdims=True)


def clear_basis_cache() -> None:
    _CACHE.clear()
