"""STABLE against PEARL, TIGR-style, the oracle and the ablations on every environment.

Resumable and parallel-safe: a (env, method, seed) result already in benchmarks/results/suite/
is never rerun, a killed run resumes from its checkpoint, and ``--shard k/n`` lets n processes
split the jobs (one per core). After the jobs, benchmarks/results/suite.json and
benchmarks/RESULTS.md are rewritten from every result on disk.

    python benchmarks/suite.py --envs toy1d toy2d --methods stable tigr pearl --seeds 0 1 2 3 4
        [--set train.epochs=20 ...] [--shard 0/2] [--aggregate-only]
        [--adopt toy1d/stable=runs/bench_toy1d/declared]

Without --envs, --methods or --seeds, the whole plan (every planned method, each env's planned
seeds). Workers claim each job before running it (``<run dir>.claim``), so the same command
started once per core (``taskset -c K python benchmarks/suite.py --set train.threads=1``) runs
what is missing of the plan, each worker taking the next free job; a dead worker's job is taken
over and resumes from its checkpoint. ``--shard k/n`` still splits a job list up front.

``--adopt ENV/METHOD=DIR`` reuses the finished runs DIR/seed<S>
as those jobs' runs when their configs equal the jobs' configs key by key; it refuses otherwise.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from stable_metarl.config import parse_overrides
from stable_metarl.suite.aggregate import aggregate, is_suite_results, write_env_report
from stable_metarl.suite.coverage import PLANNED_SEEDS
from stable_metarl.suite.jobs import ENVS, METHODS, PLANNED_METHODS, adopt_run, run_suite
from stable_metarl.suite.results_markdown import results_markdown
from stable_metarl.utils.io import atomic_write_text

HERE = Path(__file__).parent


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--envs", nargs="+", default=list(ENVS), choices=list(ENVS))
    parser.add_argument("--methods", nargs="+", default=PLANNED_METHODS, choices=list(METHODS))
    parser.add_argument("--seeds", type=int, nargs="+", default=None, help="default: each env's planned seeds")
    parser.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE")
    parser.add_argument("--shard", default="0/1", help="k/n: run jobs k, k+n, k+2n, ...")
    parser.add_argument("--results", type=Path, default=HERE / "results" / "suite")
    parser.add_argument("--runs", type=Path, default=HERE.parent / "runs" / "suite")
    parser.add_argument("--markdown", type=Path, default=HERE / "RESULTS.md")
    parser.add_argument("--aggregate-only", action="store_true")
    parser.add_argument("--adopt", action="append", default=[], metavar="ENV/METHOD=DIR")
    parser.add_argument(
        "--figures", type=Path, default=None, help="also write a report per env here (learning curves per method)"
    )
    args = parser.parse_args(argv)
    k, n = (int(x) for x in args.shard.split("/"))
    if not 0 <= k < n:
        parser.error(f"--shard {args.shard}: expected k/n with 0 <= k < n")
    overrides = parse_overrides(args.overrides)
    for item in args.adopt:
        job, _, source = item.partition("=")
        env, _, method = job.partition("/")
        for seed in args.seeds if args.seeds is not None else range(PLANNED_SEEDS[env]):
            src = Path(source) / f"seed{seed}"
            dest = args.runs / env / method / f"seed{seed}"
            if src.exists() and not dest.exists():
                dest = adopt_run(env, method, seed, src, runs_dir=args.runs, overrides=overrides)
                print(f"adopt {src} -> {dest}")
    if not args.aggregate_only:
        run_suite(
            args.envs,
            args.methods,
            args.seeds,
            results_dir=args.results,
            runs_dir=args.runs,
            overrides=overrides,
            shard=(k, n),
        )
    own = is_suite_results(args.results)
    # the suite's own table also marks what only an older preset's archived results cover
    archive = HERE / "archive" / "suite_superseded" if own else None
    suite = aggregate(args.results, plan=own, drop_stale=own, archive_dir=archive)
    atomic_write_text(args.markdown, results_markdown(suite))
    print(f"wrote {args.results.parent / 'suite.json'} and {args.markdown}")
    if args.figures is not None:
        for env in suite["envs"]:
            out = write_env_report(args.results, env, args.figures / env)
            print(f"report: {out / 'report.md'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
