"""Optuna sweeps: grid, random or TPE search, resumable, on a journal file or any SQLAlchemy URL.

Layout of a sweep directory::

    SWEEP_DIR/study.journal        default storage (no server; safe for parallel local workers)
    SWEEP_DIR/trials/trial_NNNN/   one directory per trial, with one train run per seed
    SWEEP_DIR/sweep.json           summary: every trial, the best, parameter importances
    SWEEP_DIR/trials.md            the same as a table
    SWEEP_DIR/best_preset.yaml     the best config, ready for ``stable-metarl train --preset``

Rerunning the same command resumes: finished trials are kept, and a trial whose worker died
(same host, process gone) is marked failed and retried with the same parameters in the same
trial directory, so its seeds continue from their checkpoints. RDB storages also get Optuna's
heartbeat, which does the same for workers on other machines.
"""

from __future__ import annotations

import copy
import math
import multiprocessing as mp
import os
import socket
import zlib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import yaml

from stable_metarl.algorithms.runner import TrainingDiverged
from stable_metarl.config import ConfigError, ExperimentConfig, apply_overrides
from stable_metarl.sweep.space import Param, base_values, suggest
from stable_metarl.sweep.trial import OBJECTIVE_SPLITS, run_trial
from stable_metarl.utils.io import atomic_write_text, strict_dumps

SAMPLERS = ("grid", "random", "tpe")
PRUNERS = ("median", "wilcoxon", "none")


@dataclass
class SweepSpec:
    base: ExperimentConfig
    params: list[Param]
    sweep_dir: Path
    sampler: str = "tpe"
    trials: int = 16
    seeds: list[int] = field(default_factory=lambda: [0, 1])
    storage: str | None = None
    workers: int = 1
    study_name: str = "stable-metarl"
    split: str = "ood"
    pruner: str = "median"
    sampler_seed: int = 0
    #: run the base config's own values as the first trial, so the sweep's best is measured
    #: against the config it is meant to improve (random/TPE; a grid lists its points itself)
    baseline: bool = True

    def check(self) -> None:
        if self.sampler not in SAMPLERS:
            raise ConfigError(f"--sampler={self.sampler!r}: expected one of {list(SAMPLERS)}")
        if self.pruner not in PRUNERS:
            raise ConfigError(f"--pruner={self.pruner!r}: expected one of {list(PRUNERS)}")
        if self.split not in OBJECTIVE_SPLITS:
            raise ConfigError(f"--objective={self.split!r}: expected one of {list(OBJECTIVE_SPLITS)}")
        if self.trials < 1 or self.workers < 1 or not self.seeds:
            raise ConfigError("--trials, --workers and --seeds must be at least 1")


# ---------------------------------------------------------------------------- storage and study
def make_storage(spec: SweepSpec):
    import optuna

    if spec.storage is None or spec.storage.startswith("journal:"):
        from optuna.storages.journal import JournalFileBackend

        path = spec.storage[len("journal:") :] if spec.storage else str(spec.sweep_dir / "study.journal")
        Path(path).parent.mkdir(parents=True, exist_ok=True)
        return optuna.storages.JournalStorage(JournalFileBackend(path))
    import inspect

    # Optuna >= 4.9 renamed the stale-trial hook
    hook = (
        "heartbeat_stale_trial_callback"
        if "heartbeat_stale_trial_callback" in inspect.signature(optuna.storages.RDBStorage).parameters
        else "failed_trial_callback"
    )
    from sqlalchemy.engine import make_url

    try:
        make_url(spec.storage)
    except Exception:
        raise ConfigError(
            f"--storage {spec.storage!r}: not a database URL (expected e.g. postgresql+psycopg://user@host/db, "
            "sqlite:///FILE or journal:PATH)"
        ) from None
    retry = optuna.storages.RetryFailedTrialCallback(max_retry=2)
    try:
        return optuna.storages.RDBStorage(spec.storage, heartbeat_interval=30, grace_period=120, **{hook: retry})
    except Exception as err:  # unknown driver, unreachable server, bad credentials
        first = (str(err).strip().splitlines() or [""])[0][:200]
        raise ConfigError(f"--storage {spec.storage!r}: cannot open it ({type(err).__name__}: {first})") from None


