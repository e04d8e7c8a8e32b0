"""What every training method shares: the ``Experiment`` protocol the runner drives, and the set-up
and bookkeeping STABLE and PEARL have in common (seeding, env, task pools, replay, counters,
epoch records, checkpoints of the common parts)."""

from __future__ import annotations

import json
import time
from contextlib import contextmanager
from typing import Protocol

import numpy as np
import torch

from stable_metarl.config import ExperimentConfig
from stable_metarl.envs import make_env
from stable_metarl.replay import EpisodicReplay


class Experiment(Protocol):
    """A method's training state, advanced an epoch at a time by ``runner.TrainingRun``."""

    cfg: ExperimentConfig
    epoch: int
    env_steps: int
    sac_updates: int

    def run_epoch(self) -> dict: ...

    def evaluate(self) -> tuple[dict, dict]: ...

    def state_dict(self) -> dict: ...

    def load_state_dict(self, state: dict) -> None: ...


class EpochTimer:
    """Wall clock per stage of an epoch: ``with timer("sac_s"): ...``."""

    def __init__(self) -> None:
        self.times: dict[str, float] = {}

    @contextmanager
    def __call__(self, key: str):
        t0 = time.perf_counter()
        yield
        self.times[key] = time.perf_counter() - t0


class ExperimentBase:
    """The common set-up, in the order every method's random streams rely on: torch seeded,
    the env made, the agent built (``build_agent``), NumPy seeded, the task pools drawn, the
    collector's batched env and the replay."""

    def __init__(self, cfg: ExperimentConfig) -> None:
        cfg.validate()
        self.cfg = cfg
        tr = cfg.train
        if tr.threads:
            torch.set_num_threads(tr.threads)
        torch.manual_seed(tr.seed)
        self.env = make_env(cfg.env.name, **cfg.env.make_kwargs())
        self.agent = self.build_agent()
        self.rng = np.random.default_rng(tr.seed)
        self.train_tasks, self.eval_tasks = task_pools(cfg, self.env)
        self.collector_env = self.env.batched(tr.tasks_per_epoch)
        s = self.agent.spaces
        self.replay = EpisodicReplay(
            tr.buffer_episodes,
            self.collector_env.horizon,
            s.state.dim,
            s.action.dim,
            self.agent.encoding_dim,
            self.agent.noise_dim,
        )
        self.epoch = 0
        self.env_steps = 0
        self.sac_updates = 0

    def build_agent(self):
        raise NotImplementedError

    # ------------------------------------------------------------------ the epoch's bookkeeping
    def pick_tasks(self) -> np.ndarray:
        """Indices of this epoch's training tasks (without replacement when the pool is big enough)."""
        n, pool = self.cfg.train.tasks_per_epoch, len(self.train_tasks)
        return self.rng.choice(pool, size=n, replace=pool < n)

    @property
    def updating(self) -> bool:
        """Whether this epoch trains: the last warm-up epoch is the first that does."""
        return self.epoch + 1 >= self.cfg.train.initial_epochs

    def end_epoch(self, stats: dict, times: dict) -> dict:
        """Count the epoch; its metrics record (without an evaluation)."""
        self.epoch += 1
        return {"epoch": self.epoch, "env_steps": self.env_steps, "sac_updates": self.sac_updates, **stats, **times}

    @property
    def evaluation_due(self) -> bool:
        """After ``end_epoch``: every ``eval_interval`` epochs and after the last one."""
        tr = self.cfg.train
        return self.epoch % tr.eval_interval == 0 or self.epoch == tr.epochs

    def evaluation_record(self) -> dict:
        """``eval/<split>_<metric>`` for every scalar metric of ``self.evaluate()``, and its time."""
        t0 = time.perf_counter()
        results, _ = self.evaluate()
        record = {
            f"eval/{split}_{k}": v for split, r in results.items() for k, v in r.items() if isinstance(v, float | int)
        }
        record["eval_s"] = time.perf_counter() - t0
        return record

    def evaluate(self) -> tuple[dict, dict]:
        raise NotImplementedError

    # ------------------------------------------------------------------ checkpointing
    def extra_optimizers(self) -> dict:
        """The method's own optimisers, by checkpoint key (SAC's are common)."""
        return {}

    def state_dict(self) -> dict:
        """Everything to continue bit for bit: the agent's modules, the optimisers, the replay,
        the counters and all RNG states."""
        sac = self.agent.sac
        return {
            "agent": self.agent.state_dict(),
            "policy_opt": sac.policy_opt.state_dict(),
            "critic_opt": sac.critic_opt.state_dict(),
            "alpha_opt": sac.alpha_opt.state_dict(),
            "replay": self.replay.state_dict(),
            "counters": {"epoch": self.epoch, "env_steps": self.env_steps, "sac_updates": self.sac_updates},
            "torch_rng": torch.get_rng_state(),
            "numpy_rng": json.dumps(self.rng.bit_generator.state),  # big ints: stored as text
        } | {k: opt.state_dict() for k, opt in self.extra_optimizers().items()}

    def load_state_dict(self, state: dict) -> None:
        sac = self.agent.sac
        self.agent.load_state_dict(state["agent"])
        sac.policy_opt.load_state_dict(state["policy_opt"])
        sac.critic_opt.load_state_dict(state["critic_opt"])
        sac.alpha_opt.load_state_dict(state["alpha_opt"])
        self.replay.load_state_dict(state["replay"])
        c = state["counters"]
        self.epoch, self.env_steps, self.sac_updates = int(c["epoch"]), int(c["env_steps"]), int(c["sac_updates"])
        torch.set_rng_state(state["torch_rng"])
        self.rng.bit_generator.state = json.loads(state["numpy_rng"])
        for k, opt in self.extra_optimizers().items():
            opt.load_state_dict(state[k])


def task_pools(cfg: ExperimentConfig, env) -> tuple[list, dict[str, list]]:
    """The seed's fixed pool of training tasks and its test and OOD evaluation tasks."""
    seed, e = cfg.train.seed, cfg.env
    return env.sample_tasks(e.num_train_tasks, "train", seed), {
        "test": env.sample_tasks(e.num_test_tasks, "test", seed),
        "ood": env.sample_tasks(e.num_ood_tasks, "ood", seed),
    }
