import numpy as np
import pytest

from group_zoo import GROUPS, reps_for
from stable_metarl.nn import intertwiner_basis
from stable_metarl.symmetry import (
    FiniteGroup,
    Representation,
    character_inner_product,
    cluster_permutation,
    cyclic,
    dihedral,
    direct_product,
    rotation_matrix,
    trivial_group,
)


@pytest.mark.parametrize("name", GROUPS)
def test_group_axioms(name):
    g = GROUPS[name]()
    n = g.order
    assert n == {"C2": 2, "C3": 3, "C4": 4, "C6": 6, "D3": 6, "D4": 8, "C2xC2": 4, "C2xC3": 6, "S3": 6}[name]
    c = g.cayley
    assert np.all(c[0] == np.arange(n)) and np.all(c[:, 0] == np.arange(n))  # identity
    assert all(c[a, g.inverse[a]] == 0 and c[g.inverse[a], a] == 0 for a in range(n))
    for a in range(n):  # associativity
        for b in range(n):
            assert np.all(c[c[a, b]] == c[a][c[b]])
    for row in c:  # Latin square
        assert sorted(row) == list(range(n))


@pytest.mark.parametrize("name", GROUPS)
def test_basis_dimension_is_character_inner_product(name):
    group = GROUPS[name]()
    reps = reps_for(group)
    for a in reps.values():
        for b in reps.values():
            basis = intertwiner_basis(a, b)
            assert basis.shape[0] == round(character_inner_product(a, b)), (a.name, b.name)
            assert basis.dtype.is_floating_point and basis.shape[1:] == (b.dim, a.dim)
            # every basis element really intertwines, and the basis is orthonormal
            for g in range(group.order):
                lhs = np.einsum("ij,rjk->rik", b.matrices[g], basis.numpy())
                rhs = np.einsum("rij,jk->rik", basis.numpy(), a.matrices[g])
                assert np.abs(lhs - rhs).max(initial=0) < 1e-10
            gram = np.einsum("rij,sij->rs", basis.numpy(), basis.numpy())
            assert np.allclose(gram, np.eye(basis.shape[0]), atol=1e-10)


def test_representations_are_homomorphisms_and_named():
    g = dihedral(4)
    reg = Representation.regular(g)
    assert reg.dim == 8 and reg.is_permutation() and reg.matrices.shape == (8, 8, 8)
    s = Representation.sign(g)
    assert sorted(np.unique(s.matrices.ravel())) == [-1.0, 1.0]
    k = Representation.defining(g).kron(s)
    assert k.dim == 2
    assert np.allclose(k.character(), Representation.defining(g).character() * s.character())
    assert not Representation.defining(cyclic(3)).is_monomial()
    assert Representation.defining(dihedral(4)).is_monomial()
    summed = Representation.trivial(g) + reg.copies(3)
    assert [(b.name, m) for b, m in summed.blocks] == [("trivial", 1), ("regular", 3)]
    assert summed.dim == 25


def test_non_homomorphism_names_the_violated_product():
    g = cyclic(2)
    with pytest.raises(ValueError, match=r"not a homomorphism.*rho\(g0\) @ rho\(g0\) != rho\(e\)"):
        Representation.from_generators(g, [np.array([[2.0]])], name="bad")
    d4 = dihedral(4)
    # a swap for the rotation and a 90° rotation for the flip: f^2 = e is violated
    with pytest.raises(ValueError, match="not a homomorphism"):
        Representation.from_generators(d4, [np.array([[0.0, 1.0], [1.0, 0.0]]), np.array([[0.0, -1.0], [1.0, 0.0]])])


def test_generators_that_do_not_close_raise_at_the_order_bound():
    with pytest.raises(ValueError, match="do not close within max_order=50"):
        FiniteGroup.from_generators([rotation_matrix(1.0)], max_order=50)
    with pytest.raises(ValueError, match="max_order=1000"):
        FiniteGroup.from_generators([rotation_matrix(1.0)])


def test_mismatched_groups_and_dimensions_are_rejected():
    c2, c4 = cyclic(2), cyclic(4)
    with pytest.raises(ValueError, match="group 'C2'.*group 'C4'"):
        intertwiner_basis(Representation.regular(c2), Representation.regular(c4))
    with pytest.raises(ValueError, match="generator matrix 1 has shape"):
        Representation.from_generators(dihedral(4), [np.eye(2), np.eye(3)])
    with pytest.raises(ValueError, match="got 1 generator matrices"):
        Representation.from_generators(dihedral(4), [np.eye(2)])
    with pytest.raises(ValueError, match="generator 1 has shape"):
        FiniteGroup.from_generators([np.eye(2), np.eye(3)])


def test_cluster_permutation_is_left_regular_action():
    c4 = cyclic(4)
    p = cluster_permutation(c4, 8)
    # element g sends cluster l of an orbit to the index of g*h_l
    for g in range(4):
        for orbit in range(2):
            for l in range(4):
                src = np.zeros(8)
                src[orbit * 4 + l] = 1
                dst = p.matrices[g] @ src
                assert dst[orbit * 4 + c4.cayley[g, l]] == 1
    with pytest.raises(ValueError, match="multiple of the group order"):
        cluster_permutation(c4, 6)


def test_cyclic_cluster_action_is_shift():
    c4 = cyclic(4)
    # order the orbit by powers of the generator: h_l = r^l
    powers = [c4.index_of(np.linalg.matrix_power(c4.generators[0], l)) for l in range(4)]
    for a in range(4):
        for l in range(4):
            assert c4.cayley[powers[a], powers[l]] == powers[(a + l) % 4]


def test_trivial_group_and_products():
    t = trivial_group()
    assert t.order == 1 and Representation.regular(t).dim == 1
    p = direct_product(cyclic(2), cyclic(3))
    assert p.order == 6
    # C2 x C3 is abelian
    assert np.all(p.cayley == p.cayley.T)
    assert not np.all(dihedral(3).cayley == dihedral(3).cayley.T)


def test_abs_of_signed_permutation():
    d4 = dihedral(4)
    k = Representation.defining(d4)
    a = k.abs()
    assert a.is_permutation()
    with pytest.raises(ValueError, match="not monomial"):
        Representation.defining(cyclic(3)).abs()


def test_field_major_copies_are_kron_with_identity_and_reject_bad_input():
    g = dihedral(4)
    reg = Representation.regular(g)
    fm = reg.copies(3, layout="field-major")
    np.testing.assert_array_equal(fm.matrices, np.stack([np.kron(m, np.eye(3)) for m in reg.matrices]))
    assert fm.tile == (reg, 3) and fm.blocks == [(fm, 1)] and fm.is_permutation()
    # the same representation as copy-major up to the permutation of units o*d + a -> a*n + o
    cm = reg.copies(3)
    perm = np.zeros((24, 24))
    perm[[(u % 8) * 3 + u // 8 for u in range(24)], np.arange(24)] = 1.0
    np.testing.assert_array_equal(fm.matrices @ perm, perm @ cm.matrices)
    signed = Representation.defining(g)
    assert signed.copies(2, layout="field-major").abs().tile[0].key == signed.abs().key
    with pytest.raises(ValueError, match="layout='diagonal'.*'copy-major' or 'field-major'"):
        reg.copies(2, layout="diagonal")
    with pytest.raises(ValueError, match="expected an atomic representation"):
        cm.copies(2, layout="field-major")
    with pytest.raises(ValueError, match="expected an atomic representation"):
        fm.copies(2, layout="field-major")
