"""What the suite's runs of one env and method would have scored with fewer epochs.

With a constant encoder lr (``encoder.lr_decay`` 1), nothing in a run depends on
``train.epochs`` before its last epoch, so a run of N epochs is the first N epochs of a longer
one: its curve cut at N epochs' env steps (N must be an evaluation epoch, as the last epoch
always is). From each cut curve, per seed and split: the final score, the last 20 % of
evaluations and the stability ratio (``eval.metrics.stability``, as the suite computes them), the
first evaluations >= 0.8 and >= 0.9 (their median counts a seed that never got there as infinitely
late, as the suite does), and the wall clock at the cut (older results kept none). Task scores are
only stored for the last evaluation, so no task IQM is given.

    python benchmarks/probes/shorter_budget.py --env toy1d --method stable --epochs 16 [--out FILE]
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

from stable_metarl.eval.metrics import median_time_to_threshold, stability, time_to_threshold
from stable_metarl.suite.aggregate import result_eval_env_steps
from stable_metarl.utils.io import atomic_write_text, strict_dumps

SUITE = Path(__file__).resolve().parents[1] / "results" / "suite"
THRESHOLDS = (0.8, 0.9)  # the suite's 0.9, and 0.8 for envs where few seeds reach 0.9


def cut(result: dict, epochs: int) -> dict:
    decay = result["config"]["encoder"].get("lr_decay", 1.0)
    if decay != 1.0:
        raise ValueError(f"seed {result['seed']}: encoder.lr_decay={decay}, so its lr depends on train.epochs")
    if epochs not in result["eval_epochs"]:
        raise ValueError(
            f"--epochs {epochs}: not an evaluation epoch of seed {result['seed']} ({result['eval_epochs']})"
        )
    n = result["eval_epochs"].index(epochs) + 1
    steps = result_eval_env_steps(result)[:n]
    wall = result["eval_wall_clock_s"][n - 1] if "eval_wall_clock_s" in result else None  # older results kept none
    out = {"seed": result["seed"], "env_steps": steps[-1], "wall_clock_s": wall}
    for split in ("test", "ood"):
        curve = result[split]["curve"][:n]
        first = time_to_threshold(curve, steps, thresholds=THRESHOLDS)
        st = stability(curve)
        out[split] = {
            "final": curve[-1],
            "last_window": st["last_window"],
            "stability": st["stability"],
            **{f"first_{t:g}_env_steps": first[f"{t:g}"]["env_steps"] for t in THRESHOLDS},
        }
    return out


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--env", required=True)
    parser.add_argument("--method", required=True)
    parser.add_argument("--epochs", type=int, required=True, help="the shorter run's train.epochs")
    parser.add_argument("--suite", type=Path, default=SUITE)
    parser.add_argument("--out", type=Path)
    args = parser.parse_args(argv)
    files = sorted((args.suite / args.env / args.method).glob("seed*.json"))
    if not files:
        raise SystemExit(f"no results in {args.suite / args.env / args.method}")
    full = [json.loads(f.read_text()) for f in files]
    rows = [cut(r, args.epochs) for r in full]
    medians = {
        split: {k: float(np.median([r[split][k] for r in rows])) for k in ("final", "last_window", "stability")}
        for split in ("test", "ood")
    }
    keys = [f"first_{t:g}_env_steps" for t in THRESHOLDS]
    for split in ("test", "ood"):
        for key in keys:
            medians[split][key] = median_time_to_threshold([r[split] for r in rows], key)["median"]
    out = {
        "env": args.env,
        "method": args.method,
        "epochs": args.epochs,
        "full_epochs": [r["eval_epochs"][-1] for r in full],
        "seeds": rows,
        "medians": medians,
    }
    print(f"{args.env} / {args.method}, cut at {args.epochs} epochs ({rows[0]['env_steps'] // 1000} k env steps):")
    print("| seed | wall clock at the cut | final test / OOD | last 20 % test / OOD | stability test / OOD |")
    print("|---|---|---|---|---|")
    for r in rows:
        t, o = r["test"], r["ood"]
        wall = "—" if r["wall_clock_s"] is None else f"{r['wall_clock_s']:.0f} s"
        print(
            f"| {r['seed']} | {wall} | {t['final']:.3f} / {o['final']:.3f} | "
            f"{t['last_window']:.3f} / {o['last_window']:.3f} | {t['stability']:.3f} / {o['stability']:.3f} |"
        )
    m = medians
    print(
        f"| median | | {m['test']['final']:.3f} / {m['ood']['final']:.3f} | {m['test']['last_window']:.3f} / "
        f"{m['ood']['last_window']:.3f} | {m['test']['stability']:.3f} / {m['ood']['stability']:.3f} |"
    )
    for key in keys:
        print(f"median {key}, test / OOD: {m['test'][key]} / {m['ood'][key]}")
    if args.out:
        atomic_write_text(args.out, strict_dumps(out, indent=2))
        print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
