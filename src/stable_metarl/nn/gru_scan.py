"""The GRU recurrence with a hand-written backward pass (torch's gate order: reset, update, new).

Why: the encoder's ELBO step runs a GRU over whole 200-step episodes at a batch of 16. At that
size an op costs its dispatch, not its arithmetic, and autograd through ``torch.nn.GRU`` on CPU
records about 10 ops a step forward and 20 backward. Here a step is 5 ops forward and 3
backward: the input maps of all steps are one matmul outside the loop, the gate derivatives
that do not depend on the incoming gradient are computed for all steps at once, and the
recurrent weight's gradient is one matmul over all steps. Same function as ``torch.nn.GRU``
(tests/test_gru_scan.py compares outputs and gradients in float64); about half the time of a
forward and backward through it at the encoder's sizes (batch 16, 64 units, 200 steps:
``gru_train_encoder_sizes_vs_torch`` in benchmarks/bench_layers.py, 0.48-0.57). Where
the arithmetic dominates it is not faster: at batch 256, 256 units and 32 steps it took 1.1-1.3x
torch's time (benchmarks/bench_layers.py, ``gru_train_vs_torch``).
"""

from __future__ import annotations

import torch
from torch.nn import functional as F


class GRUScan(torch.autograd.Function):
    """Time-major outputs (T, B, H) of the recurrence, from the input maps gi = x W_ih^T + b_ih
    (T, B, 3H), W_hh (3H, H), b_hh (3H,) and h0 (B, H)."""

    @staticmethod
    def forward(ctx, gi: torch.Tensor, w_hh: torch.Tensor, b_hh: torch.Tensor, h0: torch.Tensor) -> torch.Tensor:
        T, B, H3 = gi.shape
        H = H3 // 3
        # each step's matmul adds to [gi_r + b_hr, gi_z + b_hz, b_hn]: its result is then
        # [pre-sigmoid r, pre-sigmoid z, W_hn h + b_hn] in one op, kept for the backward
        a = b_hh.expand(T, B, H3).clone()
        a[..., : 2 * H] += gi[..., : 2 * H]
        hs = gi.new_empty(T + 1, B, H)  # hs[t] = the state before step t
        hs[0] = h0
        rz = gi.new_empty(T, B, 2 * H)  # reset and update gates
        n = gi.new_empty(T, B, H)  # candidate states
        w_t = w_hh.t()
        # per-step views made once: indexing inside the loop would cost as much as the arithmetic
        steps = zip(
            a.unbind(0),
            a[..., : 2 * H].unbind(0),
            a[..., 2 * H :].unbind(0),
            gi[..., 2 * H :].unbind(0),
            rz.unbind(0),
            rz[..., :H].unbind(0),
            rz[..., H:].unbind(0),
            n.unbind(0),
            hs.unbind(0),
            hs[1:].unbind(0),
            strict=False,  # hs has one more step than the rest
        )
        for a_t, a_rz, ghn, gi_n, rz_t, r_t, z_t, n_t, h, h_next in steps:
            torch.addmm(a_t, h, w_t, out=a_t)
            torch.sigmoid(a_rz, out=rz_t)
            torch.tanh(torch.addcmul(gi_n, r_t, ghn), out=n_t)
            torch.lerp(n_t, h, z_t, out=h_next)  # (1 - z) n + z h
        ctx.save_for_backward(w_hh, hs, rz, n, a[..., 2 * H :])
        return hs[1:]

    @staticmethod
    def backward(ctx, grad_out: torch.Tensor):
        w_hh, hs, rz, n, ghn = ctx.saved_tensors
        T, B, H = n.shape
        r, z = rz[..., :H], rz[..., H:]
        # for all steps at once: d(pre-tanh candidate)/dh' = (1 - z)(1 - n^2), and per gate
        # d(W_hh h + b_hh)/dh' (reset, update, new)
        k_n = (1 - z) * (1 - n * n)
        k = torch.stack([k_n * ghn * r * (1 - r), (hs[:-1] - n) * z * (1 - z), k_n * r], dim=2)  # (T, B, 3, H)
        dh = grad_out.new_empty(T, B, H)  # dL/dh' of every step, through all later steps
        dgh = grad_out.new_empty(T, B, 3, H)  # dL/d(W_hh h + b_hh) of every step
        dh[T - 1] = grad_out[T - 1]
        dh_steps, dh_col, g_steps = dh.unbind(0), dh.unsqueeze(2).unbind(0), grad_out.unbind(0)
        dgh_steps, dgh_flat = dgh.unbind(0), dgh.view(T, B, 3 * H).unbind(0)
        k_steps, z_steps = k.unbind(0), z.unbind(0)
        for t in range(T - 1, 0, -1):
            torch.mul(dh_col[t], k_steps[t], out=dgh_steps[t])
            # dL/dh'_{t-1} = its own output's gradient + z_t dL/dh'_t + dgh_t W_hh
            base = torch.addcmul(g_steps[t - 1], dh_steps[t], z_steps[t])
            torch.addmm(base, dgh_flat[t], w_hh, out=dh_steps[t - 1])
        torch.mul(dh_col[0], k_steps[0], out=dgh_steps[0])
        dh0 = torch.addmm(dh[0] * z[0], dgh_flat[0], w_hh) if ctx.needs_input_grad[3] else None
        flat = dgh.view(T * B, 3 * H)
        dgi = torch.cat([dgh[:, :, :2].reshape(T, B, 2 * H), dh * k_n], dim=-1) if ctx.needs_input_grad[0] else None
        dw = flat.t() @ hs[:-1].reshape(T * B, H) if ctx.needs_input_grad[1] else None
        db = flat.sum(0) if ctx.needs_input_grad[2] else None
        return dgi, dw, db, dh0


def gru_sequence(
    x: torch.Tensor,
    w_ih: torch.Tensor,
    w_hh: torch.Tensor,
    b_ih: torch.Tensor,
    b_hh: torch.Tensor,
    h0: torch.Tensor | None = None,
) -> torch.Tensor:
    """Batch-first one-layer GRU with torch.nn.GRU's weights: x (B, T, D) -> outputs (B, T, H);
    h0 (B, H), zeros when None. The state after the last step is ``outputs[:, -1]``."""
    if h0 is None:
        h0 = x.new_zeros(x.shape[0], w_hh.shape[1])
    gi = F.linear(x.transpose(0, 1), w_ih, b_ih)  # the input maps of all steps at once
    return GRUScan.apply(gi, w_hh, b_hh, h0).transpose(0, 1)
