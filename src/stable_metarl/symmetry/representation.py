"""Linear representations of finite groups (SPEC §1).

A representation is first-class and named; a direct sum remembers its blocks ("fields") and
their multiplicities so that equivariant layers can solve one small basis per block pair and
tile it, instead of one huge basis for the whole feature space.
"""

from __future__ import annotations

import hashlib
from collections.abc import Sequence

import numpy as np

from stable_metarl.symmetry.group import FiniteGroup

_TOL = 1e-8


class Representation:
    """rho: G -> GL(d), stored as one matrix per group element.

    Attributes:
        group: the group represented.
        matrices: numpy array (|G|, d, d), in the group's element order.
        generator_matrices: the images of the group's generators.
        blocks: the direct-sum structure as a list of (irreducible-or-atomic rep, multiplicity);
            an atomic representation is its own single block.
        tile: (base, n) when this is n copies of base laid out field-major (see ``copies``),
            else None; it is one block, but layers solve their bases on ``base``.
    """

    def __init__(
        self,
        group: FiniteGroup,
        matrices: np.ndarray,
        *,
        name: str,
        blocks: list[tuple[Representation, int]] | None = None,
        tile: tuple[Representation, int] | None = None,
    ) -> None:
        self.group = group
        self.matrices = np.asarray(matrices, dtype=np.float64)
        self.name = name
        self.blocks = blocks if blocks is not None else [(self, 1)]
        self.tile = tile
        self.generator_matrices = [self.matrices[group.index_of(g)] for g in group.generators]
        self.key = hashlib.sha1(group.key + self.matrices.round(8).tobytes()).hexdigest()

    # ----------------------------------------------------------------- construction
    @classmethod
    def from_generators(
        cls, group: FiniteGroup, generators: Sequence[np.ndarray], *, name: str = "rho"
    ) -> Representation:
        """Extend generator images along the group's words; ValueError if not a homomorphism."""
        gens = [np.atleast_2d(np.asarray(g, dtype=np.float64)) for g in generators]
        if len(gens) != group.num_generators:
            raise ValueError(
                f"representation {name!r}: got {len(gens)} generator matrices, group "
                f"{group.name!r} has {group.num_generators} generators"
            )
        dim = gens[0].shape[0] if gens else 1
        for i, g in enumerate(gens):
            if g.shape != (dim, dim):
                raise ValueError(
                    f"representation {name!r}: generator matrix {i} has shape {g.shape}, expected ({dim}, {dim})"
                )
            if not np.isfinite(g).all():
                raise ValueError(f"representation {name!r}: generator matrix {i} has non-finite entries")
        mats = np.empty((group.order, dim, dim))
        for e, word in enumerate(group.words):
            m = np.eye(dim)
            for s in reversed(word):
                m = gens[s] @ m
            mats[e] = m
        _check_homomorphism(group, mats, name)
        return cls(group, mats, name=name)

    @classmethod
    def defining(cls, group: FiniteGroup) -> Representation:
        """The faithful representation the group was built from."""
        return cls(group, group.elements.copy(), name=f"defining({group.name})")

    @classmethod
    def trivial(cls, group: FiniteGroup, dim: int = 1) -> Representation:
        mats = np.broadcast_to(np.eye(dim), (group.order, dim, dim)).copy()
        return cls(group, mats, name="trivial" if dim == 1 else f"trivial^{dim}")

    @classmethod
    def regular(cls, group: FiniteGroup) -> Representation:
        """Left regular representation: rho(g) e_h = e_{g h}."""
        n = group.order
        mats = np.zeros((n, n, n))
        for g in range(n):
            mats[g, group.cayley[g], np.arange(n)] = 1.0
        return cls(group, mats, name="regular")

    @classmethod
    def permutation(
        cls, group: FiniteGroup, generator_perms: Sequence[Sequence[int]], *, name: str = "perm"
    ) -> Representation:
        """From an action on indices: generator s sends index i to generator_perms[s][i]."""
        gens = []
        for s, perm in enumerate(generator_perms):
            perm = list(perm)
            if sorted(perm) != list(range(len(perm))):
                raise ValueError(f"representation {name!r}: generator {s} action {perm} is not a permutation")
            p = np.zeros((len(perm), len(perm)))
            p[perm, np.arange(len(perm))] = 1.0
            gens.append(p)
        return cls.from_generators(group, gens, name=name)

    @classmethod
    def sign(cls, group: FiniteGroup) -> Representation:
        """det of the defining representation: +1 on rotations, -1 on reflections."""
        dets = np.sign(np.linalg.det(group.elements)).reshape(-1, 1, 1)
        return cls(group, dets, name="sign")

    # ----------------------------------------------------------------- combinators
    def __add__(self, other: Representation) -> Representation:
        return direct_sum(self, other)

    def __mul__(self, copies: int) -> Representation:
        return self.copies(copies)

    def copies(self, n: int, *, layout: str = "copy-major") -> Representation:
        """Direct sum of n copies of this representation, in one of two unit orders.

        ``copy-major``: copy o holds units o*d .. o*d + d - 1 (block-diagonal matrices).
        ``field-major``: component a of every copy lies together, unit a*n + o, so
        rho(g) = kron(rho_self(g), I_n). The same representation up to a permutation of units,
        but a layer's weight between two such spaces is built from copies of n-long rows,
        which makes expanding it in training markedly cheaper (benchmarks/bench_layers.py).
        """
        if n < 1:
            raise ValueError(f"representation {self.name!r}: number of copies must be >= 1, got {n}")
        if layout == "copy-major":
            return direct_sum(*([self] * n))
        if layout != "field-major":
            raise ValueError(f"copies(layout={layout!r}): expected 'copy-major' or 'field-major'")
        if self.tile is not None or len(self.blocks) != 1 or self.blocks[0][1] != 1:
            raise ValueError(
                f"copies(layout='field-major') of {self.name!r}: expected an atomic representation "
                "(one block, not a direct sum or a field-major tile)"
            )
        mats = np.stack([np.kron(m, np.eye(n)) for m in self.matrices])
        return Representation(self.group, mats, name=f"{n}x{self.name}[field-major]", tile=(self, n))

    def abs(self) -> Representation:
        """Entrywise absolute value; a representation when self is monomial (signed permutation)."""
        if not self.is_monomial():
            raise ValueError(f"abs() of representation {self.name!r}: it is not monomial (signed permutation)")
        if self.tile is not None:
            base, n = self.tile
            return base.abs().copies(n, layout="field-major")
        atomic = self.blocks[0][0] is self
        blocks = None if atomic else [(b.abs(), m) for b, m in self.blocks]
        return Representation(self.group, np.abs(self.matrices), name=f"abs({self.name})", blocks=blocks)

    def kron(self, other: Representation) -> Representation:
        check_same_group(self, other, "kron")
        mats = np.stack([np.kron(a, b) for a, b in zip(self.matrices, other.matrices, strict=True)])
        return Representation(self.group, mats, name=f"({self.name} x {other.name})")

    def character(self) -> np.ndarray:
        return np.trace(self.matrices, axis1=1, axis2=2)

    def is_monomial(self) -> bool:
        """Every matrix is a signed permutation matrix."""
        m = self.matrices
        nz = np.abs(m) > _TOL
        ok_entries = np.all(~nz | (np.abs(np.abs(m) - 1.0) < _TOL))
        return bool(ok_entries and np.all(nz.sum(axis=1) == 1) and np.all(nz.sum(axis=2) == 1))

    def is_permutation(self) -> bool:
        """Every matrix is a permutation matrix (commutes with pointwise nonlinearities)."""
        return self.is_monomial() and bool(np.all(self.matrices > -_TOL))

    @property
    def dim(self) -> int:
        return self.matrices.shape[1]

    def __call__(self, g: int) -> np.ndarray:
        return self.matrices[g]

    def __repr__(self) -> str:
        return f"Representation({self.name!r}, dim={self.dim}, group={self.group.name!r})"


