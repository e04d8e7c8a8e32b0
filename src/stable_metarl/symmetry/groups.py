"""Built-in groups: trivial, cyclic, dihedral, reflection and direct products (SPEC §1)."""

from __future__ import annotations

import numpy as np

from stable_metarl.symmetry.group import FiniteGroup


def rotation_matrix(angle: float) -> np.ndarray:
    c, s = np.cos(angle), np.sin(angle)
    # rounding makes rotations by multiples of 90° exact signed permutations (cos(pi/2) = 6e-17)
    return np.round(np.array([[c, -s], [s, c]]), 15) + 0.0


def trivial_group() -> FiniteGroup:
    """The group with one element; equivariant layers over it are ordinary layers."""
    return FiniteGroup.from_generators([], name="trivial")


def cyclic(n: int) -> FiniteGroup:
    """C_n as rotations of the plane by multiples of 2*pi/n (C_2 as the 1-D reflection x -> -x)."""
    if n < 1:
        raise ValueError(f"cyclic(n): n must be >= 1, got {n}")
    if n == 1:
        return trivial_group()
    if n == 2:
        return FiniteGroup.from_generators([np.array([[-1.0]])], name="C2")
    return FiniteGroup.from_generators([rotation_matrix(2 * np.pi / n)], name=f"C{n}")


def reflection() -> FiniteGroup:
    """C_2 acting on the line by x -> -x (the Toy1D mirror symmetry)."""
    return cyclic(2)


def dihedral(n: int) -> FiniteGroup:
    """D_n (order 2n): rotations by 2*pi/n and the reflection across the first axis."""
    if n < 2:
        raise ValueError(f"dihedral(n): n must be >= 2, got {n}")
    flip = np.array([[1.0, 0.0], [0.0, -1.0]])
    return FiniteGroup.from_generators([rotation_matrix(2 * np.pi / n), flip], name=f"D{n}")


def direct_product(g: FiniteGroup, h: FiniteGroup) -> FiniteGroup:
    """G x H, built from block-diagonal generators (g, I) and (I, h)."""
    dg, dh = g.dim, h.dim
    gens = []
    for a in g.generators:
        m = np.eye(dg + dh)
        m[:dg, :dg] = a
        gens.append(m)
    for b in h.generators:
        m = np.eye(dg + dh)
        m[dg:, dg:] = b
        gens.append(m)
    return FiniteGroup.from_generators(gens, name=f"{g.name}x{h.name}")
