"""STABLE training, end to end (SPEC §5). One epoch:

1. collect one episode in each of ``tasks_per_epoch`` train tasks, all stepped together;
2. ``recon_steps`` ELBO steps on windows from the episodic replay;
3. relabel: re-encode the buffer (CEMRL/STABLE), encode each SAC batch on the fly (TIGR; the
   same encodings, since the encoder is fixed during the SAC steps) or keep the collector's (ablation);
4. ``policy_steps`` SAC updates;
5. every ``eval_interval`` epochs, zero-shot deterministic evaluation on test and OOD tasks.

The run directory gets config.yaml, metrics.jsonl, TensorBoard events, checkpoints/last.pt
(atomic, everything needed to continue bit-for-bit on CPU) and summary.json / summary.md.
"""

from __future__ import annotations

import json
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch
import yaml

from stable_metarl.algorithms.agent import StableAgent
from stable_metarl.algorithms.checkpoint import load_checkpoint, load_loop_state, loop_state, save_checkpoint
from stable_metarl.algorithms.collector import rollout
from stable_metarl.config import ConfigError, ExperimentConfig, load_run_config
from stable_metarl.envs import make_env
from stable_metarl.envs.batched import BatchedToyEnv
from stable_metarl.envs.nonstationary import NonStationaryEnv
from stable_metarl.eval.evaluator import evaluate
from stable_metarl.eval.metrics import stability, time_to_threshold
from stable_metarl.replay import EpisodicReplay
from stable_metarl.sac.trainer import NonFiniteLossError
from stable_metarl.utils.io import atomic_write_text


class TrainingDiverged(RuntimeError):
    """A loss became NaN/inf; the last good checkpoint is kept."""


@dataclass
class TrainResult:
    run_dir: Path
    summary: dict


def check_config(cfg: ExperimentConfig) -> None:
    cfg.validate()
    if cfg.train.policy_input in ("belief", "grid") and cfg.train.symmetry_breaking == "latent_sample":
        raise ConfigError(
            f"train.symmetry_breaking='latent_sample' needs train.policy_input='sample' (got "
            f"{cfg.train.policy_input!r}): a {cfg.train.policy_input} encoding is deterministic, so an "
            "equivariant agent would stay at the symmetric fixed point; use 'stochastic_first_action'"
        )


