"""Toy1D: equivariant STABLE vs the same agent with the trivial group, 5 seeds each (SPEC §5, issue 5).

Resumable: a (group, seed) whose summary is already in benchmarks/results/toy1d.json is not
rerun; each finished seed is written at once (atomically). Every seed is reported.

    python benchmarks/toy1d.py [--seeds 0 1 2 3 4] [--groups declared trivial] [key=value ...]
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

from stable_metarl.algorithms.stable import train
from stable_metarl.config import apply_overrides, load_preset, parse_overrides
from stable_metarl.utils.io import atomic_write_text

RESULTS = Path(__file__).parent / "results" / "toy1d.json"
RUNS = Path(__file__).parent.parent / "runs" / "bench_toy1d"


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2, 3, 4])
    parser.add_argument("--groups", nargs="+", default=["declared", "trivial"])
    parser.add_argument("overrides", nargs="*")
    args = parser.parse_args(argv)
    results = json.loads(RESULTS.read_text()) if RESULTS.exists() else {"runs": {}}
    overrides = parse_overrides(args.overrides)
    for group in args.groups:
        for seed in args.seeds:
            key = f"{group}/seed{seed}"
            if key in results["runs"]:
                continue
            cfg = apply_overrides(load_preset("toy1d"), {**overrides, "env.group": group, "train.seed": seed})
            t = time.perf_counter()
            res = train(cfg.validate(), RUNS / group / f"seed{seed}", progress=False)
            s = res.summary
            results["runs"][key] = {
                "test_final": s["test"]["final_score"],
                "ood_final": s["ood"]["final_score"],
                "test_stability": s["test"]["stability"],
                "test_peak": s["test"]["peak"],
                "wall_clock_s": time.perf_counter() - t,
                "test_scores": s["test"]["scores"],
                "ood_scores": s["ood"]["scores"],
            }
            results["overrides"] = overrides
            for g in args.groups:
                done = [v for k, v in results["runs"].items() if k.startswith(g + "/")]
                if done:
                    results[f"median_{g}"] = {
                        "test_final": float(np.median([d["test_final"] for d in done])),
                        "ood_final": float(np.median([d["ood_final"] for d in done])),
                        "seeds": len(done),
                    }
            atomic_write_text(RESULTS, json.dumps(results, indent=2))
            print(key, json.dumps({k: v for k, v in results["runs"][key].items() if not k.endswith("scores")}))
    return 0


if __name__ == "__main__":
    sys.exit(main())
