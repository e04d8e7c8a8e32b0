"""Groups and representations used across the equivariance tests."""

from __future__ import annotations

import numpy as np

from stable_metarl.symmetry import FiniteGroup, Representation, cyclic, dihedral, direct_product, rotation_matrix


def s3_from_2d_irrep() -> FiniteGroup:
    flip = np.array([[1.0, 0.0], [0.0, -1.0]])
    return FiniteGroup.from_generators([rotation_matrix(2 * np.pi / 3), flip], name="S3")


GROUPS = {
    "C2": lambda: cyclic(2),
    "C3": lambda: cyclic(3),
    "C4": lambda: cyclic(4),
    "C6": lambda: cyclic(6),
    "D3": lambda: dihedral(3),
    "D4": lambda: dihedral(4),
    "C2xC2": lambda: direct_product(cyclic(2), cyclic(2)),
    "C2xC3": lambda: direct_product(cyclic(2), cyclic(3)),
    "S3": s3_from_2d_irrep,
}


def signed_permutation_rep(group: FiniteGroup) -> Representation:
    """A signed-permutation rep for any group: the defining rep when it is monomial,
    otherwise regular (x) sign."""
    d = Representation.defining(group)
    if d.is_monomial():
        return d
    return Representation.regular(group).kron(Representation.sign(group))


def reps_for(group: FiniteGroup) -> dict[str, Representation]:
    reps = {
        "trivial": Representation.trivial(group),
        "sign": Representation.sign(group),
        "regular": Representation.regular(group),
        "defining": Representation.defining(group),
        "signed_perm": signed_permutation_rep(group),
    }
    reps["sum"] = reps["trivial"] + reps["defining"] + reps["regular"].copies(2)
    return reps
