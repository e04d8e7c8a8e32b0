"""Meta-RL environments that declare their symmetries; importing registers them with Gymnasium."""

from stable_metarl.envs.batched import BatchedToyEnv
from stable_metarl.envs.conformance import ConformanceReport, check_symmetry
from stable_metarl.envs.nonstationary import NonStationaryEnv, TaskSchedule
from stable_metarl.envs.registry import ENV_IDS, make_env, register_envs
from stable_metarl.envs.task import SPLITS, EnvSymmetry, Task
from stable_metarl.envs.toy import Toy1D, Toy1DMulti, Toy1DVelocity, Toy2D, ToyMetaEnv

register_envs()

__all__ = [
    "ENV_IDS",
    "SPLITS",
    "BatchedToyEnv",
    "ConformanceReport",
    "EnvSymmetry",
    "NonStationaryEnv",
    "Task",
    "TaskSchedule",
    "Toy1D",
    "Toy1DMulti",
    "Toy1DVelocity",
    "Toy2D",
    "ToyMetaEnv",
    "check_symmetry",
    "make_env",
]
