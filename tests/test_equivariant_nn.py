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


@pytest.mark.parametrize("name", GROUPS)
def test_linear_and_mlp_equivariant_float64(name):
    torch.manual_seed(0)
    group = GROUPS[name]()
    reps = reps_for(group)
    rin = reps["sum"]
    rout = reps["defining"] + reps["sign"] + reps["trivial"]
    lin = EquivariantLinear(rin, rout).double()
    randomise(lin)
    x = torch.randn(16, rin.dim, dtype=torch.float64)
    assert equivariance_error(lin, [rin], [rout], [x]) < 1e-10
    hidden = regular_hidden(group, 24)
    mlp = EquivariantMLP(rin, [hidden, hidden], rout).double()
    randomise(mlp)
    assert equivariance_error(mlp, [rin], [rout], [x]) < 1e-10
    mlp.eval()  # cached weights are the same maps
    assert equivariance_error(mlp, [rin], [rout], [x]) < 1e-10


@pytest.mark.parametrize("name", GROUPS)
def test_gru_and_heads_equivariant_float64(name):
    torch.manual_seed(1)
    group = GROUPS[name]()
    reps = reps_for(group)
    rin = reps["defining"] + reps["trivial"]
    hidden = regular_hidden(group, 16)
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
def test_expanded_weight_is_the_tiled_basis_combination(name, ensemble):
    """Both expansion paths (gather for disjoint-support bases, matmul otherwise) give exactly
    W[(o,a),(i,b)] = sum_r theta[o,i,r] B_r[a,b] for every block pair."""
    from stable_metarl.nn.basis import intertwiner_basis
    from stable_metarl.nn.linear import EquivariantWeight

    torch.manual_seed(0)
    group = GROUPS[name]()
    reps = reps_for(group)
    hidden = regular_hidden(group, 3 * group.order)
    for rin, rout in [(hidden, hidden), (reps["sum"], hidden), (hidden, reps["defining"])]:
        ew = EquivariantWeight(rin, rout, ensemble=ensemble).double()
        randomise(ew)
        w, _ = ew()
        lead = () if ensemble is None else (ensemble,)
        expected = torch.zeros(*lead, rout.dim, rin.dim, dtype=torch.float64)
        row = 0
        for j, (b_out, m_out) in enumerate(rout.blocks):
            col = 0
            for i, (b_in, m_in) in enumerate(rin.blocks):
                basis = intertwiner_basis(b_in, b_out)
                if basis.shape[0]:
                    coef = getattr(ew, f"coef_{i}_{j}")
                    blk = torch.einsum("...oir,rab->...oaib", coef, basis)
                    expected[..., row : row + m_out * b_out.dim, col : col + m_in * b_in.dim] = blk.reshape(
                        *lead, m_out * b_out.dim, m_in * b_in.dim
                    )
                col += m_in * b_in.dim
            row += m_out * b_out.dim
        assert torch.allclose(w, expected, atol=1e-12, rtol=0)
    if group.order < 4:
        assert EquivariantWeight(hidden, hidden)._gather, "small regular -> regular blocks use the gather path"
