"""Runs a training method in a run directory, an epoch at a time.

The run directory gets config.yaml, metrics.jsonl (one record per epoch, with its cumulative
wall clock), TensorBoard events, checkpoints/last.pt (atomic, everything needed to continue
bit for bit on CPU) and, at the end, summary.json / summary.md. Any ``Experiment`` runs here:
STABLE (and its TIGR-style and oracle variants) and PEARL.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import torch
import yaml

from stable_metarl.algorithms.checkpoint import load_checkpoint, save_checkpoint
from stable_metarl.algorithms.experiment import Experiment
from stable_metarl.algorithms.pearl import PearlExperiment
from stable_metarl.algorithms.run_dir import (
    RESUMABLE_KEYS,
    RunDirError,
    RunLock,
    clear_run,
    holds_a_run,
    prepare_run_dir,
    remove_temporaries,
)
from stable_metarl.algorithms.stable import StableExperiment
from stable_metarl.config import ConfigError, ExperimentConfig, apply_overrides, flatten, load_run_config
from stable_metarl.eval.metrics import stability, time_to_threshold
from stable_metarl.sac.trainer import NonFiniteLossError
from stable_metarl.utils.io import atomic_write_text, read_metrics, strict_dumps


class TrainingDiverged(RuntimeError):
    """A loss or the state became NaN/inf; the last good checkpoint, if any, is kept."""


@dataclass
class TrainResult:
    run_dir: Path
    summary: dict


def _read_metrics(path: Path, upto_epoch: int) -> list[dict]:
    if not path.exists():
        return []
    rows = read_metrics(path)
    return [r for r in rows if r["epoch"] <= upto_epoch]


def summarize(cfg: ExperimentConfig, metrics: list[dict], wall_s: float) -> dict:
    evals = [m for m in metrics if "eval/test_score" in m]
    summary = {"epochs": metrics[-1]["epoch"] if metrics else 0, "wall_clock_s": wall_s}
    if metrics:
        summary["env_steps"] = metrics[-1]["env_steps"]
    for split in ("test", "ood"):
        scores = [m[f"eval/{split}_score"] for m in evals]
        if scores:
            st = stability(scores)
            summary[split] = {"final_score": scores[-1], **st, "scores": scores}
            summary[split]["returns"] = [m[f"eval/{split}_return"] for m in evals if f"eval/{split}_return" in m]
        protocol = [m[f"eval/{split}_protocol_score"] for m in evals if f"eval/{split}_protocol_score" in m]
        if protocol:  # PEARL's own protocol (exploration episodes first), reported beside zero-shot
            summary[f"{split}_protocol"] = {"final_score": protocol[-1], **stability(protocol), "scores": protocol}
            key = f"eval/{split}_protocol_return"
            summary[f"{split}_protocol"]["returns"] = [m[key] for m in evals if key in m]
    summary["eval_epochs"] = [m["epoch"] for m in evals]
    summary["eval_env_steps"] = [m["env_steps"] for m in evals]
    # runs logged before records kept their wall clock have none
    walls = [m["wall_clock_s"] for m in evals] if all("wall_clock_s" in m for m in evals) else None
    summary["eval_wall_clock_s"] = walls
    for split in ("test", "ood"):
        if split in summary:
            summary[split]["time_to_threshold"] = time_to_threshold(
                summary[split]["scores"], summary["eval_env_steps"], walls
            )
    summary["group"] = cfg.env.group
    summary["algorithm"] = cfg.train.algorithm
    summary["env"] = cfg.env.name
    summary["seed"] = cfg.train.seed
    return summary


def _summary_markdown(summary: dict) -> str:
    algo = summary.get("algorithm", "stable")
    lines = [f"# Run summary — {summary['env']} ({algo}, group: {summary['group']}, seed {summary['seed']})", ""]
    steps, wall = summary.get("env_steps", 0), summary["wall_clock_s"]
    lines.append(f"- epochs: {summary['epochs']}, env steps: {steps}, wall clock: {wall:.0f} s")
    for split in ("test", "ood", "test_protocol", "ood_protocol"):
        if split in summary:
            s = summary[split]
            lines.append(
                f"- {split}: final normalised score {s['final_score']:.3f}, peak {s['peak']:.3f}, "
                f"last-20% mean {s['last_window']:.3f}, stability {s['stability']:.3f}"
            )
    for split in ("test", "ood"):
        for thr, hit in summary.get(split, {}).get("time_to_threshold", {}).items():
            when = "never" if hit["env_steps"] is None else f"{hit['env_steps']} env steps"
            if hit.get("wall_clock_s") is not None:
                when += f", {hit['wall_clock_s']:.0f} s"
            lines.append(f"- {split} score >= {thr} first at: {when}")
    return "\n".join(lines) + "\n"


class TrainingRun:
    """One run directory being trained, an epoch at a time (``train`` loops it; sweeps step
    several seeds in lockstep so that they can report and be pruned together).

    The run directory holds config.yaml, metrics.jsonl, TensorBoard events, checkpoints/last.pt
    and, after ``finish``, summary.json and summary.md. With ``resume`` the run continues from
    its checkpoint and the metrics written after it are dropped.
    """

    def __init__(
        self,
        cfg: ExperimentConfig | None,
        run_dir: str | Path,
        *,
        resume: bool = False,
        restart: bool = False,
        resume_overrides: dict | None = None,
    ) -> None:
        self.run_dir = Path(run_dir)
        self.ckpt = self.run_dir / "checkpoints" / "last.pt"
        prepare_run_dir(self.run_dir)
        self.lock = RunLock(self.run_dir).acquire()
        try:
            self._open(cfg, resume=resume, restart=restart, resume_overrides=resume_overrides or {})
        except BaseException:
            self.lock.release()
            raise
        self.writer = _tensorboard(self.run_dir)
        self.start = time.perf_counter()

    def _open(self, cfg, *, resume: bool, restart: bool, resume_overrides: dict) -> None:
        remove_temporaries(self.run_dir)  # left by writes a kill interrupted
        self.resume_changes: dict = {}
        if resume:
            if not self.ckpt.exists():
                raise RunDirError(f"--resume: no checkpoint at {self.ckpt}; train without --resume to start the run")
            cfg, self.resume_changes = resumed_config(load_run_config(self.run_dir), resume_overrides)
        elif cfg is None:
            raise ValueError("a new run needs a config")
        elif holds_a_run(self.run_dir):
            if not restart:
                raise RunDirError(
                    f"{self.run_dir} already holds a run: continue it with --resume, or start it over with --restart"
                )
            clear_run(self.run_dir)
        self.cfg = cfg
        self.exp = make_experiment(cfg)
        self.metrics_path = self.run_dir / "metrics.jsonl"
        self.metrics: list[dict] = []
        self.wall_before = 0.0
        self.saved_epoch: int | None = None  # the epoch of the checkpoint on disk
        if resume:
            state = load_checkpoint(self.ckpt)
            self.exp.load_state_dict(state)
            self.saved_epoch = self.exp.epoch
            self.wall_before = float(state.get("wall_clock_s", 0.0))
            self.metrics = _read_metrics(self.metrics_path, self.exp.epoch)  # drop epochs after the checkpoint
            atomic_write_text(self.metrics_path, "".join(strict_dumps(m) + "\n" for m in self.metrics))
            if self.resume_changes:
                atomic_write_text(self.run_dir / "config.yaml", yaml.safe_dump(cfg.to_dict(), sort_keys=False))
        else:
            atomic_write_text(self.run_dir / "config.yaml", yaml.safe_dump(cfg.to_dict(), sort_keys=False))
            atomic_write_text(self.metrics_path, "")

    def _last_good(self) -> str:
        if self.saved_epoch is None:
            return "no checkpoint was written yet"
        return f"the last good checkpoint (epoch {self.saved_epoch}) is kept at {self.ckpt}"

    @property
    def done(self) -> bool:
        return self.exp.epoch >= self.cfg.train.epochs

    def step(self) -> dict:
        """Train one epoch, log it, checkpoint it; raises TrainingDiverged on a non-finite loss."""
        exp = self.exp
        try:
            record = exp.run_epoch()
        except NonFiniteLossError as err:
            raise TrainingDiverged(f"training diverged: {err} in epoch {exp.epoch + 1}; {self._last_good()}") from err
        # cumulative, resumed runs included: what time-to-threshold reads
        record["wall_clock_s"] = self.wall_before + time.perf_counter() - self.start
        self.metrics.append(record)
        with self.metrics_path.open("a") as f:
            f.write(strict_dumps(record) + "\n")
        if self.writer is not None:
            for k, v in record.items():
                if isinstance(v, float | int) and k != "epoch":
                    self.writer.add_scalar(k, v, record["epoch"])
        if exp.epoch % self.cfg.train.checkpoint_interval == 0 or self.done:
            state = exp.state_dict()
            bad = nonfinite_entries(state)
            if bad:  # never overwrite a good checkpoint with broken weights
                raise TrainingDiverged(
                    f"training diverged: non-finite values in {len(bad)} tensors of the state after epoch "
                    f"{exp.epoch} (first: {bad[0]}); {self._last_good()}"
                )
            state["wall_clock_s"] = self.wall_before + time.perf_counter() - self.start
            save_checkpoint(self.ckpt, state)
            self.saved_epoch = exp.epoch
        return record

    def close(self) -> None:
        self.exp.close()
        if self.writer is not None:
            self.writer.close()
            self.writer = None
        self.lock.release()

    def finish(self) -> TrainResult:
        """Write summary.json / summary.md of the epochs run so far."""
        self.close()
        summary = summarize(self.cfg, self.metrics, self.wall_before + time.perf_counter() - self.start)
        atomic_write_text(self.run_dir / "summary.json", strict_dumps(summary, indent=2))
        atomic_write_text(self.run_dir / "summary.md", _summary_markdown(summary))
        return TrainResult(self.run_dir, summary)


def train(
    cfg: ExperimentConfig | None,
    run_dir: str | Path,
    *,
    resume: bool = False,
    restart: bool = False,
    resume_overrides: dict | None = None,
    progress: bool = True,
    stop_after_epochs: int | None = None,
    on_resume=None,
) -> TrainResult:
    """Train in ``run_dir``: a new run, ``resume`` the one there (with ``resume_overrides`` of
    RESUMABLE_KEYS), or ``restart`` it from scratch. ``stop_after_epochs`` ends early, as a kill would."""
    run = TrainingRun(cfg, run_dir, resume=resume, restart=restart, resume_overrides=resume_overrides)
    if on_resume is not None and run.resume_changes:
        on_resume(run.resume_changes)  # the CLI shows what --resume changed
    bar = _progress(run.cfg.train.epochs, run.exp.epoch, progress)
    try:
        while not run.done:
            if stop_after_epochs is not None and run.exp.epoch >= stop_after_epochs:
                break
            record = run.step()
            if bar is not None:
                bar.update(1)
                if "eval/test_score" in record:
                    bar.set_postfix(test=f"{record['eval/test_score']:.2f}", ood=f"{record['eval/ood_score']:.2f}")
    finally:
        if bar is not None:
            bar.close()
        run.close()
    return run.finish()


def resumed_config(cfg: ExperimentConfig, overrides: dict) -> tuple[ExperimentConfig, dict]:
    """The saved config with the overrides ``--resume`` allows; returns it and {key: (old, new)}."""
    refused = sorted(set(overrides) - set(RESUMABLE_KEYS))
    if refused:
        raise RunDirError(
            f"--resume: {refused[0]} cannot change in a continued run (it may change: {', '.join(RESUMABLE_KEYS)}); "
            "start a new run for other settings"
        )
    before = flatten(cfg.to_dict())
    cfg = apply_overrides(cfg, overrides).validate()
    after = flatten(cfg.to_dict())
    return cfg, {k: (before[k], after[k]) for k in overrides if before[k] != after[k]}


def nonfinite_entries(state, prefix: str = "") -> list[str]:
    """Names of the floating-point tensors in a (nested) state dict holding NaN or inf."""
    if isinstance(state, torch.Tensor):
        return [prefix] if state.is_floating_point() and not bool(torch.isfinite(state).all()) else []
    if isinstance(state, dict):
        return [n for k, v in state.items() for n in nonfinite_entries(v, f"{prefix}.{k}" if prefix else str(k))]
    if isinstance(state, list | tuple):
        return [n for i, v in enumerate(state) for n in nonfinite_entries(v, f"{prefix}[{i}]")]
    return []


def make_experiment(cfg: ExperimentConfig) -> Experiment:
    """The experiment for ``train.algorithm``: STABLE (TIGR-style with the trivial group) or PEARL."""
    return {"stable": StableExperiment, "pearl": PearlExperiment}[cfg.train.algorithm](cfg)


#: keys that change how a finished run is evaluated and nothing its checkpoint holds
EVALUATION_KEYS = ("train.eval_actions", "train.eval_latent_noise", "env.num_test_tasks", "env.num_ood_tasks")


def load_experiment(
    run_dir: str | Path, device: str | None = None, evaluation: dict[str, Any] | None = None
) -> Experiment:
    """A run directory's experiment at its checkpoint, on ``device``; by default on the device it
    trained on, or on the CPU where this machine lacks that device (evaluating a GPU run here).
    ``evaluation`` sets keys of ``EVALUATION_KEYS`` (the protocol, the number of evaluation
    tasks, drawn from the run's seed) for this evaluation only; the run directory is not written."""
    run_dir = Path(run_dir)
    cfg = load_run_config(run_dir)
    evaluation = dict(evaluation or {})
    unknown = sorted(set(evaluation) - set(EVALUATION_KEYS))
    if unknown:
        raise ConfigError(f"evaluation keys {unknown}: expected keys of {list(EVALUATION_KEYS)}")
    if evaluation:  # checked as the config keys they set
        cfg = apply_overrides(cfg, evaluation).validate(check_device=False)
    if device is None and not cfg.device_available():
        device = "cpu"
    if device is not None:
        cfg = apply_overrides(cfg, {"train.device": device})
    exp = make_experiment(cfg)
    exp.load_state_dict(load_checkpoint(run_dir / "checkpoints" / "last.pt"))
    return exp


def _tensorboard(run_dir: Path):
    try:
        from torch.utils.tensorboard import SummaryWriter
    except ImportError:  # TensorBoard is optional at run time
        return None
    return SummaryWriter(str(run_dir / "tb"))


def _progress(total: int, initial: int, enabled: bool):
    if not enabled:
        return None
    from tqdm import tqdm

    return tqdm(total=total, initial=initial, desc="epochs", unit="epoch")
