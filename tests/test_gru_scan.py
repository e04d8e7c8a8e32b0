"""The hand-written GRU backward (nn/gru_scan.py) against torch.nn.GRU, in float64."""

import pytest
import torch

from group_zoo import GROUPS, reps_for
from stable_metarl.nn import EquivariantGRU, equivariance_error, regular_hidden
from stable_metarl.nn.gru_scan import GRUScan, gru_sequence


def reference_and_scan(T: int, with_h0: bool, seed: int = 0):
    """(torch.nn.GRU outputs, gru_sequence outputs, their gradients) for random weights and inputs."""
    torch.manual_seed(seed)
    B, D, H = 5, 3, 4
    gru = torch.nn.GRU(D, H, batch_first=True).double()
    with torch.no_grad():
        for p in gru.parameters():
            p.normal_()  # larger than the default init: gates away from 0.5 exercise every term
    x = torch.randn(B, T, D, dtype=torch.float64, requires_grad=True)
    h0 = torch.randn(B, H, dtype=torch.float64, requires_grad=True) if with_h0 else None
    ref, _ = gru(x, None if h0 is None else h0[None])
    out = gru_sequence(x, gru.weight_ih_l0, gru.weight_hh_l0, gru.bias_ih_l0, gru.bias_hh_l0, h0)
    weight = torch.randn(B, T, H, dtype=torch.float64)
    wrt = [x, *gru.parameters()] + ([h0] if with_h0 else [])
    grads_ref = torch.autograd.grad((ref * weight).sum(), wrt)
    grads_out = torch.autograd.grad((out * weight).sum(), wrt)
    return ref, out, grads_ref, grads_out


@pytest.mark.parametrize("T", [1, 2, 9])
@pytest.mark.parametrize("with_h0", [False, True])
def test_outputs_and_gradients_equal_torch_gru(T, with_h0):
    ref, out, grads_ref, grads_out = reference_and_scan(T, with_h0)
    assert (ref - out).abs().max() < 1e-12
    for g_ref, g_out in zip(grads_ref, grads_out, strict=True):
        assert (g_ref - g_out).abs().max() < 1e-11


def test_comparison_detects_a_wrong_gate_order():
    """Negative control: the comparison above would catch a GRU with its reset and update gates
    swapped (the most likely slip in a hand-written recurrence)."""
    torch.manual_seed(0)
    gru = torch.nn.GRU(3, 4, batch_first=True).double()
    x = torch.randn(5, 6, 3, dtype=torch.float64)
    ref, _ = gru(x)
    swap = torch.cat([torch.arange(4, 8), torch.arange(0, 4), torch.arange(8, 12)])
    with torch.no_grad():
        out = gru_sequence(
            x, gru.weight_ih_l0[swap], gru.weight_hh_l0[swap], gru.bias_ih_l0[swap], gru.bias_hh_l0[swap]
        )
    assert (ref - out).abs().max() > 1e-3


def test_gradcheck():
    torch.manual_seed(1)
    T, B, H = 4, 3, 2
    args = (
        torch.randn(T, B, 3 * H, dtype=torch.float64, requires_grad=True),
        torch.randn(3 * H, H, dtype=torch.float64, requires_grad=True),
        torch.randn(3 * H, dtype=torch.float64, requires_grad=True),
        torch.randn(B, H, dtype=torch.float64, requires_grad=True),
    )
    assert torch.autograd.gradcheck(GRUScan.apply, args)


@pytest.mark.parametrize("name", GROUPS)
def test_equivariant_gru_training_path_is_the_inference_path_and_equivariant(name):
    """EquivariantGRU runs the hand-written recurrence when a graph is built and torch's GRU
    otherwise: the same function, and equivariant both ways."""
    torch.manual_seed(2)
    group = GROUPS[name]()
    reps = reps_for(group)
    rin = reps["defining"] + reps["trivial"]
    hidden = regular_hidden(group, 16)
    gru = EquivariantGRU(rin, hidden).double()
    with torch.no_grad():
        for p in gru.parameters():
            if p.requires_grad:
                p.normal_()
    x = torch.randn(5, 7, rin.dim, dtype=torch.float64)
    h0 = torch.randn(5, hidden.dim, dtype=torch.float64)
    out, h = gru(x, h0)
    assert out.requires_grad
    with torch.no_grad():
        out_inf, h_inf = gru(x, h0)
    assert (out - out_inf).abs().max() < 1e-12 and (h - h_inf).abs().max() < 1e-12

    def training_path(a, b):
        with torch.enable_grad():  # equivariance_error evaluates under no_grad
            return tuple(t.detach() for t in gru(a, b))

    assert equivariance_error(training_path, [rin, hidden], [hidden, hidden], [x, h0]) < 1e-10


@pytest.mark.parametrize("dtype", [torch.float32, torch.float64])
def test_equivariant_gru_single_step_while_acting_equals_the_sequence_pass(dtype):
    """Acting folds one transition at a time (a cell op); relabeling runs whole sequences
    (torch's GRU). Step by step, the cell must give the sequence pass's states bit for bit."""
    torch.manual_seed(3)
    group = GROUPS["C2"]()
    rin = reps_for(group)["defining"] + reps_for(group)["trivial"]
    hidden = regular_hidden(group, 16)
    gru = EquivariantGRU(rin, hidden).to(dtype)
    x = torch.randn(6, 9, rin.dim, dtype=dtype)
    with torch.no_grad():
        seq, _ = gru(x, torch.zeros(6, hidden.dim, dtype=dtype))
        h = torch.zeros(6, hidden.dim, dtype=dtype)
        for t in range(x.shape[1]):
            out, h = gru(x[:, t : t + 1], h)
            assert out.shape == (6, 1, hidden.dim)
            # equal up to a few ulps: CPUs differ in how they round the two paths' matmuls
            torch.testing.assert_close(h, seq[:, t], rtol=0, atol=4 * torch.finfo(dtype).eps, msg=str(t))
