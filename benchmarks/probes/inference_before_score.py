"""Does a Toy1D run's encoder or its policy lag? From a run's ``metrics.jsonl``: the first
evaluation at which the posterior puts ``--side`` of its mass on the goal's true side after 5
steps of the test episodes, the test score there, and the first evaluation at which the test
and OOD scores reach ``--score``. A run whose side is known epochs before its score gets there
is waiting for its policy; one whose score follows the side at once was waiting for its encoder.

    python benchmarks/probes/inference_before_score.py METRICS.jsonl ... [--side 0.9] [--score 0.9] [--out FILE]
"""

from __future__ import annotations

import argparse
import statistics
import sys
from pathlib import Path

from stable_metarl.utils.io import atomic_write_json, read_metrics


def first_at(evaluations: list[dict], key: str, threshold: float) -> dict | None:
    return next((r for r in evaluations if r[key] >= threshold), None)


def lag(path: Path, side: float, score: float) -> dict:
    evaluations = [r for r in read_metrics(path) if "eval/test_score" in r]
    if not evaluations or "eval/test_side_prob_t5" not in evaluations[0]:
        raise SystemExit(f"{path}: no goal-inference metrics (eval/test_side_prob_t5); is it a Toy1D STABLE run?")
    known = first_at(evaluations, "eval/test_side_prob_t5", side)
    test, ood = (first_at(evaluations, f"eval/{split}_score", score) for split in ("test", "ood"))
    return {
        "metrics": str(path),
        "side_known_env_steps": known and known["env_steps"],
        "test_score_when_side_known": known and known["eval/test_score"],
        "test_goal_error_t20_when_side_known": known and known["eval/test_goal_error_t20"],
        "test_score_env_steps": test and test["env_steps"],
        "ood_score_env_steps": ood and ood["env_steps"],
    }


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("metrics", type=Path, nargs="+")
    parser.add_argument("--side", type=float, default=0.9, help="probability on the true side after 5 steps")
    parser.add_argument("--score", type=float, default=0.9)
    parser.add_argument("--out", type=Path, default=None)
    args = parser.parse_args(argv)
    runs = [lag(p, args.side, args.score) for p in args.metrics]
    gaps = [
        r["test_score_env_steps"] - r["side_known_env_steps"]
        for r in runs
        if r["test_score_env_steps"] is not None and r["side_known_env_steps"] is not None
    ]
    out = {
        "side": args.side,
        "score": args.score,
        "runs": runs,
        "median_env_steps_from_side_to_test_score": statistics.median(gaps) if gaps else None,
    }
    for r in runs:
        there = r["test_score_when_side_known"]
        print(
            f"{r['metrics']}: side known at {r['side_known_env_steps']} (test score there "
            f"{'-' if there is None else f'{there:.2f}'}), test >= {args.score} at {r['test_score_env_steps']}, "
            f"OOD at {r['ood_score_env_steps']}"
        )
    if args.out:
        atomic_write_json(args.out, out)
    return 0


if __name__ == "__main__":
    sys.exit(main())
