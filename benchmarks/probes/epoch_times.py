"""What a finished run's epochs cost: its whole wall clock, and the median [25 %, 75 %] over the
epochs after the first update of an epoch's wall clock (the time between its record and the
previous one, less its evaluation), and of ELBO and SAC alone. The first update epoch is left
out: it also runs the ELBO pretraining. With ``train.parallel_inference`` the ELBO runs beside
SAC, so an epoch is less than their sum; ``elbo_wait_s`` is what the ELBO added to it.

    python benchmarks/probes/epoch_times.py RUN_DIR_OR_METRICS_JSONL ... [--out FILE]

A ``metrics.jsonl`` kept apart from its run has no summary: its wall clock is its last record's
and its times to a score are left out.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

from stable_metarl.utils.io import atomic_write_json, read_metrics


def epoch_times(run: Path) -> dict:
    """``run``: a run directory, or a run's ``metrics.jsonl`` kept apart from it."""
    records = read_metrics(run if run.is_file() else run / "metrics.jsonl")
    for before, record in zip(records, records[1:], strict=False):
        record["epoch_wall_s"] = record["wall_clock_s"] - before["wall_clock_s"] - record.get("eval_s", 0.0)
    updates = [r for r in records[1:] if r.get("sac_s", 0) > 0][1:]
    summary = None if run.is_file() else json.loads((run / "summary.json").read_text())

    def spread(values) -> list[float]:
        return [float(np.median(values)), *map(float, np.percentile(values, [25, 75]))]

    return {
        "run": run.name,
        "wall_clock_s": records[-1]["wall_clock_s"] if summary is None else summary["wall_clock_s"],
        "epochs": len(updates),
        "epoch_s": spread([r["epoch_wall_s"] for r in updates]),
        "elbo_s": spread([r["elbo_s"] for r in updates]),
        "sac_s": spread([r["sac_s"] for r in updates]),
        "elbo_wait_s": spread([r["elbo_wait_s"] for r in updates]) if "elbo_wait_s" in updates[0] else None,
        "time_to_threshold": None
        if summary is None
        else {split: summary[split]["time_to_threshold"] for split in ("test", "ood")},
    }


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("runs", nargs="+", type=Path, help="run directories or metrics.jsonl files")
    parser.add_argument("--out", type=Path)
    args = parser.parse_args(argv)
    rows = [epoch_times(r) for r in args.runs]
    for r in rows:
        e = r["epoch_s"]
        print(f"{r['run']}: {r['wall_clock_s']:.0f} s; an epoch {e[0]:.2f} s [{e[1]:.2f}, {e[2]:.2f}] ({r['epochs']})")
    if args.out:
        atomic_write_json(args.out, rows)
    return 0


if __name__ == "__main__":
    sys.exit(main())