def direct_sum(*reps: Representation) -> Representation:
    """Block-diagonal sum; keeps the block structure (adjacent equal blocks are merged)."""
    if not reps:
        raise ValueError("direct_sum needs at least one representation")
    for r in reps[1:]:
        check_same_group(reps[0], r, "direct_sum")
    group = reps[0].group
    dims = [r.dim for r in reps]
    total = sum(dims)
    mats = np.zeros((group.order, total, total))
    offset = 0
    for r in reps:
        mats[:, offset : offset + r.dim, offset : offset + r.dim] = r.matrices
        offset += r.dim
    blocks: list[tuple[Representation, int]] = []
    for r in reps:
        for b, m in r.blocks:
            if blocks and blocks[-1][0].key == b.key:
                blocks[-1] = (blocks[-1][0], blocks[-1][1] + m)
            else:
                blocks.append((b, m))
    name = " + ".join(f"{m}x{b.name}" if m > 1 else b.name for b, m in blocks)
    return Representation(group, mats, name=name, blocks=blocks)


def character_inner_product(a: Representation, b: Representation) -> float:
    """(1/|G|) sum_g chi_a(g) chi_b(g): the dimension of Hom_G(a, b) for real representations."""
    check_same_group(a, b, "character_inner_product")
    return float(np.mean(a.character() * b.character()))


def check_same_group(a: Representation, b: Representation, what: str) -> None:
    if not a.group.same_as(b.group):
        raise ValueError(
            f"{what}: representation {a.name!r} is of group {a.group.name!r} (order {a.group.order}) "
            f"but {b.name!r} is of group {b.group.name!r} (order {b.group.order})"
        )


def _check_homomorphism(group: FiniteGroup, mats: np.ndarray, name: str) -> None:
    for a in range(group.order):
        prods = mats[a] @ mats  # rho(a) rho(b) for all b
        targets = mats[group.cayley[a]]
        bad = np.nonzero(np.abs(prods - targets).reshape(group.order, -1).max(axis=1) > 1e-6)[0]
        if bad.size:
            b = int(bad[0])
            ab = int(group.cayley[a, b])
            raise ValueError(
                f"representation {name!r} is not a homomorphism of {group.name!r}: "
                f"rho({group.element_name(a)}) @ rho({group.element_name(b)}) != "
                f"rho({group.element_name(ab)})"
            )
