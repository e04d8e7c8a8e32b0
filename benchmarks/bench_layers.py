"""Equivariant layers against plain torch layers of the same width, in the same process.

Writes benchmarks/results/layers.json and prints a table. Every time is the median of
``--repeats`` repetitions; ratios are equivariant / plain.

    python benchmarks/bench_layers.py [--repeats 7]
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import sys
import time
from pathlib import Path

import torch
from torch import nn

from stable_metarl.nn import EquivariantGRU, EquivariantMLP, clear_basis_cache, regular_hidden
from stable_metarl.symmetry import Representation, cyclic, dihedral

RESULTS = Path(__file__).parent / "results" / "layers.json"
BATCH = 256
WIDTH = 256


def timed(fn, repeats: int, inner: int) -> tuple[float, float]:
    """Median and spread (max - min) of the time per call, in ms."""
    fn()  # warm-up
    samples = []
    for _ in range(repeats):
        t = time.perf_counter()
        for _ in range(inner):
            fn()
        samples.append((time.perf_counter() - t) / inner * 1e3)
    return statistics.median(samples), max(samples) - min(samples)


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
    row: dict = {"group": name, "order": group.order, "copies": hidden.blocks[0][1], "width": hidden.dim}
    row["param_ratio"] = sum(p.numel() for p in eq.parameters()) / sum(p.numel() for p in plain.parameters())
    row["basis_build_ms_per_layer"] = build_ms
    eq.train()
    plain.train()
    te, se = timed(train_step(eq, x), repeats, 20)
    tp, sp = timed(train_step(plain, x), repeats, 20)
    row["mlp_train_ms"] = {"equivariant": te, "plain": tp, "spread_eq": se, "spread_plain": sp}
    row["mlp_train_ratio"] = te / tp
    eq.eval()
    plain.eval()
    te, se = timed(eval_step(eq, x), repeats, 50)
    tp, sp = timed(eval_step(plain, x), repeats, 50)
    row["mlp_eval_ms"] = {"equivariant": te, "plain": tp, "spread_eq": se, "spread_plain": sp}
    row["mlp_eval_ratio"] = te / tp

    # GRU over 32 steps: input is defining + trivial, hidden the same 256-unit regular copies.
    gin = Representation.defining(group) + Representation.trivial(group)
    egru = EquivariantGRU(gin, hidden)
    pgru = nn.GRU(gin.dim, hidden.dim, batch_first=True)
    seq = torch.randn(BATCH, 32, gin.dim)
    te, se = timed(train_step(egru, seq), repeats, 3)
    tp, sp = timed(train_step(pgru, seq), repeats, 3)
    row["gru_train_ms"] = {"equivariant": te, "plain": tp, "spread_eq": se, "spread_plain": sp}
    row["gru_train_ratio"] = te / tp
    egru.eval()
    pgru.eval()
    te, se = timed(eval_step(egru, seq), repeats, 5)
    tp, sp = timed(eval_step(pgru, seq), repeats, 5)
    row["gru_eval_ms"] = {"equivariant": te, "plain": tp, "spread_eq": se, "spread_plain": sp}
    row["gru_eval_ratio"] = te / tp
    return row


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--repeats", type=int, default=7)
    args = parser.parse_args(argv)
    torch.manual_seed(0)
    rows = [bench_group("D4", dihedral(4), args.repeats), bench_group("C2", cyclic(2), args.repeats)]
    out = {
        "batch": BATCH,
        "repeats": args.repeats,
        "torch_threads": torch.get_num_threads(),
        "cpu_count": os.cpu_count(),
        "torch": torch.__version__,
        "rows": rows,
    }
    RESULTS.parent.mkdir(parents=True, exist_ok=True)
    tmp = RESULTS.with_suffix(".json.tmp")
    tmp.write_text(json.dumps(out, indent=2))
    os.replace(tmp, RESULTS)
    cols = ["param_ratio", "mlp_eval_ratio", "mlp_train_ratio", "gru_eval_ratio", "gru_train_ratio"]
    print(f"| group | units | {' | '.join(cols)} | basis ms/layer |")
    print("|" + "---|" * (len(cols) + 3))
    for r in rows:
        vals = " | ".join(f"{r[c]:.3f}" for c in cols)
        label = f"{r['group']} ({r['copies']} regular copies)"
        print(f"| {label} | {r['width']} | {vals} | {r['basis_build_ms_per_layer']:.1f} |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
