"""Command line (SPEC §8). Bad input exits with code 2 and one line naming the key or file.

stable-metarl train [--preset toy1d] [--run-dir DIR] [--restart] [key=value ...]   # a new run
stable-metarl train --run-dir DIR --resume [train.epochs=N ...]   # continue it (run_dir.RESUMABLE_KEYS may change)
stable-metarl eval RUN_DIR                                         # evaluate its last checkpoint
stable-metarl report RUN_DIR|SWEEP_DIR ... [--out DIR]             # figures and report.md
stable-metarl sweep --preset toy1d --space toy1d_report --sampler tpe --trials 16 --seeds 2 [key=value ...]
stable-metarl demo            # STABLE and the trivial-group baseline on Toy1D side by side, one per core
"""

from __future__ import annotations

import argparse
import json
import shutil
import subprocess
import sys
import time
from pathlib import Path

from stable_metarl.algorithms.run_dir import RESUMABLE_KEYS
from stable_metarl.config import ConfigError, apply_overrides, load_preset, parse_overrides
from stable_metarl.utils.io import strict_dumps

#: the demo trains the main preset as it is, for fewer epochs: 40 k env steps, by which the
#: median fresh seed of the Toy1D suite scores 0.9 on test and on the mirrored goals
DEMO_EPOCHS = 10
#: the demo's two agents: the same code, the declared symmetry or none
DEMO_AGENTS = {"stable": "declared", "trivial": "trivial"}


def _train(args) -> int:
    from stable_metarl.algorithms.runner import TrainingDiverged, train

    cfg, overrides, preset = None, parse_overrides(args.overrides), args.preset or "toy1d"
    if args.resume:
        if args.preset is not None:
            raise ConfigError("--resume continues the run's own config: drop --preset")
        if args.restart:
            raise ConfigError("--resume and --restart exclude each other")
    else:
        cfg = apply_overrides(load_preset(preset), overrides).validate()
    run_dir = Path(args.run_dir or f"runs/{preset}-{time.strftime('%Y%m%d-%H%M%S')}")
    try:
        result = train(
            cfg,
            run_dir,
            resume=args.resume,
            restart=args.restart,
            resume_overrides=overrides if args.resume else None,
            progress=not args.quiet,
            on_resume=_print_resume_changes,
        )
    except TrainingDiverged as err:
        print(f"error: {err}", file=sys.stderr)
        return 3
    print(f"run directory: {result.run_dir}")
    print((result.run_dir / "summary.md").read_text())
    return 0


def _print_resume_changes(changes: dict) -> None:
    for key, (old, new) in changes.items():
        print(f"resume: {key} {old} -> {new}")


def _eval(args) -> int:
    from stable_metarl.algorithms.runner import load_experiment
    from stable_metarl.eval.probe_options import evaluation_keys

    exp = load_experiment(args.run_dir, evaluation=evaluation_keys(args.actions, latent_noise=args.latent_noise))
    results, _ = exp.evaluate()
    out = {split: {k: v for k, v in r.items() if k != "scores"} for split, r in results.items()}
    protocol = {"eval_actions": exp.cfg.train.eval_actions, "eval_latent_noise": exp.cfg.eval_latent_noise()}
    print(strict_dumps({"epoch": exp.epoch, **protocol, **out}, indent=2))
    return 0


def _report(args) -> int:
    from stable_metarl.viz.report import write_report

    out = write_report(args.run_dirs, args.out)
    print(f"report: {out / 'report.md'}")
    return 0


def _sweep(args) -> int:
    from stable_metarl.sweep.space import load_space, resolve_space_path
    from stable_metarl.sweep.study import SweepSpec, run_sweep

    base = apply_overrides(load_preset(args.preset), parse_overrides(args.overrides)).validate()
    params = load_space(resolve_space_path(args.space), base)  # every error before any trial runs
    sweep_dir = Path(args.sweep_dir or f"sweeps/{args.preset}-{Path(args.space).stem}")
    seeds = list(range(args.seed_offset, args.seed_offset + args.seeds))
    spec = SweepSpec(
        base,
        params,
        sweep_dir,
        sampler=args.sampler,
        trials=args.trials,
        seeds=seeds,
        storage=args.storage,
        workers=args.workers,
        study_name=args.study_name or sweep_dir.name,
        split=args.objective,
        pruner=args.pruner,
        baseline=not args.no_baseline,
    )
    if args.backend == "ray":
        from stable_metarl.sweep.ray_backend import run_ray_sweep

        summary = run_ray_sweep(spec, address=args.ray_address, cpus=args.workers)
    else:
        summary = run_sweep(spec)
    best = summary.get("best")
    print(f"sweep directory: {sweep_dir}")
    if best:
        print(f"best: {strict_dumps(best, default=str)}")
    if (sweep_dir / "trials.md").exists():
        print((sweep_dir / "trials.md").read_text())
    return 0


