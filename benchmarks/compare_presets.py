"""Two or more Toy1D benchmark results side by side: does a tuned preset beat the default?

Reads benchmarks/results/<name>/<group>_seed<k>.json as written by benchmarks/toy1d.py and, per
name, gives every seed's final and last-window scores with their median, min and max. Names that
share seeds are also compared seed by seed (the same seed draws the same tasks and the same
initial networks in both). Writes the comparison to --out and prints it as Markdown.

    python benchmarks/compare_presets.py toy1d_autograd_gru toy1d_sweep_best_fresh toy1d \
        toy1d_copy_major toy1d_sweep_best --out benchmarks/results/sweep_best_vs_default.json
"""

from __future__ import annotations

import argparse
import itertools
import json
import sys
from pathlib import Path

import numpy as np

from stable_metarl.utils.io import atomic_write_json

RESULTS_DIR = Path(__file__).parent / "results"
KEYS = ("test_final", "ood_final", "test_last_window", "ood_last_window")


def load(name: str, group: str) -> dict[int, dict]:
    files = list((RESULTS_DIR / name).glob(f"{group}_seed*.json"))
    if not files:
        raise SystemExit(
            f"no results for {name!r}, group {group!r}: expected {RESULTS_DIR / name}/{group}_seed<k>.json"
        )
    runs = sorted((json.loads(p.read_text()) for p in files), key=lambda r: r["seed"])  # seed 10 after 9
    return {r["seed"]: r for r in runs}


def summarise(runs: dict[int, dict]) -> dict:
    out: dict = {"seeds": list(runs), "preset": sorted({str(r["preset"]) for r in runs.values()})}
    for key in KEYS:
        v = np.array([r[key] for r in runs.values()])
        out[key] = {
            "per_seed": v.tolist(),
            "median": float(np.median(v)),
            "min": float(v.min()),
            "max": float(v.max()),
        }
    return out


def paired(a: dict[int, dict], b: dict[int, dict], key: str) -> dict | None:
    shared = sorted(set(a) & set(b))
    if not shared:
        return None
    diff = np.array([b[s][key] - a[s][key] for s in shared])
    return {"seeds": shared, "difference_per_seed": diff.tolist(), "second_higher_on": int((diff > 0).sum())}


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("names", nargs="+", help="result names under benchmarks/results/")
    parser.add_argument("--group", default="declared")
    parser.add_argument("--out", type=Path, required=True)
    args = parser.parse_args(argv)
    runs = {name: load(name, args.group) for name in args.names}
    out: dict = {"group": args.group, "results": {n: summarise(r) for n, r in runs.items()}, "paired": {}}
    for first, second in itertools.combinations(args.names, 2):
        cmp = {key: paired(runs[first], runs[second], key) for key in ("ood_final", "test_final")}
        if cmp["ood_final"] is not None:
            out["paired"][f"{second} - {first}"] = cmp
    atomic_write_json(args.out, out)
    print("| results | seeds | test final, median [min, max] | OOD final, median [min, max] |")
    print("|---|---|---|---|")
    for name, s in out["results"].items():
        t, o = s["test_final"], s["ood_final"]
        seeds = ", ".join(map(str, s["seeds"]))
        print(
            f"| {name} | {seeds} | {t['median']:.3f} [{t['min']:.3f}, {t['max']:.3f}] "
            f"| {o['median']:.3f} [{o['min']:.3f}, {o['max']:.3f}] |"
        )
    for label, cmp in out["paired"].items():
        d = cmp["ood_final"]
        diffs = ", ".join(f"{x:+.3f}" for x in d["difference_per_seed"])
        print(f"\n{label}, OOD final per shared seed {d['seeds']}: {diffs} (higher on {d['second_higher_on']})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