class Experiment:
    """Everything mutable about a run; ``state_dict``/``load_state_dict`` round-trip it."""

    def __init__(self, cfg: ExperimentConfig) -> None:
        check_config(cfg)
        self.cfg = cfg
        tr = cfg.train
        if tr.threads:
            torch.set_num_threads(tr.threads)
        torch.manual_seed(tr.seed)
        self.env = make_env(cfg.env.name)
        if isinstance(self.env, NonStationaryEnv) and cfg.encoder.decode in ("episode", "trajectory"):
            raise ConfigError(
                f"encoder.decode={cfg.encoder.decode!r} assumes one task per episode, but env.name="
                f"{cfg.env.name!r} changes the task inside it: use 'segment', 'window' or 'last'"
            )
        if cfg.train.start_range > 0 and not isinstance(self.env.batched(1), BatchedToyEnv):
            raise ConfigError(
                f"train.start_range={cfg.train.start_range}: spread starts exist for the toy envs only, "
                f"not env.name={cfg.env.name!r}; use 0"
            )
        self.agent = StableAgent(cfg, self.env.symmetry)
        self.rng = np.random.default_rng(tr.seed)
        self.train_tasks, self.eval_tasks = task_pools(cfg, self.env)
        self.collector_env = self.env.batched(tr.tasks_per_epoch)
        obs_dim = self.agent.spaces.state.dim
        self.replay = EpisodicReplay(
            tr.buffer_episodes,
            self.collector_env.horizon,
            obs_dim,
            self.agent.spaces.action.dim,
            self.agent.task_rep.dim,
            self.agent.task_rep.noise_dim,
        )
        self.epoch = 0
        self.env_steps = 0
        self.sac_updates = 0

    # ------------------------------------------------------------------ one epoch
    def run_epoch(self) -> dict:
        tr = self.cfg.train
        times: dict[str, float] = {}
        t0 = time.perf_counter()
        pick = pick_tasks(self)
        tasks = [self.train_tasks[i] for i in pick]
        warmup = self.epoch < tr.initial_epochs and tr.warmup_actions == "persistent"
        start = None
        if tr.start_range > 0:
            start = self.rng.uniform(-tr.start_range, tr.start_range, (len(tasks), self.agent.spaces.state.dim))
        ro = rollout(
            self.agent,
            self.collector_env,
            tasks,
            deterministic=False,
            stochastic_first_action=False,
            persistent_actions=warmup,
            start_states=start,
        )
        self.replay.add(
            ro.obs, ro.act, ro.rew, ro.next_obs, torch.as_tensor(pick), ro.enc, ro.noise, segment=ro.task_index
        )
        self.env_steps += ro.rew.numel()
        times["collect_s"] = time.perf_counter() - t0
        stats: dict[str, float] = {"train/return": float(ro.returns.mean())}
        if self.epoch + 1 >= tr.initial_epochs:
            t0 = time.perf_counter()
            # an oracle acts on the true task: its encoder is never read, so it is not trained
            # (that was 42 % of a Toy1D oracle run's wall clock)
            frozen = tr.encoder_epochs and self.epoch >= tr.encoder_epochs
            train_encoder = not self.agent.encodings_fixed and not frozen
            steps = tr.recon_steps if train_encoder else 0
            if self.epoch + 1 == max(tr.initial_epochs, 1):  # the first update epoch: pretrain on the warm-up data
                steps += tr.initial_recon_steps
            for _ in range(steps):
                stats.update(self.agent.elbo_step(self.replay))
            times["elbo_s"] = time.perf_counter() - t0
            t0 = time.perf_counter()
            if tr.relabel == "buffer" and train_encoder:  # a frozen encoder's encodings stay valid
                self.agent.relabel_buffer(self.replay)
            times["relabel_s"] = time.perf_counter() - t0
            t0 = time.perf_counter()
            for _ in range(tr.policy_steps):
                stats.update(self.agent.sac.update(self.agent.sac_batch(self.replay)))
            self.sac_updates += tr.policy_steps
            times["sac_s"] = time.perf_counter() - t0
        return finish_epoch(self, stats, times)

    def evaluate(self):
        return evaluate(
            self.agent,
            self.env,
            self.eval_tasks,
            stochastic_first_action=self.cfg.train.symmetry_breaking == "stochastic_first_action",
        )

    # ------------------------------------------------------------------ checkpointing
    def state_dict(self) -> dict:
        return loop_state(self) | {"inference_opt": self.agent.inference_opt.state_dict()}

    def load_state_dict(self, state: dict) -> None:
        load_loop_state(self, state)
        self.agent.inference_opt.load_state_dict(state["inference_opt"])


def task_pools(cfg: ExperimentConfig, env) -> tuple[list, dict[str, list]]:
    """The seed's fixed pool of training tasks and its test and OOD evaluation tasks."""
    seed, e = cfg.train.seed, cfg.env
    return env.sample_tasks(e.num_train_tasks, "train", seed), {
        "test": env.sample_tasks(e.num_test_tasks, "test", seed),
        "ood": env.sample_tasks(e.num_ood_tasks, "ood", seed),
    }


def pick_tasks(exp) -> np.ndarray:
    """Indices of this epoch's training tasks (without replacement when the pool is big enough)."""
    n, pool = exp.cfg.train.tasks_per_epoch, len(exp.train_tasks)
    return exp.rng.choice(pool, size=n, replace=pool < n)


def finish_epoch(exp, stats: dict, times: dict) -> dict:
    """Count the epoch and return its metrics record, with an evaluation when one is due."""
    exp.epoch += 1
    record = {"epoch": exp.epoch, "env_steps": exp.env_steps, "sac_updates": exp.sac_updates, **stats, **times}
    tr = exp.cfg.train
    if exp.epoch % tr.eval_interval == 0 or exp.epoch == tr.epochs:
        record.update(evaluation_record(exp))
    return record


def evaluation_record(exp) -> dict:
    """``eval/<split>_<metric>`` for every scalar metric of ``exp.evaluate()``, and its time."""
    t0 = time.perf_counter()
    results, _ = exp.evaluate()
    record = {
        f"eval/{split}_{k}": v for split, r in results.items() for k, v in r.items() if isinstance(v, float | int)
    }
    record["eval_s"] = time.perf_counter() - t0
    return record


