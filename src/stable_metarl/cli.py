"""Command line: ``stable-metarl train|eval|demo`` (SPEC §8).

stable-metarl train --preset toy1d [--run-dir DIR] [--resume] [key=value ...]
stable-metarl eval RUN_DIR
stable-metarl demo            # short Toy1D run, prints where its report is
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

from stable_metarl.config import ConfigError, apply_overrides, load_preset, parse_overrides

DEMO_OVERRIDES = {"train.epochs": 10, "train.eval_interval": 2, "train.policy_steps": 512, "train.recon_steps": 64}


def _train(args) -> int:
    from stable_metarl.algorithms.stable import TrainingDiverged, train

    cfg = None
    if not args.resume:
        cfg = apply_overrides(load_preset(args.preset), parse_overrides(args.overrides)).validate()
    run_dir = Path(args.run_dir or f"runs/{args.preset}-{time.strftime('%Y%m%d-%H%M%S')}")
    try:
        result = train(cfg, run_dir, resume=args.resume, progress=not args.quiet)
    except TrainingDiverged as err:
        print(f"error: {err}", file=sys.stderr)
        return 3
    print(f"run directory: {result.run_dir}")
    print((result.run_dir / "summary.md").read_text())
    return 0


def _eval(args) -> int:
    from stable_metarl.algorithms.stable import load_experiment

    exp = load_experiment(args.run_dir)
    results, _ = exp.evaluate()
    out = {split: {k: v for k, v in r.items() if k != "scores"} for split, r in results.items()}
    print(json.dumps({"epoch": exp.epoch, **out}, indent=2))
    return 0


def _report(args) -> int:
    from stable_metarl.viz.report import write_report

    out = write_report(args.run_dirs, args.out)
    print(f"report: {out / 'report.md'}")
    return 0


def _demo(args) -> int:
    args.preset, args.resume, args.quiet = "toy1d", False, False
    args.overrides = [f"{k}={v}" for k, v in DEMO_OVERRIDES.items()] + list(args.overrides)
    args.run_dir = args.run_dir or "runs/demo"
    code = _train(args)
    if code == 0:
        args.run_dirs, args.out = [args.run_dir], None
        code = _report(args)
    return code


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="stable-metarl", description="Symmetry-aware meta-RL (STABLE)")
    sub = parser.add_subparsers(dest="command", required=True)
    p = sub.add_parser("train", help="train an agent")
    p.add_argument("--preset", default="toy1d")
    p.add_argument("--run-dir")
    p.add_argument("--resume", action="store_true", help="continue the run in --run-dir from its checkpoint")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.add_argument("overrides", nargs="*", help="key=value config overrides, e.g. sac.hidden=128")
    p.set_defaults(fn=_train)
    p = sub.add_parser("eval", help="evaluate a run's last checkpoint on its test and OOD tasks")
    p.add_argument("run_dir")
    p.set_defaults(fn=_eval)
    p = sub.add_parser("report", help="figures and a Markdown summary of one or more runs")
    p.add_argument("run_dirs", nargs="+")
    p.add_argument("--out", help="output folder (default: RUN_DIR/report of the first run)")
    p.set_defaults(fn=_report)
    p = sub.add_parser("demo", help="a short Toy1D training run")
    p.add_argument("--run-dir")
    p.add_argument("overrides", nargs="*")
    p.set_defaults(fn=_demo)
    args = parser.parse_args(argv)
    if args.command == "train" and args.resume and not args.run_dir:
        parser.error("--resume needs --run-dir")
    try:
        return args.fn(args)
    except (ConfigError, FileNotFoundError) as err:
        print(f"error: {err}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