def _demo(args) -> int:
    """Train STABLE and the trivial-group baseline on the toy1d preset at once (one process per
    core), then print both agents' scores on the training side and on the mirrored goals, and
    write one report with both agents' trajectories."""
    root = Path(args.run_dir or "runs/demo")
    apply_overrides(load_preset("toy1d"), parse_overrides(args.overrides)).validate()  # refuse bad input up front
    procs = {}
    for name, group in DEMO_AGENTS.items():
        run_dir = root / name
        if run_dir.exists():
            shutil.rmtree(run_dir)  # the demo always starts fresh
        cmd = [sys.executable, "-m", "stable_metarl.cli", "train", "--preset", "toy1d", "--run-dir", str(run_dir)]
        cmd += ["--quiet", f"env.group={group}", f"train.epochs={DEMO_EPOCHS}", "train.threads=1", *args.overrides]
        procs[name] = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    print(f"training STABLE and the trivial-group baseline on toy1d, {DEMO_EPOCHS} epochs each, one per core")
    t0 = time.perf_counter()
    errors = {name: p.communicate()[1] for name, p in procs.items()}
    failed = [name for name, p in procs.items() if p.returncode != 0]
    if failed:
        for name in failed:
            print(f"error: the {name} run failed:\n{errors[name].strip()}", file=sys.stderr)
        return procs[failed[0]].returncode
    print(f"both done in {time.perf_counter() - t0:.0f} s\n")
    print("| agent | test score (goals on the training side) | OOD score (mirrored goals, never seen) "
          "| env steps to OOD >= 0.9 |")  # fmt: skip
    print("|---|---|---|---|")
    for name in DEMO_AGENTS:
        summary = json.loads((root / name / "summary.json").read_text())
        hit = summary["ood"]["time_to_threshold"]["0.9"]["env_steps"]
        print(
            f"| {name} | {summary['test']['final_score']:.3f} | {summary['ood']['final_score']:.3f} "
            f"| {'never' if hit is None else hit} |"
        )
    args.run_dirs, args.out = [root / name for name in DEMO_AGENTS], root / "report"
    return _report(args)


class _Parser(argparse.ArgumentParser):
    """Usage mistakes in one line, like every other bad input (exit code 2)."""

    def error(self, message: str):
        self.exit(2, f"error: {self.prog}: {message} (see --help)\n")


def main(argv: list[str] | None = None) -> int:
    parser = _Parser(prog="stable-metarl", description="Symmetry-aware meta-RL (STABLE)")
    sub = parser.add_subparsers(dest="command", required=True, parser_class=_Parser)
    p = sub.add_parser("train", help="train an agent")
    p.add_argument("--preset", help="preset name or YAML path (default: toy1d)")
    p.add_argument("--run-dir")
    p.add_argument(
        "--resume",
        action="store_true",
        help=f"continue the run in --run-dir from its checkpoint; overrides may change {', '.join(RESUMABLE_KEYS)}",
    )
    p.add_argument("--restart", action="store_true", help="delete the run already in --run-dir and start over")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.add_argument("overrides", nargs="*", help="key=value config overrides, e.g. sac.hidden=128")
    p.set_defaults(fn=_train)
    p = sub.add_parser("eval", help="evaluate a run's last checkpoint on its test and OOD tasks")
    p.add_argument("run_dir")
    p.add_argument(
        "--actions",
        choices=["mean", "sample"],
        help="act with the policy's mean or sample from it (default: the run's train.eval_actions)",
    )
    p.add_argument(
        "--latent-noise",
        type=float,
        help="the std multiple the policy's z is sampled with around its component's mean; 0: the mean, "
        "-1: the training's (default: the run's train.eval_latent_noise)",
    )
    p.set_defaults(fn=_eval)
    p = sub.add_parser("report", help="figures and a Markdown summary of runs and sweeps (RUN_DIR or SWEEP_DIR)")
    p.add_argument("run_dirs", nargs="+")
    p.add_argument("--out", help="output folder (default: RUN_DIR/report of the first run)")
    p.set_defaults(fn=_report)
    p = sub.add_parser("sweep", help="hyperparameter search (Optuna; resumable; local workers or Ray)")
    p.add_argument("--preset", default="toy1d")
    p.add_argument("--space", default="toy1d_report", help="search space YAML path or shipped name")
    p.add_argument("--sampler", default="tpe", choices=["grid", "random", "tpe"])
    p.add_argument("--trials", type=int, default=16)
    p.add_argument("--seeds", type=int, default=2, help="seeds per trial")
    p.add_argument("--seed-offset", type=int, default=0, help="first seed")
    p.add_argument("--storage", help="SQLAlchemy URL (e.g. postgresql+psycopg://...) or journal:PATH")
    p.add_argument("--workers", type=int, default=1, help="parallel local workers (or Ray CPUs)")
    p.add_argument("--backend", default="local", choices=["local", "ray"])
    p.add_argument("--ray-address", help="an existing Ray cluster (default: start a local Ray)")
    p.add_argument("--sweep-dir")
    p.add_argument("--study-name")
    p.add_argument("--objective", default="ood", choices=["ood", "test", "both"])
    p.add_argument("--pruner", default="median", choices=["median", "wilcoxon", "none"])
    p.add_argument("--no-baseline", action="store_true", help="do not run the preset's own values as the first trial")
    p.add_argument("overrides", nargs="*", help="key=value overrides of the preset (e.g. train.epochs=20)")
    p.set_defaults(fn=_sweep)
    p = sub.add_parser("demo", help="STABLE and the trivial-group baseline on Toy1D, side by side")
    p.add_argument("--run-dir")
    p.add_argument("overrides", nargs="*")
    p.set_defaults(fn=_demo)
    args = parser.parse_args(argv)
    if args.command == "train" and args.resume and not args.run_dir:
        parser.error("--resume needs --run-dir")
    try:
        return args.fn(args)
    except OSError as err:  # a missing file, a read-only directory, a full disk: name the path
        where = f"{err.filename}: " if err.filename else ""
        print(f"error: {where}{err.strerror or err}", file=sys.stderr)
        return 2
    except ValueError as err:  # ConfigError and the other input checks: one line naming the key or file
        print(f"error: {err}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