def _read_metrics(path: Path, upto_epoch: int) -> list[dict]:
    if not path.exists():
        return []
    rows = [json.loads(line) for line in path.read_text().splitlines() if line.strip()]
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

    def __init__(self, cfg: ExperimentConfig | None, run_dir: str | Path, *, resume: bool = False) -> None:
        self.run_dir = Path(run_dir)
        self.ckpt = self.run_dir / "checkpoints" / "last.pt"
        if resume:
            if not self.ckpt.exists():
                raise FileNotFoundError(f"--resume: no checkpoint at {self.ckpt}")
            cfg = load_run_config(self.run_dir)
        assert cfg is not None, "a new run needs a config"
        self.cfg = cfg
        self.exp = make_experiment(cfg)
        self.run_dir.mkdir(parents=True, exist_ok=True)
        self.metrics_path = self.run_dir / "metrics.jsonl"
        self.metrics: list[dict] = []
        self.wall_before = 0.0
        if resume:
            state = load_checkpoint(self.ckpt)
            self.exp.load_state_dict(state)
            self.wall_before = float(state.get("wall_clock_s", 0.0))
            self.metrics = _read_metrics(self.metrics_path, self.exp.epoch)  # drop epochs after the checkpoint
            atomic_write_text(self.metrics_path, "".join(json.dumps(m) + "\n" for m in self.metrics))
        else:
            atomic_write_text(self.run_dir / "config.yaml", yaml.safe_dump(cfg.to_dict(), sort_keys=False))
            atomic_write_text(self.metrics_path, "")
        self.writer = _tensorboard(self.run_dir)
        self.start = time.perf_counter()

    @property
    def done(self) -> bool:
        return self.exp.epoch >= self.cfg.train.epochs

    def step(self) -> dict:
        """Train one epoch, log it, checkpoint it; raises TrainingDiverged on a non-finite loss."""
        exp = self.exp
        try:
            record = exp.run_epoch()
        except NonFiniteLossError as err:
            raise TrainingDiverged(
                f"training diverged: {err} in epoch {exp.epoch + 1}; the last good checkpoint "
                f"(epoch {exp.epoch}) is kept at {self.ckpt}"
            ) from err
        # cumulative, resumed runs included: what time-to-threshold reads
        record["wall_clock_s"] = self.wall_before + time.perf_counter() - self.start
        self.metrics.append(record)
        with self.metrics_path.open("a") as f:
            f.write(json.dumps(record) + "\n")
        if self.writer is not None:
            for k, v in record.items():
                if isinstance(v, float | int) and k != "epoch":
                    self.writer.add_scalar(k, v, record["epoch"])
        if exp.epoch % self.cfg.train.checkpoint_interval == 0 or self.done:
            state = exp.state_dict()
            state["wall_clock_s"] = self.wall_before + time.perf_counter() - self.start
            save_checkpoint(self.ckpt, state)
        return record

    def close(self) -> None:
        if self.writer is not None:
            self.writer.close()
            self.writer = None

    def finish(self) -> TrainResult:
        """Write summary.json / summary.md of the epochs run so far."""
        self.close()
        summary = summarize(self.cfg, self.metrics, self.wall_before + time.perf_counter() - self.start)
        atomic_write_text(self.run_dir / "summary.json", json.dumps(summary, indent=2))
        atomic_write_text(self.run_dir / "summary.md", _summary_markdown(summary))
        return TrainResult(self.run_dir, summary)


def train(
    cfg: ExperimentConfig | None,
    run_dir: str | Path,
    *,
    resume: bool = False,
    progress: bool = True,
    stop_after_epochs: int | None = None,
) -> TrainResult:
    """Train (or continue with ``resume``) in ``run_dir``. ``stop_after_epochs`` ends early, as a kill would."""
    run = TrainingRun(cfg, run_dir, resume=resume)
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


def make_experiment(cfg: ExperimentConfig):
    """The experiment for ``train.algorithm``: STABLE (TIGR-style with the trivial group) or PEARL."""
    if cfg.train.algorithm == "pearl":
        from stable_metarl.algorithms.pearl import PearlExperiment

        return PearlExperiment(cfg)
    return Experiment(cfg)


def load_experiment(run_dir: str | Path) -> Experiment:
    run_dir = Path(run_dir)
    exp = make_experiment(load_run_config(run_dir))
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
