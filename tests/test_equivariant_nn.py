import pytest
import torch

from group_zoo import GROUPS, reps_for, signed_permutation_rep
from stable_metarl.nn import (
    EquivariantGRU,
    EquivariantLinear,
    EquivariantMLP,
    InvariantHead,
    TanhGaussianHead,
    equivariance_error,
    regular_hidden,
    tanh_gaussian_sample,
)
from stable_metarl.symmetry import Representation, cyclic, dihedral, trivial_group


def randomise(module: torch.nn.Module, scale: float = 1.0) -> None:
    """Random parameters everywhere, biases included, so no coefficient is accidentally zero."""
    with torch.no_grad():
        for p in module.parameters():
            if p.requires_grad:
                p.normal_(0.0, scale)


@pytest.mark.parametrize("layout", ["field-major", "copy-major"])
@pytest.mark.parametrize("name", GROUPS)
def test_linear_and_mlp_equivariant_float64(name, layout):
    torch.manual_seed(0)
    group = GROUPS[name]()
    reps = reps_for(group)
    rin = reps["sum"]
    rout = reps["defining"] + reps["sign"] + reps["trivial"]
    lin = EquivariantLinear(rin, rout).double()
    randomise(lin)
    x = torch.randn(16, rin.dim, dtype=torch.float64)
    assert equivariance_error(lin, [rin], [rout], [x]) < 1e-10
    hidden = regular_hidden(group, 24, layout=layout)
    mlp = EquivariantMLP(rin, [hidden, hidden], rout).double()
    randomise(mlp)
    assert equivariance_error(mlp, [rin], [rout], [x]) < 1e-10
    mlp.eval()  # cached weights are the same maps
    assert equivariance_error(mlp, [rin], [rout], [x]) < 1e-10


@pytest.mark.parametrize("layout", ["field-major", "copy-major"])
@pytest.mark.parametrize("name", GROUPS)
def test_gru_and_heads_equivariant_float64(name, layout):
    torch.manual_seed(1)
    group = GROUPS[name]()
    reps = reps_for(group)
    rin = reps["defining"] + reps["trivial"]
    hidden = regular_hidden(group, 16, layout=layout)
    gru = EquivariantGRU(rin, hidden).double()
    randomise(gru)
    x = torch.randn(5, 7, rin.dim, dtype=torch.float64)
    h0 = torch.randn(5, hidden.dim, dtype=torch.float64)
    assert equivariance_error(lambda a, b: gru(a, b), [rin, hidden], [hidden, hidden], [x, h0]) < 1e-10

    k = signed_permutation_rep(group)
    head = TanhGaussianHead(hidden, k).double()
    randomise(head, scale=0.3)  # keeps std away from the clamp, where log-probs reach 1e9
    h = torch.randn(9, hidden.dim, dtype=torch.float64)
    assert equivariance_error(head, [hidden], [k, k.abs()], [h]) < 1e-10
    noise = torch.randn(9, k.dim, dtype=torch.float64)

    def sample(hh, eps):
        mean, log_std = head(hh)
        return tanh_gaussian_sample(mean, log_std, noise=eps)

    # the action moves with K when the noise does; log-prob is invariant
    assert equivariance_error(sample, [hidden, k], [k, Representation.trivial(group)], [h, noise]) < 1e-10
    q = InvariantHead(hidden, ensemble=2).double()
    randomise(q)
    hh = torch.randn(2, 9, hidden.dim, dtype=torch.float64)
    assert equivariance_error(q, [hidden], [Representation.trivial(group)], [hh]) < 1e-10