def make_sampler(spec: SweepSpec, n_existing: int, worker: int = 0):
    import optuna

    if spec.sampler == "grid":
        return optuna.samplers.GridSampler({p.key: p.grid_values() for p in spec.params}, seed=spec.sampler_seed)
    # offset by the trials already stored so a resumed sweep does not re-propose the same points,
    # and by the worker, or parallel workers opening the study together draw identical trials
    seed = spec.sampler_seed + n_existing + 7919 * worker
    if spec.storage is not None and not spec.storage.startswith("journal:"):  # workers on other hosts too
        seed += zlib.crc32(socket.gethostname().encode()) % 100_003
    if spec.sampler == "random":
        return optuna.samplers.RandomSampler(seed=seed)
    return optuna.samplers.TPESampler(seed=seed, n_startup_trials=max(4, spec.trials // 4))


def make_pruner(spec: SweepSpec):
    import optuna

    if spec.pruner == "none":
        return optuna.pruners.NopPruner()
    # Toy1D scores sit near 0 for the first third of a run whatever the parameters, so pruning on
    # early evaluations would be a coin toss: only judge trials past 60 % of their epochs.
    warmup = int(0.6 * spec.base.train.epochs)
    if spec.pruner == "wilcoxon":
        import warnings

        # a paired signed-rank test of this trial's evaluations against the best trial's at the
        # same epochs: prunes a trial that is consistently worse, not one that is merely below
        # the median at one epoch. Its startup counts reported evaluations, not epochs.
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", optuna.exceptions.ExperimentalWarning)
            evaluations = max(2, warmup // max(1, spec.base.train.eval_interval))
            return optuna.pruners.WilcoxonPruner(p_threshold=0.1, n_startup_steps=evaluations)
    return optuna.pruners.MedianPruner(n_startup_trials=4, n_warmup_steps=warmup)


def open_study(spec: SweepSpec, storage=None, worker: int = 0):
    import optuna

    storage = storage if storage is not None else make_storage(spec)
    study = optuna.create_study(study_name=spec.study_name, storage=storage, direction="maximize", load_if_exists=True)
    n = len(study.get_trials(deepcopy=False))
    study.sampler, study.pruner = make_sampler(spec, n, worker), make_pruner(spec)
    study.set_user_attr("params", [p.key for p in spec.params])
    return study


# ---------------------------------------------------------------------------- bookkeeping
def _root_number(trial) -> int:
    """The trial number whose directory this trial uses (a retry continues its original)."""
    from optuna.trial import FrozenTrial

    frozen = trial if isinstance(trial, FrozenTrial) else trial.study.get_trials(deepcopy=False)[trial.number]
    if "retry_of" in frozen.user_attrs:
        return int(frozen.user_attrs["retry_of"])
    retried = _heartbeat_retries(frozen)
    return int(retried[0]) if retried else frozen.number


def _heartbeat_retries(frozen) -> list[int]:
    """Trials this one retries after Optuna's heartbeat failed them (RDB storages)."""
    import warnings

    import optuna

    with warnings.catch_warnings():
        warnings.simplefilter("ignore", optuna.exceptions.ExperimentalWarning)
        return list(optuna.storages.RetryFailedTrialCallback.retry_history(frozen))


def _process_alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def recover_interrupted(study) -> list[int]:
    """Fail RUNNING trials whose worker process on this host is gone, and enqueue retries."""
    from optuna.trial import TrialState

    host = socket.gethostname()
    retried = []
    for t in study.get_trials(deepcopy=False, states=(TrialState.RUNNING,)):
        if t.user_attrs.get("host") != host or _process_alive(int(t.user_attrs.get("pid", -1))):
            continue
        study.tell(t.number, state=TrialState.FAIL)
        attrs = {"retry_of": _root_number(t), "retried_from": t.number}
        if t.user_attrs.get("baseline"):
            attrs["baseline"] = True
        study.enqueue_trial(t.params, user_attrs=attrs, skip_if_exists=False)
        retried.append(t.number)
    return retried


def enqueue_baseline(spec: SweepSpec, study) -> None:
    """On a new study, queue the base config's values as trial 0 (if they lie in the space)."""
    if not spec.baseline or spec.sampler == "grid" or study.get_trials(deepcopy=False):
        return
    values = base_values(spec.params, spec.base)
    if values is not None:
        study.enqueue_trial(values, user_attrs={"baseline": True})


def _finished(study) -> int:
    from optuna.trial import TrialState

    done = 0
    for t in study.get_trials(deepcopy=False):
        if t.state in (TrialState.COMPLETE, TrialState.PRUNED):
            done += 1
        elif t.state == TrialState.FAIL and "diverged" in t.user_attrs:
            done += 1
    return done


def _pending_retries(study) -> int:
    from optuna.trial import TrialState

    return len(study.get_trials(deepcopy=False, states=(TrialState.WAITING,)))


# ---------------------------------------------------------------------------- objective and workers
def make_objective(spec: SweepSpec):
    import optuna

    def objective(trial: optuna.Trial) -> float:
        trial.set_user_attr("host", socket.gethostname())
        trial.set_user_attr("pid", os.getpid())
        params = suggest(trial, spec.params)
        trial_dir = spec.sweep_dir / "trials" / f"trial_{_root_number(trial):04d}"
        trial.set_user_attr("trial_dir", str(trial_dir))

        def report(score: float, epoch: int) -> bool:
            trial.report(score, epoch)
            return trial.should_prune()

        try:
            result = run_trial(spec.base, params, spec.seeds, trial_dir, split=spec.split, report=report)
        except TrainingDiverged as err:
            trial.set_user_attr("diverged", str(err))
            raise
        if result is None:
            raise optuna.TrialPruned()
        trial.set_user_attr("peak", result.peak)
        trial.set_user_attr("wall_clock_s", result.wall_clock_s)
        trial.set_user_attr(
            "per_seed",
            [{k: s[k] for k in ("seed", "final", "peak", "last_window", "stability")} for s in result.per_seed],
        )
        return result.objective

    return objective


def _worker(spec: SweepSpec, n_trials: int, threads: int, index: int = 0) -> None:
    import optuna
    import torch

    optuna.logging.set_verbosity(optuna.logging.WARNING)
    torch.set_num_threads(threads)
    spec = copy.deepcopy(spec)
    spec.base.train.threads = threads
    study = open_study(spec, worker=index)
    study.optimize(make_objective(spec), n_trials=n_trials, catch=(TrainingDiverged,), gc_after_trial=True)


def run_sweep(spec: SweepSpec) -> dict:
    """Run (or resume) the sweep until ``spec.trials`` trials have finished; write its results."""
    import optuna

    optuna.logging.set_verbosity(optuna.logging.WARNING)
    spec.check()
    spec.sweep_dir.mkdir(parents=True, exist_ok=True)
    study = open_study(spec)
    enqueue_baseline(spec, study)
    recover_interrupted(study)
    remaining = spec.trials - _finished(study)
    if spec.sampler == "grid":
        grid_size = math.prod(len(p.grid_values()) for p in spec.params)
        remaining = min(remaining, grid_size - _finished(study))
    if remaining > 0:
        workers = min(spec.workers, remaining)
        threads = max(1, (os.cpu_count() or 1) // workers)
        shares = [remaining // workers + (i < remaining % workers) for i in range(workers)]
        if workers == 1:
            _worker(spec, shares[0], threads)
        else:
            ctx = mp.get_context("spawn")
            procs = [ctx.Process(target=_worker, args=(spec, n, threads, k)) for k, n in enumerate(shares)]
            for p in procs:
                p.start()
            for p in procs:
                p.join()
            bad = [p.exitcode for p in procs if p.exitcode != 0]
            if bad:
                raise RuntimeError(f"{len(bad)} sweep worker(s) exited with codes {bad}; rerun to resume")
    return write_results(spec, open_study(spec))


# ---------------------------------------------------------------------------- results
def write_results(spec: SweepSpec, study) -> dict:
    import optuna
    from optuna.trial import TrialState

    trials = study.get_trials(deepcopy=False)
    interrupted = {int(t.user_attrs["retried_from"]) for t in trials if "retried_from" in t.user_attrs}
    interrupted |= {int(n) for t in trials for n in _heartbeat_retries(t)}
    rows = []
    for t in trials:
        rows.append(
            {
                "number": t.number,
                "state": t.state.name,
                "objective": t.value,
                "peak": t.user_attrs.get("peak"),
                "params": t.params,
                "trial_dir": t.user_attrs.get("trial_dir"),
                "retry_of": t.user_attrs.get("retry_of"),
                "baseline": bool(t.user_attrs.get("baseline", False)),
                "duplicate_of": t.user_attrs.get("duplicate_of"),
                "interrupted": t.number in interrupted,
                "diverged": t.user_attrs.get("diverged"),
                "per_seed": t.user_attrs.get("per_seed"),
                "wall_clock_s": t.user_attrs.get("wall_clock_s"),
            }
        )
    complete = [t for t in study.get_trials(deepcopy=False, states=(TrialState.COMPLETE,))]
    summary: dict[str, Any] = {
        "study": spec.study_name,
        "sampler": spec.sampler,
        "objective": f"mean over seeds of the last-20%-of-evaluations {spec.split} score",
        "seeds": spec.seeds,
        "params": [p.key for p in spec.params],
        "counts": {s.name: sum(r["state"] == s.name for r in rows) for s in TrialState},
        "trials": rows,
    }
    if complete:
        best = study.best_trial
        summary["best"] = {
            "number": best.number,
            "objective": best.value,
            "peak": best.user_attrs.get("peak"),
            "params": best.params,
        }
        cfg = copy.deepcopy(spec.base)
        cfg = apply_overrides(cfg, best.params)
        cfg.train.threads = 0
        header = f"# Best config of sweep {spec.study_name!r} (trial {best.number}, objective {best.value:.4f}).\n"
        atomic_write_text(spec.sweep_dir / "best_preset.yaml", header + yaml.safe_dump(cfg.to_dict(), sort_keys=False))
        summary["best_preset"] = str(spec.sweep_dir / "best_preset.yaml")
    base_rows = [r for r in rows if r["baseline"] and r["state"] == "COMPLETE"]
    if base_rows:
        summary["baseline"] = {"number": base_rows[0]["number"], "objective": base_rows[0]["objective"]}
    if len(complete) >= 2 and len(spec.params) >= 1:
        try:
            summary["importances"] = {k: float(v) for k, v in optuna.importance.get_param_importances(study).items()}
        except (RuntimeError, ValueError) as err:  # e.g. all objectives equal
            summary["importances_error"] = str(err)
    atomic_write_text(spec.sweep_dir / "sweep.json", strict_dumps(summary, indent=2, default=str))
    atomic_write_text(spec.sweep_dir / "trials.md", trials_markdown(summary))
    return summary


def trials_markdown(summary: dict) -> str:
    keys = summary["params"]
    lines = [
        f"# Sweep {summary['study']} ({summary['sampler']}) — objective: {summary['objective']}",
        "",
        "| trial | state | objective | peak | " + " | ".join(keys) + " |",
        "|---|---|---|---|" + "---|" * len(keys),
    ]
    for r in summary["trials"]:
        obj = "" if r["objective"] is None else f"{r['objective']:.3f}"
        peak = "" if r["peak"] is None else f"{r['peak']:.3f}"
        vals = [_fmt(r["params"].get(k)) for k in keys]
        state = (
            r["state"]
            + (" (interrupted, retried)" if r["interrupted"] else "")
            + (" (diverged)" if r["diverged"] else "")
            + (" (base config)" if r.get("baseline") else "")
            + (f" (duplicate of trial {r['duplicate_of']}, not run)" if r.get("duplicate_of") is not None else "")
        )
        lines.append(f"| {r['number']} | {state} | {obj} | {peak} | " + " | ".join(vals) + " |")
    if "best" in summary:
        lines += ["", f"Best: trial {summary['best']['number']}, objective {summary['best']['objective']:.3f}."]
    if "baseline" in summary:
        b = summary["baseline"]
        lines += ["", f"Base config (the preset's own values): trial {b['number']}, objective {b['objective']:.3f}."]
    if "importances" in summary:
        lines += [
            "",
            "Parameter importances (Optuna PED-ANOVA): "
            + ", ".join(f"{k} {v:.2f}" for k, v in summary["importances"].items()),
        ]
    return "\n".join(lines) + "\n"


def _fmt(v) -> str:
    if isinstance(v, float):
        return f"{v:.4g}"
    return "" if v is None else str(v)
