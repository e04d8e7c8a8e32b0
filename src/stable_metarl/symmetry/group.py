"""Finite groups given by generator matrices of a faithful representation (SPEC §1)."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

#: Closure of the generators stops with an error beyond this many elements. Groups used for
#: symmetries of control tasks are small (|D4| = 8); a rotation by an irrational angle never
#: closes and must fail here instead of looping forever.
DEFAULT_MAX_ORDER = 1000

_DECIMALS = 8  # matrices that agree to 1e-8 are the same element


def matrix_key(matrix: np.ndarray) -> bytes:
    """Hashable key of a (near-)integer or orthogonal matrix, robust to float noise and -0.0."""
    return (np.round(np.asarray(matrix, dtype=np.float64), _DECIMALS) + 0.0).tobytes()


class FiniteGroup:
    """A finite group, stored as the closure of generator matrices under multiplication.

    Elements are indexed 0..order-1, index 0 is the identity. ``words[i]`` is a sequence of
    generator indices whose product (leftmost applied last) is element i; representations
    given on the generators are extended along these words.
    """

    def __init__(
        self,
        generators: Sequence[np.ndarray],
        *,
        name: str = "G",
        max_order: int = DEFAULT_MAX_ORDER,
    ) -> None:
        gens = [np.atleast_2d(np.asarray(g, dtype=np.float64)) for g in generators]
        if gens:
            dim = gens[0].shape[0]
            for i, g in enumerate(gens):
                if g.shape != (dim, dim):
                    raise ValueError(f"group {name!r}: generator {i} has shape {g.shape}, expected ({dim}, {dim})")
                if not np.isfinite(g).all():
                    raise ValueError(f"group {name!r}: generator {i} has non-finite entries")
                det = abs(np.linalg.det(g))
                if det < 1e-12:
                    raise ValueError(f"group {name!r}: generator {i} is singular (det 0)")
                if abs(det - 1.0) > 1e-6:  # det of an element of finite order is a root of unity
                    raise ValueError(
                        f"group {name!r}: generator {i} has |det| = {det:.6g}; an element of a finite group has |det| 1"
                    )
        else:
            dim = 1
        self.name = name
        self.generators = gens
        self.dim = dim
        identity = np.eye(dim)
        elements = [identity]
        words: list[tuple[int, ...]] = [()]
        index = {matrix_key(identity): 0}
        frontier = [0]
        # Breadth-first closure: every element is reached by a shortest word in the generators.
        while frontier:
            next_frontier = []
            for e in frontier:
                for s, gen in enumerate(gens):
                    product = gen @ elements[e]
                    key = matrix_key(product)
                    if key in index:
                        continue
                    if len(elements) >= max_order:
                        raise ValueError(
                            f"group {name!r}: generators do not close within max_order={max_order} "
                            "elements (is a generator of infinite order, e.g. a rotation by an "
                            "irrational angle?)"
                        )
                    index[key] = len(elements)
                    elements.append(product)
                    words.append((s,) + words[e])
                    next_frontier.append(len(elements) - 1)
            frontier = next_frontier
        self.elements = np.stack(elements)
        self.words = words
        self._index = index
        n = len(elements)
        self.cayley = np.empty((n, n), dtype=np.int64)
        for a in range(n):
            for b in range(n):
                key = matrix_key(elements[a] @ elements[b])
                if key not in index:  # the closure stopped at matrices that only nearly agree
                    raise ValueError(
                        f"group {name!r}: the generators nearly close but their products drift (a rotation by an "
                        "angle close to, but not exactly, 2*pi/n?); give exact generators"
                    )
                self.cayley[a, b] = index[key]
        self.inverse = np.array([int(np.nonzero(self.cayley[a] == 0)[0][0]) for a in range(n)])
        # Group identity key: the generating set up to float noise (two groups built from the
        # same generators are the same group, element order included).
        self.key = b"".join(matrix_key(g) for g in gens) + str((dim, n)).encode()

    @classmethod
    def from_generators(
        cls, generators: Sequence[np.ndarray], *, name: str = "G", max_order: int = DEFAULT_MAX_ORDER
    ) -> FiniteGroup:
        return cls(generators, name=name, max_order=max_order)

    @property
    def order(self) -> int:
        return len(self.elements)

    @property
    def identity(self) -> int:
        return 0

    @property
    def num_generators(self) -> int:
        return len(self.generators)

    def index_of(self, matrix: np.ndarray) -> int:
        """Index of the element whose defining matrix is ``matrix``."""
        key = matrix_key(matrix)
        if key not in self._index:
            raise ValueError(f"group {self.name!r}: matrix is not an element of the group")
        return self._index[key]

    def element_name(self, i: int) -> str:
        """Readable name of element i as a word in the generators, e.g. 'g0*g1' or 'e'."""
        word = self.words[i]
        return "*".join(f"g{s}" for s in word) if word else "e"

    def same_as(self, other: FiniteGroup) -> bool:
        return self.key == other.key

    def __repr__(self) -> str:
        return f"FiniteGroup(name={self.name!r}, order={self.order})"
