"""What one ELBO step and one SAC update of the Toy1D recipe cost, and what other sizes or float
settings would cost, measured in one process and alternated so that a busy machine slows every
setting alike.

Each setting builds the toy1d preset's experiment with its overrides, fills the replay as the
recipe does before its first update (its warm-up epochs and three more collections), and times
``--elbo`` ELBO steps and ``--sac`` SAC updates per repeat. ``flush_denormal`` runs the baseline
with denormal floats flushed to zero. Reports each setting's median milliseconds and its ratio to
the baseline's in the same repeat (median and range).

    python benchmarks/probes/step_costs.py [--repeats 5] [--out FILE]
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path

import torch

from stable_metarl.algorithms.runner import make_experiment
from stable_metarl.config import apply_overrides, load_preset
from stable_metarl.utils.io import atomic_write_text, strict_dumps

#: name -> (overrides, flush denormals)
SETTINGS = {
    "baseline": ({}, False),
    "flush_denormal": ({}, True),
    "sac_batch_512": ({"sac.batch_size": 512}, False),
    "sac_hidden_64": ({"sac.hidden": 64}, False),
    "elbo_batch_512": ({"encoder.batch_size": 512}, False),
    "elbo_episode_times_32": ({"encoder.times_per_episode": 32}, False),
}


def prepared(overrides: dict):
    exp = make_experiment(apply_overrides(load_preset("toy1d"), {"train.seed": 12, "train.threads": 1, **overrides}))
    for _ in range(exp.cfg.train.initial_epochs):
        exp.collect()
        exp.epoch += 1
    for _ in range(3):
        exp.collect()
    for _ in range(20):
        exp.elbo.step(exp.replay)
    exp.relabel()
    for _ in range(20):
        exp.agent.sac.update(exp.sac_batch())
    return exp


def timed(fn, n: int) -> float:
    t = time.perf_counter()
    for _ in range(n):
        fn()
    return (time.perf_counter() - t) / n * 1000


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--elbo", type=int, default=30)
    parser.add_argument("--sac", type=int, default=200)
    parser.add_argument("--out", type=Path, default=None)
    args = parser.parse_args(argv)
    torch.set_num_threads(1)
    exps = {name: prepared(overrides) for name, (overrides, _) in SETTINGS.items()}
    ms: dict[str, dict[str, list[float]]] = {name: {"elbo": [], "sac": []} for name in SETTINGS}
    try:
        for _ in range(args.repeats):
            for name, exp in exps.items():
                torch.set_flush_denormal(SETTINGS[name][1])
                ms[name]["elbo"].append(timed(lambda e=exp: e.elbo.step(e.replay), args.elbo))
                ms[name]["sac"].append(timed(lambda e=exp: e.agent.sac.update(e.sac_batch()), args.sac))
    finally:
        torch.set_flush_denormal(False)
    out = {"repeats": args.repeats, "elbo_steps": args.elbo, "sac_updates": args.sac, "settings": {}}
    for name in SETTINGS:
        row = {}
        for part in ("elbo", "sac"):
            ratios = [a / b for a, b in zip(ms[name][part], ms["baseline"][part], strict=True)]
            row[f"{part}_ms"] = statistics.median(ms[name][part])
            row[f"{part}_ratio"] = statistics.median(ratios)
            row[f"{part}_ratio_range"] = [min(ratios), max(ratios)]
        out["settings"][name] = row
        print(
            f"{name:16s} ELBO {row['elbo_ms']:6.1f} ms (x{row['elbo_ratio']:.2f})  "
            f"SAC {row['sac_ms']:6.2f} ms (x{row['sac_ratio']:.2f})"
        )
    if args.out:
        atomic_write_text(args.out, strict_dumps(out, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
