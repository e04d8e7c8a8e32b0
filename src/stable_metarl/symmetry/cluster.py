"""The cluster permutation P_g of SPEC §1.

K clusters are split into K/|G| orbits of |G| clusters each; inside an orbit cluster l stands
for group element h_l and g sends it to the cluster of g*h_l (left regular action). P is
therefore K/|G| copies of the regular representation.
"""

from __future__ import annotations

from stable_metarl.symmetry.group import FiniteGroup
from stable_metarl.symmetry.representation import Representation


def cluster_permutation(group: FiniteGroup, num_clusters: int) -> Representation:
    """P_g acting on one-hot cluster indices k in {0..K-1}."""
    if num_clusters < 1 or num_clusters % group.order:
        raise ValueError(
            f"num_clusters={num_clusters} must be a positive multiple of the group order |{group.name}|={group.order}"
        )
    rep = Representation.regular(group).copies(num_clusters // group.order)
    rep.name = f"P({num_clusters})"
    return rep