@pytest.mark.parametrize("name", ["C2", "D4", "S3"])
def test_field_major_layers_are_the_copy_major_ones_with_units_permuted(name):
    """Same coefficients, same network: the field-major MLP is the copy-major one with its hidden
    units reordered (unit o*d + a -> a*n + o); and a layer built for one layout, checked
    against the other's matrices, is not equivariant (the layout is not a no-op)."""
    torch.manual_seed(5)
    group = GROUPS[name]()
    reps = reps_for(group)
    rin, rout = reps["sum"], reps["defining"] + reps["trivial"]
    copy_major = regular_hidden(group, 4 * group.order, layout="copy-major")
    field_major = regular_hidden(group, 4 * group.order)
    assert field_major.tile is not None and copy_major.tile is None
    mlp_c = EquivariantMLP(rin, [copy_major, copy_major], rout).double()
    mlp_f = EquivariantMLP(rin, [field_major, field_major], rout).double()
    randomise(mlp_c)
    mlp_f.load_state_dict(mlp_c.state_dict())  # the coefficients have the same shapes
    x = torch.randn(11, rin.dim, dtype=torch.float64)
    torch.testing.assert_close(mlp_f(x), mlp_c(x), rtol=1e-12, atol=1e-12)
    n, d = 4, group.order
    to_field = torch.tensor([(u % d) * n + u // d for u in range(n * d)])  # copy-major unit -> field-major
    h_c = mlp_c.net[:2](x)
    h_f = mlp_f.net[:2](x)
    torch.testing.assert_close(h_f[:, to_field], h_c, rtol=1e-12, atol=1e-12)
    lin = EquivariantLinear(rin, copy_major).double()
    randomise(lin)
    assert equivariance_error(lin, [rin], [copy_major], [x]) < 1e-10
    assert equivariance_error(lin, [rin], [field_major], [x]) > 1e-2


def test_float32_relative_and_after_optimizer_steps():
    torch.manual_seed(2)
    group = dihedral(4)
    rin = Representation.defining(group) + Representation.trivial(group)
    hidden = regular_hidden(group, 64)
    rout = Representation.defining(group)
    mlp = EquivariantMLP(rin, [hidden, hidden], rout)
    x = torch.randn(32, rin.dim)
    assert equivariance_error(mlp, [rin], [rout], [x], relative=True) < 1e-5
    before = [p.detach().clone() for p in mlp.parameters()]
    opt = torch.optim.Adam(mlp.parameters(), lr=1e-2)
    for _ in range(20):
        loss = (mlp(x) - torch.randn(32, 2)).pow(2).mean()
        opt.zero_grad()
        loss.backward()
        opt.step()
    assert any((a - b).abs().max() > 1e-3 for a, b in zip(before, mlp.parameters(), strict=True))
    assert equivariance_error(mlp, [rin], [rout], [x], relative=True) < 1e-5
    mlp.eval()
    assert equivariance_error(mlp, [rin], [rout], [x], relative=True) < 1e-5


def test_plain_linear_negative_control_fails():
    torch.manual_seed(3)
    for group in (cyclic(2), cyclic(4), dihedral(4)):
        rep = Representation.regular(group)
        plain = torch.nn.Linear(rep.dim, rep.dim).double()
        x = torch.randn(8, rep.dim, dtype=torch.float64)
        assert equivariance_error(plain, [rep], [rep], [x]) > 1e-2


def test_eval_cache_tracks_parameter_updates():
    group = cyclic(4)
    rep = Representation.regular(group).copies(2)
    lin = EquivariantLinear(rep, rep).eval()
    x = torch.randn(3, rep.dim)
    y0 = lin(x)
    assert lin.weight_source._cache is not None
    with torch.no_grad():
        next(lin.parameters()).add_(1.0)
    y1 = lin(x)
    assert not torch.allclose(y0, y1)
    lin.train()
    assert torch.allclose(lin(x), y1)


def test_trivial_group_gives_ordinary_layers_of_same_width():
    g = trivial_group()
    rin = Representation.trivial(g, 1).copies(3)
    hidden = regular_hidden(g, 64)
    mlp = EquivariantMLP(rin, [hidden, hidden], Representation.trivial(g).copies(2))
    plain = torch.nn.Sequential(
        torch.nn.Linear(3, 64), torch.nn.ReLU(), torch.nn.Linear(64, 64), torch.nn.ReLU(), torch.nn.Linear(64, 2)
    )
    assert sum(p.numel() for p in mlp.parameters()) == sum(p.numel() for p in plain.parameters())
    assert hidden.dim == 64


@pytest.mark.parametrize("ensemble", [None, 3])
def test_trivial_group_weights_are_their_coefficients_reshaped(ensemble):
    """The trivial group's expansion would multiply by 1 and copy: it is a view of the
    coefficients instead, with the same matrix; a C2 layer keeps its expansion."""
    from stable_metarl.nn.linear import EquivariantWeight

    torch.manual_seed(0)
    g = trivial_group()
    rin, rout = Representation.trivial(g).copies(5), regular_hidden(g, 7)
    ew = EquivariantWeight(rin, rout, ensemble=ensemble)
    w, b = ew()
    lead = () if ensemble is None else (ensemble,)
    assert torch.equal(w, ew.coef_0_0.reshape(*lead, 7, 5)) and torch.equal(b, ew.bias_coef_0.reshape(*lead, 7))
    assert w.data_ptr() == ew.coef_0_0.data_ptr() and w.grad_fn is not None  # a view, still trained
    w.sum().backward()
    assert torch.equal(ew.coef_0_0.grad, torch.ones_like(ew.coef_0_0))
    c2 = EquivariantWeight(regular_hidden(cyclic(2), 4), regular_hidden(cyclic(2), 4))
    w2, _ = c2()
    assert w2.data_ptr() != c2.coef_0_0.data_ptr()  # negative control: a real expansion


def test_equivariant_mlp_has_fewer_parameters():
    g = dihedral(4)
    hidden = regular_hidden(g, 256)
    lin = EquivariantLinear(hidden, hidden, bias=False)
    assert sum(p.numel() for p in lin.parameters()) * g.order == 256 * 256


@pytest.mark.parametrize("group_fn", [cyclic(2), dihedral(4), trivial_group()], ids=["C2", "D4", "trivial"])
def test_initial_output_scale_matches_plain_mlp(group_fn):
    torch.manual_seed(4)
    g = group_fn
    width = 256
    rin = Representation.regular(g).copies(max(1, 16 // g.order))
    hidden = regular_hidden(g, width)
    rout = Representation.regular(g).copies(max(1, 8 // g.order))
    x = torch.randn(4096, rin.dim)
    eq_scales, plain_scales = [], []
    for seed in range(5):
        torch.manual_seed(seed)
        eq = EquivariantMLP(rin, [hidden, hidden, hidden], rout)
        plain = torch.nn.Sequential(
            torch.nn.Linear(rin.dim, width),
            torch.nn.ReLU(),
            torch.nn.Linear(width, width),
            torch.nn.ReLU(),
            torch.nn.Linear(width, width),
            torch.nn.ReLU(),
            torch.nn.Linear(width, rout.dim),
        )
        with torch.no_grad():
            eq_scales.append(eq(x).std(dim=0).mean().item())
            plain_scales.append(plain(x).std(dim=0).mean().item())
    # per-unit spread over inputs: how strongly the output responds to the input
    ratio = sum(eq_scales) / sum(plain_scales)
    assert 0.5 < ratio < 2.0, ratio


def test_non_permutation_hidden_rep_rejected():
    g = cyclic(4)
    with pytest.raises(ValueError, match="not a permutation representation"):
        EquivariantMLP(Representation.defining(g), [Representation.defining(g)], Representation.trivial(g))
    with pytest.raises(ValueError, match="signed permutation"):
        c3 = cyclic(3)  # rotation by 120° is not a signed permutation
        TanhGaussianHead(regular_hidden(c3, 9), Representation.defining(c3))


@pytest.mark.parametrize("name", ["C2", "D4", "C2xC3"])
@pytest.mark.parametrize("ensemble", [None, 3])
@pytest.mark.parametrize("layout", ["copy-major", "field-major"])
def test_expanded_weight_is_the_tiled_basis_combination(name, ensemble, layout):
    """Every expansion path (gather for disjoint-support bases, matmul otherwise, field-major)
    gives exactly W[(o,a),(i,b)] = sum_r theta[o,i,r] B_r[a,b] for every block pair, with copy
    o's component a at unit o*d + a (copy-major) or a*n + o (field-major)."""
    from stable_metarl.nn.basis import intertwiner_basis
    from stable_metarl.nn.linear import EquivariantWeight

    torch.manual_seed(0)
    group = GROUPS[name]()
    reps = reps_for(group)
    hidden = regular_hidden(group, 3 * group.order, layout=layout)
    # two field-major tiles side by side merge into one block of 2 outer copies
    pairs = [(hidden, hidden), (reps["sum"], hidden), (hidden, reps["defining"]), (hidden + hidden, reps["sum"])]
    for rin, rout in pairs:
        ew = EquivariantWeight(rin, rout, ensemble=ensemble).double()
        randomise(ew)
        w, b = ew()
        lead = () if ensemble is None else (ensemble,)
        expected = torch.zeros(*lead, rout.dim, rin.dim, dtype=torch.float64)
        expected_bias = torch.zeros(*lead, rout.dim, dtype=torch.float64)
        row = 0
        for j, (blk_out, mult_out) in enumerate(rout.blocks):
            b_out, inner_out = blk_out.tile or (blk_out, 1)
            rows = torch.arange(mult_out * blk_out.dim)
            # unit (o1, a, o2) of this block holds copy o1 * inner + o2, component a
            copy_out = (rows // blk_out.dim) * inner_out + rows % inner_out
            comp_out = (rows % blk_out.dim) // inner_out
            if hasattr(ew, f"bias_coef_{j}"):
                inv = intertwiner_basis(Representation.trivial(group), b_out)[:, :, 0]
                vec = getattr(ew, f"bias_coef_{j}") @ inv  # (..., copies, d)
                expected_bias[..., row + rows] = vec[..., copy_out, comp_out]
            col = 0
            for i, (blk_in, mult_in) in enumerate(rin.blocks):
                b_in, inner_in = blk_in.tile or (blk_in, 1)
                cols = torch.arange(mult_in * blk_in.dim)
                copy_in = (cols // blk_in.dim) * inner_in + cols % inner_in
                comp_in = (cols % blk_in.dim) // inner_in
                basis = intertwiner_basis(b_in, b_out)
                if basis.shape[0]:
                    full = torch.einsum("...oir,rab->...oaib", getattr(ew, f"coef_{i}_{j}"), basis)
                    blk = full[..., copy_out[:, None], comp_out[:, None], copy_in[None, :], comp_in[None, :]]
                    expected[..., row + rows[:, None], col + cols[None, :]] = blk
                col += mult_in * blk_in.dim
            row += mult_out * blk_out.dim
        assert torch.allclose(w, expected, atol=1e-12, rtol=0)
        assert torch.allclose(b, expected_bias, atol=1e-12, rtol=0)
    if group.order < 4 and layout == "copy-major":
        assert EquivariantWeight(hidden, hidden)._gather, "small regular -> regular blocks use the gather path"


def test_copies_and_pickles_compute_with_their_own_parameters():
    """A layer's expansion is planned once; a deep copy (SAC's target networks) or a pickled
    copy must still read its own parameters, in training and in eval."""
    import copy
    import pickle

    torch.manual_seed(6)
    group = dihedral(4)
    hidden = regular_hidden(group, 16)
    rin = Representation.defining(group) + Representation.trivial(group)
    mlp = EquivariantMLP(rin, [hidden], hidden)
    x = torch.randn(5, rin.dim)
    before = mlp(x).detach()  # plans built
    for clone in (copy.deepcopy(mlp), pickle.loads(pickle.dumps(mlp))):
        torch.testing.assert_close(clone(x), before)
        with torch.no_grad():
            for p in clone.parameters():
                p.mul_(2.0)
        for mode in (True, False):
            mlp.train(mode)
            clone.train(mode)
            torch.testing.assert_close(mlp(x), before, msg="the original must not see the copy's parameters")
            assert not torch.allclose(clone(x), before), "the copy must use its own parameters"
        mlp.train()
