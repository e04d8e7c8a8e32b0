"""The representations every STABLE network is built from (SPEC §1, §4)."""

from __future__ import annotations

from dataclasses import dataclass

from stable_metarl.envs.task import EnvSymmetry
from stable_metarl.replay.transition import TransitionLayout
from stable_metarl.symmetry import Representation, cluster_permutation, direct_sum, trivial_group
from stable_metarl.symmetry.group import FiniteGroup


@dataclass(frozen=True)
class AgentSpaces:
    """Representations of state (L), action (K), latent (J), clusters (P), and the sizes.

    With the trivial group every representation is trivial and every network is plain.
    """

    group: FiniteGroup
    state: Representation  # L
    action: Representation  # K, signed permutation
    latent: Representation  # J, signed permutation
    clusters: Representation  # P on one channel's K clusters
    num_channels: int  # C

    @property
    def trivial(self) -> Representation:
        return Representation.trivial(self.group)

    @property
    def num_clusters(self) -> int:
        return self.clusters.dim

    @property
    def num_orbits(self) -> int:
        return self.num_clusters // self.group.order

    @property
    def channels(self) -> Representation:
        """One-hot c: C invariant entries."""
        return self.trivial.copies(self.num_channels)

    @property
    def layout(self) -> TransitionLayout:
        return TransitionLayout(self.state.dim, self.action.dim)

    @property
    def transition(self) -> Representation:
        """The representation of ``layout``, (s, a, r, s', mask, r - r_prev): L + K + 1 + L + 1 + 1."""
        return direct_sum(self.state, self.action, self.trivial, self.state, self.trivial, self.trivial)

    @property
    def orbit_latent(self) -> Representation:
        """Means of the |G| clusters of one orbit: regular (x) J (cluster l <-> element h_l)."""
        return Representation.regular(self.group).kron(self.latent)


def build_spaces(
    symmetry: EnvSymmetry, *, latent_dim: int, num_clusters: int, num_channels: int, equivariant: bool
) -> AgentSpaces:
    """Spaces for an env's declared symmetry, or all-trivial ones for the non-equivariant baseline.

    J is the representation of the task parameter (the latent lives where goals live): the
    env's ``task_rep``, or its state representation when none is declared. J must be a signed
    permutation of the latent's dimension; with the trivial group J is trivial of any dimension.
    """
    if not equivariant:
        g = trivial_group()
        plain = Representation.trivial(g)
        return AgentSpaces(
            g,
            plain.copies(symmetry.state_rep.dim),
            plain.copies(symmetry.action_rep.dim),
            plain.copies(latent_dim),
            cluster_permutation(g, num_clusters),
            num_channels,
        )
    group = symmetry.group
    latent = symmetry.parameter_rep
    if group.order == 1:
        latent = Representation.trivial(group).copies(latent_dim)
    if latent.dim != latent_dim or not latent.is_monomial():
        raise ValueError(
            f"encoder.latent_dim={latent_dim}: the latent representation J is the task-parameter "
            f"representation {latent.name!r} (dim {latent.dim}), which must be a signed permutation "
            "of the same dimension"
        )
    return AgentSpaces(
        group, symmetry.state_rep, symmetry.action_rep, latent, cluster_permutation(group, num_clusters), num_channels
    )
