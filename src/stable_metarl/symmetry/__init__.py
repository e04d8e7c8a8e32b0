"""Finite groups and their representations."""

from stable_metarl.symmetry.cluster import cluster_permutation
from stable_metarl.symmetry.group import DEFAULT_MAX_ORDER, FiniteGroup
from stable_metarl.symmetry.groups import cyclic, dihedral, direct_product, reflection, rotation_matrix, trivial_group
from stable_metarl.symmetry.representation import Representation, character_inner_product, direct_sum

__all__ = [
    "DEFAULT_MAX_ORDER",
    "FiniteGroup",
    "Representation",
    "character_inner_product",
    "cluster_permutation",
    "cyclic",
    "dihedral",
    "direct_product",
    "direct_sum",
    "reflection",
    "rotation_matrix",
    "trivial_group",
]
