"""Equivariant layers against plain torch layers of the same width, in the same process.

Writes benchmarks/results/layers.json and prints a table. Equivariant and plain calls are
timed alternately, ``--repeats`` times; a ratio (equivariant / plain) is the median of the
per-repeat ratios, shown with their min and max. GRU training is timed against a plain GRU
trained through the same hand-written recurrence (``gru_train``: the cost of equivariance) and
against torch.nn.GRU (``gru_train_vs_torch``; ``gru_train_encoder_sizes_vs_torch`` at the Toy1D
encoder's 16 x 200 steps x 64 units).

    python benchmarks/bench_layers.py [--repeats 7] [--threads 2 1]

Each row is measured at every thread count given (default: all cores, then 1, which is how the
suite trains: one single-threaded run per core).
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
import time
from pathlib import Path

import torch
from torch import nn

from stable_metarl.nn import EquivariantGRU, EquivariantMLP, clear_basis_cache, regular_hidden
from stable_metarl.nn.gru_scan import gru_sequence
from stable_metarl.symmetry import Representation, cyclic, dihedral
from stable_metarl.utils.io import strict_dumps

RESULTS = Path(__file__).parent / "results" / "layers.json"
BATCH = 256
WIDTH = 256


def paired(fn_eq, fn_plain, repeats: int, inner: int) -> dict:
    """Times both alternately, so that load drifting over the run hits both alike.

    The ratio is the median of the per-repeat ratios; its spread is their min and max.
    """
    fn_eq(), fn_plain()  # warm-up
    eq, plain = [], []
    for _ in range(repeats):
        for fn, samples in ((fn_eq, eq), (fn_plain, plain)):
            t = time.perf_counter()
            for _ in range(inner):
                fn()
            samples.append((time.perf_counter() - t) / inner * 1e3)
    ratios = [a / b for a, b in zip(eq, plain, strict=True)]
    return {
        "equivariant_ms": statistics.median(eq),
        "plain_ms": statistics.median(plain),
        "ratio": statistics.median(ratios),
        "ratio_min": min(ratios),
        "ratio_max": max(ratios),
    }


def plain_mlp(d_in: int, width: int, d_out: int) -> nn.Module:
    return nn.Sequential(nn.Linear(d_in, width), nn.ReLU(), nn.Linear(width, width), nn.ReLU(), nn.Linear(width, d_out))


def train_step(model, x):
    def step():
        model.zero_grad(set_to_none=True)
        out = model(x)
        out = out[0] if isinstance(out, tuple) else out
        out.square().mean().backward()

    return step


def eval_step(model, x):
    def step():
        with torch.no_grad():
            model(x)

    return step


class _MinimalC2Linear(nn.Module):
    """The least work a per-forward expansion can do for C2 regular copies: W's block for a copy
    pair is [[a, b], [b, a]], built by one flip and one stack, with an invariant bias by a view.
    Timing it shows how much of the C2 training ratio any autograd-expanded layer pays."""

    def __init__(self, copies_in: int, copies_out: int) -> None:
        super().__init__()
        self.coef = nn.Parameter(torch.randn(copies_out, copies_in, 2) / (2 * copies_in) ** 0.5)
        self.bias = nn.Parameter(torch.zeros(copies_out))

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        c_out, c_in, _ = self.coef.shape
        w = torch.stack([self.coef, self.coef.flip(-1)], dim=1).view(2 * c_out, 2 * c_in)
        return nn.functional.linear(x, w, self.bias[:, None].expand(c_out, 2).reshape(-1))


class _PlainScanGRU(nn.GRU):
    """A plain GRU trained through the same hand-written recurrence as EquivariantGRU
    (``gru_sequence``), so that the training ratio against it is the cost of equivariance alone."""

    def forward(self, x, h0=None):
        if not torch.is_grad_enabled():
            return super().forward(x, h0)
        out = gru_sequence(x, self.weight_ih_l0, self.weight_hh_l0, self.bias_ih_l0, self.bias_hh_l0, h0)
        return out, out[:, -1]


def bench_group(name: str, group, repeats: int) -> dict:
    reg = Representation.regular(group)
    hidden = regular_hidden(group, WIDTH)
    rin = reg.copies(max(1, 16 // group.order))
    rout = reg.copies(max(1, 16 // group.order))
    clear_basis_cache()
    t = time.perf_counter()
    eq = EquivariantMLP(rin, [hidden, hidden], rout)
    build_ms = (time.perf_counter() - t) * 1e3 / 3  # three layers, first construction (no cache)
    plain = plain_mlp(rin.dim, WIDTH, rout.dim)
    x = torch.randn(BATCH, rin.dim)
    row: dict = {"group": name, "order": group.order, "copies": hidden.tile[1], "width": hidden.dim}
    row["param_ratio"] = sum(p.numel() for p in eq.parameters()) / sum(p.numel() for p in plain.parameters())
    row["basis_build_ms_per_layer"] = build_ms
    eq.train()
    plain.train()
    row["mlp_train"] = paired(train_step(eq, x), train_step(plain, x), repeats, 20)
    if group.order == 2:
        c_in, c_hidden = rin.dim // 2, hidden.dim // 2
        floor = nn.Sequential(
            _MinimalC2Linear(c_in, c_hidden),
            nn.ReLU(),
            _MinimalC2Linear(c_hidden, c_hidden),
            nn.ReLU(),
            _MinimalC2Linear(c_hidden, c_in),
        )
        row["mlp_train_minimal_c2"] = paired(train_step(floor, x), train_step(plain, x), repeats, 20)
    eq.eval()
    plain.eval()
    row["mlp_eval"] = paired(eval_step(eq, x), eval_step(plain, x), repeats, 50)

    # GRU over 32 steps: input is defining + trivial, hidden the same 256-unit regular copies.
    gin = Representation.defining(group) + Representation.trivial(group)
    egru = EquivariantGRU(gin, hidden)
    pgru = nn.GRU(gin.dim, hidden.dim, batch_first=True)
    scan_gru = _PlainScanGRU(gin.dim, hidden.dim, batch_first=True)
    seq = torch.randn(BATCH, 32, gin.dim)
    # training: against a plain GRU through the same recurrence (the cost of equivariance), and
    # against torch.nn.GRU (what a user would otherwise run: its backward is autograd's)
    row["gru_train"] = paired(train_step(egru, seq), train_step(scan_gru, seq), repeats, 3)
    row["gru_train_vs_torch"] = paired(train_step(egru, seq), train_step(pgru, seq), repeats, 3)
    # the Toy1D encoder's shape (16 episodes of 200 steps, 64 units), where per-op overhead
    # dominates and the hand-written recurrence is meant to pay off
    small = regular_hidden(group, 64)
    episodes = torch.randn(16, 200, gin.dim)
    row["gru_train_encoder_sizes_vs_torch"] = paired(
        train_step(EquivariantGRU(gin, small), episodes),
        train_step(nn.GRU(gin.dim, small.dim, batch_first=True), episodes),
        repeats,
        3,
    )
    egru.eval()
    pgru.eval()
    row["gru_eval"] = paired(eval_step(egru, seq), eval_step(pgru, seq), repeats, 5)
    return row


def _cpu_model() -> str:
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return "unknown"


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--repeats", type=int, default=7)
    parser.add_argument(
        "--threads",
        type=int,
        nargs="+",
        default=[torch.get_num_threads(), 1],
        help="torch threads per measurement (default: all cores, then 1, as the suite trains one run per core)",
    )
    args = parser.parse_args(argv)
    by_threads = {}
    for threads in dict.fromkeys(args.threads):
        torch.set_num_threads(threads)
        torch.manual_seed(0)
        by_threads[threads] = [bench_group("D4", dihedral(4), args.repeats), bench_group("C2", cyclic(2), args.repeats)]
    rows = by_threads[args.threads[0]]
    out = {
        "batch": BATCH,
        "repeats": args.repeats,
        "torch_threads": args.threads[0],
        "cpu_count": os.cpu_count(),
        "torch": torch.__version__,
        # the ratios move with the machine: the plain GEMMs speed up with the vector unit, the
        # equivariant layers' per-op overhead does not (same code, C2 training: 1.52 in one session,
        # 1.78 in a later one)
        "cpu": _cpu_model(),
        "cpu_capability": torch.backends.cpu.get_cpu_capability(),
        "rows": rows,
        # the plain GEMMs use every thread, the expansions' small ops hardly gain from a second
        "rows_by_threads": {str(t): r for t, r in by_threads.items()},
    }
    RESULTS.parent.mkdir(parents=True, exist_ok=True)
    tmp = RESULTS.with_suffix(".json.tmp")
    tmp.write_text(strict_dumps(out, indent=2))
    os.replace(tmp, RESULTS)
    cols = ["mlp_eval", "mlp_train", "gru_eval", "gru_train", "gru_train_vs_torch", "gru_train_encoder_sizes_vs_torch"]
    heads = " | ".join(c + " ratio [min, max]" for c in cols)
    print(f"| group | units | threads | param_ratio | {heads} | basis ms/layer |")
    print("|" + "---|" * (len(cols) + 5))
    for threads, rs in by_threads.items():
        for r in rs:
            vals = " | ".join(f"{r[c]['ratio']:.3f} [{r[c]['ratio_min']:.2f}, {r[c]['ratio_max']:.2f}]" for c in cols)
            vals = f"{r['param_ratio']:.3f} | {vals}"
            label = f"{r['group']} ({r['copies']} regular copies)"
            print(f"| {label} | {r['width']} | {threads} | {vals} | {r['basis_build_ms_per_layer']:.1f} |")
    for threads, rs in by_threads.items():
        for r in rs:
            if "mlp_train_minimal_c2" in r:
                m = r["mlp_train_minimal_c2"]
                print(
                    f"{r['group']} MLP training, {threads} thread(s), with the least work an autograd expansion can do "
                    f"(one flip, one stack): {m['ratio']:.3f} [{m['ratio_min']:.2f}, {m['ratio_max']:.2f}] x plain"
                )
    return 0


if __name__ == "__main__":
    sys.exit(main())
