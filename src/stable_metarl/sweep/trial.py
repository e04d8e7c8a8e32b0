"""One sweep trial: the same config trained with several seeds in lockstep, one run directory each.

Stepping the seeds together lets the trial report the seed-mean score after every evaluation,
so a pruner can stop a hopeless trial early. Each seed's directory is an ordinary ``train`` run
(``trial_dir/seed_S``): it can be evaluated, reported on, and resumed after a crash.
"""

from __future__ import annotations

import copy
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from stable_metarl.algorithms.runner import TrainingRun
from stable_metarl.config import ExperimentConfig, apply_overrides
from stable_metarl.eval.metrics import stability

#: which evaluation score the objective is computed from
OBJECTIVE_SPLITS = ("ood", "test", "both")


@dataclass
class TrialResult:
    objective: float  #: mean over seeds of the last-window score (final behaviour, not the peak)
    peak: float  #: mean over seeds of each seed's peak score
    per_seed: list[dict]
    wall_clock_s: float


def split_score(record: dict, split: str) -> float:
    if split == "both":
        return 0.5 * (record["eval/test_score"] + record["eval/ood_score"])
    return record[f"eval/{split}_score"]


def trial_config(base: ExperimentConfig, params: dict[str, Any], seed: int) -> ExperimentConfig:
    cfg = apply_overrides(copy.deepcopy(base), {**params, "train.seed": seed})
    return cfg.validate()


def run_trial(
    base: ExperimentConfig,
    params: dict[str, Any],
    seeds: list[int],
    trial_dir: str | Path,
    *,
    split: str = "ood",
    report: Callable[[float, int], bool] | None = None,
) -> TrialResult | None:
    """Train every seed; ``report(seed_mean_score, epoch)`` is called after each evaluation and
    returns True to prune (then None is returned). Seeds with a checkpoint are resumed."""
    if split not in OBJECTIVE_SPLITS:
        raise ValueError(f"objective split {split!r}: expected one of {list(OBJECTIVE_SPLITS)}")
    trial_dir = Path(trial_dir)
    runs = []
    for seed in seeds:
        run_dir = trial_dir / f"seed_{seed}"
        resume = (run_dir / "checkpoints" / "last.pt").exists()
        # a seed killed before its first checkpoint has nothing to continue: it starts over
        cfg = None if resume else trial_config(base, params, seed)
        runs.append(TrainingRun(cfg, run_dir, resume=resume, restart=not resume))
    try:
        while not all(r.done for r in runs):
            records = [r.step() for r in runs if not r.done]
            if report is not None and records and "eval/test_score" in records[-1]:
                evals = [_last_eval(r) for r in runs]
                if all(e is not None for e in evals):
                    epoch = max(r.exp.epoch for r in runs)
                    if report(float(np.mean([split_score(e, split) for e in evals])), epoch):
                        return None
    finally:
        for r in runs:
            r.close()
    per_seed, wall = [], 0.0
    for seed, r in zip(seeds, runs, strict=True):
        summary = r.finish().summary
        scores = [split_score(m, split) for m in r.metrics if "eval/test_score" in m]
        st = stability(scores)
        per_seed.append({"seed": seed, "run_dir": str(r.run_dir), **st, "final": scores[-1], "scores": scores})
        wall += summary["wall_clock_s"]
    return TrialResult(
        objective=float(np.mean([s["last_window"] for s in per_seed])),
        peak=float(np.mean([s["peak"] for s in per_seed])),
        per_seed=per_seed,
        wall_clock_s=wall,
    )


def _last_eval(run: TrainingRun) -> dict | None:
    for m in reversed(run.metrics):
        if "eval/test_score" in m:
            return m
    return None
