"""Toy1D: equivariant STABLE vs the same agent with the trivial group, 5 seeds each.

Resumable and parallel-safe: each (group, seed) writes benchmarks/results/toy1d/<group>_seed<k>.json
when it finishes and is skipped when that file exists; benchmarks/results/toy1d.json aggregates
every finished run (all seeds reported, medians per group). Run two instances with disjoint
--seeds to use both cores.

    python benchmarks/toy1d.py [key=value ...] [--groups declared trivial] [--seeds 0 1 2 3 4]
        [--preset sweeps/toy1d/best_preset.yaml --name toy1d_sweep_best]

(overrides first: --seeds and --groups take every word after them). ``--name`` keeps another
preset's results apart: benchmarks/results/<name>/ and <name>.json, runs in runs/bench_<name>.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

from stable_metarl.algorithms.runner import train
from stable_metarl.config import apply_overrides, load_preset, parse_overrides
from stable_metarl.utils.io import atomic_write_json

RESULTS_DIR = Path(__file__).parent / "results"
RUNS_ROOT = Path(__file__).parent.parent / "runs"


def _stability(values) -> dict:
    """The lowest stability over seeds, ignoring seeds where it is undefined (a peak below the
    threshold of ``stable_metarl.eval.metrics.stability``: null in the per-run files)."""
    defined = [v for v in values if v is not None and np.isfinite(v)]
    return {"min": float(np.min(defined)) if defined else None, "undefined_seeds": len(values) - len(defined)}


def aggregate(name: str = "toy1d") -> dict:
    runs = {p.stem: json.loads(p.read_text()) for p in sorted((RESULTS_DIR / name).glob("*.json"))}
    out: dict = {"runs": runs}
    for group in sorted({r["group"] for r in runs.values()}):
        done = [r for r in runs.values() if r["group"] == group]
        test_stab = _stability([r["test_stability"] for r in done])
        ood_stab = _stability([r["ood_stability"] for r in done])
        out[f"median_{group}"] = {
            "seeds": len(done),
            "test_final": float(np.median([r["test_final"] for r in done])),
            "ood_final": float(np.median([r["ood_final"] for r in done])),
            "test_last_window": float(np.median([r["test_last_window"] for r in done])),
            "ood_last_window": float(np.median([r["ood_last_window"] for r in done])),
            "min_test_stability": test_stab["min"],
            "min_ood_stability": ood_stab["min"],
            "test_stability_undefined_seeds": test_stab["undefined_seeds"],
            "ood_stability_undefined_seeds": ood_stab["undefined_seeds"],
            "max_wall_clock_s": float(np.max([r["wall_clock_s"] for r in done])),
        }
    atomic_write_json(RESULTS_DIR / f"{name}.json", out)
    return out


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2, 3, 4])
    parser.add_argument("--groups", nargs="+", default=["declared", "trivial"])
    parser.add_argument("--preset", default="toy1d", help="preset name or YAML path")
    parser.add_argument("--name", default="toy1d", help="results name (benchmarks/results/<name>/)")
    parser.add_argument("overrides", nargs="*")
    args = parser.parse_args(argv)
    overrides = parse_overrides(args.overrides)
    for group in args.groups:
        for seed in args.seeds:
            path = RESULTS_DIR / args.name / f"{group}_seed{seed}.json"
            if path.exists():
                continue
            cfg = apply_overrides(load_preset(args.preset), {**overrides, "env.group": group, "train.seed": seed})
            run_dir = RUNS_ROOT / f"bench_{args.name}" / group / f"seed{seed}"
            resume = (run_dir / "checkpoints" / "last.pt").exists()  # a killed run continues
            s = train(None if resume else cfg.validate(), run_dir, resume=resume, progress=False).summary
            record = {
                "group": group,
                "seed": seed,
                "preset": args.preset,
                "overrides": overrides,
                "test_final": s["test"]["final_score"],
                "ood_final": s["ood"]["final_score"],
                "test_last_window": s["test"]["last_window"],
                "ood_last_window": s["ood"]["last_window"],
                "test_stability": s["test"]["stability"],
                "ood_stability": s["ood"]["stability"],
                "test_peak": s["test"]["peak"],
                "wall_clock_s": s["wall_clock_s"],  # training time, across resumes
                "env_steps": s.get("env_steps"),
                "eval_epochs": s["eval_epochs"],
                "test_scores": s["test"]["scores"],
                "ood_scores": s["ood"]["scores"],
            }
            atomic_write_json(path, record)
            print(
                f"{group} seed {seed}: test {record['test_final']:.3f} ood {record['ood_final']:.3f} "
                f"stability {record['test_stability']:.3f} ({record['wall_clock_s']:.0f} s)",
                flush=True,
            )
            aggregate(args.name)
    return 0


if __name__ == "__main__":
    sys.exit(main())
