"""Train one preset twice, relabeling the buffer and encoding each SAC batch on the fly, and
print the first epoch whose metrics differ (docs/baselines.md: the two are the same computation
up to float rounding).

    python benchmarks/probes/compare_relabel_modes.py --preset toy1d --epochs 7
"""

from __future__ import annotations

import argparse
import math

import torch

from stable_metarl.algorithms.runner import make_experiment
from stable_metarl.config import apply_overrides, load_preset, parse_overrides


def same(a, b) -> bool:
    return a == b or (isinstance(a, float) and isinstance(b, float) and math.isnan(a) and math.isnan(b))


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--preset", default="toy1d")
    parser.add_argument("--epochs", type=int, default=7)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--set", nargs="*", default=[], metavar="KEY=VALUE")
    args = parser.parse_args(argv)
    torch.set_num_threads(1)
    records = {}
    for mode in ("buffer", "batch"):
        overrides = {**parse_overrides(args.set), "train.seed": args.seed, "train.relabel": mode}
        exp = make_experiment(apply_overrides(load_preset(args.preset), overrides).validate())
        records[mode] = [exp.run_epoch() for _ in range(args.epochs)]
    for a, b in zip(records["buffer"], records["batch"], strict=True):
        differ = {k: (a[k], b.get(k)) for k in a if not k.endswith("_s") and not same(a[k], b.get(k))}
        sac = f"SAC {a.get('sac_s', 0.0):.1f} s vs {b.get('sac_s', 0.0):.1f} s"
        print(f"epoch {a['epoch']}: {'identical' if not differ else f'{len(differ)} metrics differ'} ({sac})")
        for k, (x, y) in list(differ.items())[:3]:
            print(f"    {k}: buffer {x!r}, batch {y!r}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
