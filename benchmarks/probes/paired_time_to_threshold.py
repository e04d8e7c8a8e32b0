"""Two methods' env steps to a score, seed by seed: which is sooner on the same seeds, and how
sure five or ten seeds make that. Reads suite result folders (``<results>/<env>/<method>/seed<S>.json``);
a seed counts where both methods have a result in the same folder. Prints each seed's pair, the
median of the differences, how often each was sooner, and the exact two-sided sign test over
the seeds that were not tied (a method that never got there is later than any that did).

    python benchmarks/probes/paired_time_to_threshold.py RESULTS_DIR ... --env toy1d \\
        --methods stable tigr [--split test] [--threshold 0.9] [--out FILE]
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path

import numpy as np

from stable_metarl.utils.io import atomic_write_json


def env_steps_to(result: dict, split: str, threshold: str) -> float:
    """Env steps at the first evaluation at or above ``threshold``; inf if never."""
    steps = result[split]["time_to_threshold"][threshold]["env_steps"]
    return math.inf if steps is None else float(steps)


def sign_test(wins: int, losses: int) -> float:
    """Exact two-sided binomial p-value of ``wins`` against ``losses`` at even odds."""
    n = wins + losses
    if n == 0:
        return 1.0
    tail = sum(math.comb(n, k) for k in range(min(wins, losses) + 1)) / 2**n
    return min(1.0, 2 * tail)


def paired(dirs: list[Path], env: str, first: str, second: str, split: str, threshold: str) -> dict:
    pairs = []
    for folder in dirs:
        for path in sorted((folder / env / first).glob("seed*.json")):
            other = folder / env / second / path.name
            if not other.exists():
                continue
            a, b = json.loads(path.read_text()), json.loads(other.read_text())
            pairs.append(
                {
                    "folder": str(folder),
                    "seed": a["seed"],
                    first: env_steps_to(a, split, threshold),
                    second: env_steps_to(b, split, threshold),
                }
            )
    if not pairs:
        raise SystemExit(f"no seed has results of both {first} and {second} on {env} in {[str(d) for d in dirs]}")
    diffs = np.array([p[first] - p[second] for p in pairs])  # inf - inf is nan: both never
    sooner = int(np.sum(diffs < 0))
    later = int(np.sum(diffs > 0))
    finite = diffs[np.isfinite(diffs)]
    return {
        "env": env,
        "split": split,
        "threshold": threshold,
        "methods": [first, second],
        "pairs": pairs,
        f"{first}_median": float(np.median([p[first] for p in pairs])),
        f"{second}_median": float(np.median([p[second] for p in pairs])),
        "median_difference": float(np.median(diffs)) if len(finite) == len(diffs) else None,
        f"{first}_sooner": sooner,
        "tied": int(len(pairs) - sooner - later),
        f"{first}_later": later,
        "sign_test_p": sign_test(sooner, later),
    }


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("results", nargs="+", type=Path)
    parser.add_argument("--env", required=True)
    parser.add_argument("--methods", nargs=2, required=True, metavar=("FIRST", "SECOND"))
    parser.add_argument("--split", default="test", choices=["test", "ood"])
    parser.add_argument("--threshold", default="0.9", choices=["0.9", "0.95"])
    parser.add_argument("--out", type=Path)
    args = parser.parse_args(argv)
    first, second = args.methods
    out = paired(args.results, args.env, first, second, args.split, args.threshold)

    def k(x: float) -> str:
        return "never" if math.isinf(x) else f"{x / 1000:g} k"

    for p in out["pairs"]:
        print(f"seed {p['seed']}: {first} {k(p[first])}, {second} {k(p[second])}")
    diff = out["median_difference"]
    print(
        f"median {first} {k(out[first + '_median'])}, {second} {k(out[second + '_median'])}; "
        f"median difference {'undefined (a never)' if diff is None else k(diff)}; {first} sooner on "
        f"{out[first + '_sooner']}, tied on {out['tied']}, later on {out[first + '_later']} of "
        f"{len(out['pairs'])} seeds; sign test p = {out['sign_test_p']:.3f}"
    )
    if args.out:
        atomic_write_json(args.out, out)
    return 0


if __name__ == "__main__":
    sys.exit(main())
