"""What every training method shares: the ``Experiment`` protocol the runner drives, and the set-up
and bookkeeping STABLE and PEARL have in common (seeding, env, task pools, replay, counters,
epoch records, checkpoints of the common parts)."""

from __future__ import annotations

import contextlib
import functools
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

    def close(self) -> None: ...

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


def device_scope(device: torch.device):
    """Tensors made without a device go to ``device``. On the CPU nothing is entered: torch's
    device mode intercepts every op, which would cost the dispatch-bound CPU loop its speed."""
    return contextlib.nullcontext() if device.type == "cpu" else torch.device(device)


def on_device(method):
    """Run an experiment's method with its device as the default for new tensors."""

    @functools.wraps(method)
    def wrapper(self, *args, **kwargs):
        with device_scope(self.device):
            return method(self, *args, **kwargs)

    return wrapper


class ExperimentBase:
    """The common set-up, in the order every method's random streams rely on: torch seeded,
    the env made, the agent built (``build_agent``), NumPy seeded, the task pools drawn, the
    collector's batched env and the replay. Everything torch holds lives on ``train.device``;
    the envs step NumPy arrays on the CPU."""

    def __init__(self, cfg: ExperimentConfig) -> None:
        cfg.validate()
        self.device = torch.device(cfg.train.device)
        with device_scope(self.device):
            self._build(cfg)

    def _build(self, cfg: ExperimentConfig) -> None:
        self.cfg = cfg
        tr = cfg.train
        threads = tr.threads or (1 if tr.parallel_inference else 0)  # the worker takes the other core
        if threads:
            torch.set_num_threads(threads)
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

    def close(self) -> None:
        """Release what the experiment holds beyond its state (a worker process)."""

    # ------------------------------------------------------------------ checkpointing
    def extra_optimizers(self) -> dict:
        """The method's own optimisers, by checkpoint key (SAC's are common)."""
        return {}

    def state_dict(self) -> dict:
        """Everything to continue bit for bit: the agent's modules, the optimisers, the replay,
        the counters and all RNG states."""
        return (
            {"agent": self.agent.state_dict()}
            | {k: opt.state_dict() for k, opt in self.optimizers().items()}
            | {
                "replay": self.replay.state_dict(),
                "counters": {"epoch": self.epoch, "env_steps": self.env_steps, "sac_updates": self.sac_updates},
                "torch_rng": torch.get_rng_state(),
                "numpy_rng": json.dumps(self.rng.bit_generator.state),  # big ints: stored as text
            }
            | ({"cuda_rng": torch.cuda.get_rng_state(self.device)} if self.device.type == "cuda" else {})
        )

    @on_device
    def load_state_dict(self, state: dict) -> None:
        """Continue from ``state``, which may come from another device (tensors are copied in)."""
        self.agent.load_state_dict(state["agent"])
        for k, opt in self.optimizers().items():
            opt.load_state_dict(state[k])
        self.replay.load_state_dict(state["replay"])
        c = state["counters"]
        self.epoch, self.env_steps, self.sac_updates = int(c["epoch"]), int(c["env_steps"]), int(c["sac_updates"])
        torch.set_rng_state(state["torch_rng"])
        self.rng.bit_generator.state = json.loads(state["numpy_rng"])
        if self.device.type == "cuda" and "cuda_rng" in state:  # a CPU checkpoint has none
            torch.cuda.set_rng_state(state["cuda_rng"], self.device)

    def optimizers(self) -> dict[str, torch.optim.Optimizer]:
        """Every optimiser of the experiment, by checkpoint key: SAC's and the method's own."""
        sac = self.agent.sac
        common = {"policy_opt": sac.policy_opt, "critic_opt": sac.critic_opt, "alpha_opt": sac.alpha_opt}
        return common | self.extra_optimizers()

    def tensors_off_device(self) -> list[str]:
        """Names of the parameters, buffers, optimiser states and replay tensors that are not on
        ``train.device`` (empty when all are)."""
        named = [(f"agent.{k}", v) for k, v in self.agent.state_dict().items()]
        for key, opt in self.optimizers().items():
            for i, st in enumerate(opt.state.values()):
                named += [(f"{key}.state[{i}].{k}", v) for k, v in st.items()]
        named += [(f"replay.{k}", v) for k, v in self.replay.state_dict().items()]
        return [name for name, v in named if isinstance(v, torch.Tensor) and v.device != self.device]


def task_pools(cfg: ExperimentConfig, env) -> tuple[list, dict[str, list]]:
    """The seed's fixed pool of training tasks and its test and OOD evaluation tasks."""
    seed, e = cfg.train.seed, cfg.env
    return env.sample_tasks(e.num_train_tasks, "train", seed), {
        "test": env.sample_tasks(e.num_test_tasks, "test", seed),
        "ood": env.sample_tasks(e.num_ood_tasks, "ood", seed),
    }
