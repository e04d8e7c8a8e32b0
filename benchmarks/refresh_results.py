"""Bring suite results written before a field existed up to date, without training anything.

- Toy1D-multi results without ``task_families``: each evaluation task's family, from the
  result's own config (the task pools are a pure function of env and seed).
- Non-stationary results without ``readaptation_episodes``: the job is run again on its finished
  run (which resumes with nothing left to train, and evaluates). The new result must score every
  task exactly as the stored one did, or the stored one is put back. The training's wall clock
  and run directory are kept from the stored result.

    python benchmarks/refresh_results.py [--results benchmarks/results/suite] [--runs runs/suite]
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from stable_metarl.algorithms.experiment import task_pools
from stable_metarl.config import config_from_dict
from stable_metarl.envs.registry import make_env
from stable_metarl.suite.aggregate import stored_overrides
from stable_metarl.suite.jobs import run_suite, task_families
from stable_metarl.utils.io import atomic_write_text, strict_dumps

HERE = Path(__file__).resolve().parent


def add_families(path: Path) -> bool:
    r = json.loads(path.read_text())
    cfg = config_from_dict(r["config"])
    _, pools = task_pools(cfg, make_env(cfg.env.name))
    changed = False
    for split, tasks in pools.items():
        for key in (split, f"{split}_protocol"):
            if key in r and "task_families" not in r[key]:
                if len(r[key]["task_scores"]) != len(tasks):
                    raise ValueError(f"{path} {key}: {len(r[key]['task_scores'])} scores for {len(tasks)} tasks")
                r[key]["task_families"] = task_families(tasks)
                changed = True
    if changed:
        atomic_write_text(path, strict_dumps(r, indent=2))
    return changed


def add_episodes(path: Path, results_dir: Path, runs_dir: Path) -> bool:
    old_text = path.read_text()
    old = json.loads(old_text)
    if "readaptation_episodes" in old:
        return False
    path.unlink()  # the suite skips a job whose result is on disk
    try:
        overrides = stored_overrides(old)
        run_suite(
            [old["env"]],
            [old["method"]],
            [old["seed"]],
            results_dir=results_dir,
            runs_dir=runs_dir,
            overrides=overrides,
        )
        new = json.loads(path.read_text())
        for split in ("test", "ood"):
            if new[split]["task_scores"] != old[split]["task_scores"]:
                raise RuntimeError(f"{path}: re-evaluation scores {split} tasks differently; kept the stored result")
    except BaseException:
        atomic_write_text(path, old_text)
        raise
    new["wall_clock_s"], new["run_dir"] = old["wall_clock_s"], old["run_dir"]
    atomic_write_text(path, strict_dumps(new, indent=2))
    return True


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--results", type=Path, default=HERE / "results" / "suite")
    parser.add_argument("--runs", type=Path, default=HERE.parent / "runs" / "suite")
    args = parser.parse_args(argv)
    for path in sorted(args.results.glob("toy1d-multi/*/seed*.json")):
        if add_families(path):
            print(f"families added: {path}")
    for path in sorted(args.results.glob("toy1d-nonstationary/*/seed*.json")):
        if add_episodes(path, args.results, args.runs.resolve()):
            print(f"re-evaluated with episodes: {path}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
