"""Gymnasium registration under the ``stable_metarl/`` namespace, and ``make_env`` by short name."""

from __future__ import annotations

import gymnasium as gym

from stable_metarl.envs.nonstationary import NonStationaryEnv
from stable_metarl.envs.toy import Toy1D, Toy1DMulti, Toy1DVelocity, Toy2D


def _toy1d_nonstationary(horizon: int = 600, **kwargs):
    """Three goals per episode at any horizon."""
    return NonStationaryEnv(Toy1D(), horizon=horizon, period=kwargs.pop("period", max(-(-horizon // 3), 1)), **kwargs)


def _mujoco(name):
    def factory(**kwargs):
        from stable_metarl.envs import mujoco_tasks  # imports MuJoCo only when asked for

        return getattr(mujoco_tasks, name)(**kwargs)

    return factory


#: short name -> (Gymnasium id, factory)
_FACTORIES = {
    "toy1d": ("stable_metarl/Toy1D-v0", Toy1D),
    "toy2d-c4": ("stable_metarl/Toy2D-C4-v0", lambda **kw: Toy2D("C4", **kw)),
    "toy2d-d4": ("stable_metarl/Toy2D-D4-v0", lambda **kw: Toy2D("D4", **kw)),
    "toy1d-multi": ("stable_metarl/Toy1DMulti-v0", Toy1DMulti),
    "toy1d-velocity": ("stable_metarl/Toy1DVelocity-v0", Toy1DVelocity),
    "toy1d-nonstationary": ("stable_metarl/Toy1DNonStationary-v0", _toy1d_nonstationary),
    "cheetah-vel": ("stable_metarl/CheetahVel-v0", _mujoco("CheetahVel")),
    "cheetah-dir": ("stable_metarl/CheetahDir-v0", _mujoco("CheetahDir")),
    "cheetah-multi": ("stable_metarl/CheetahMulti-v0", _mujoco("CheetahMulti")),
    "ant-goal": ("stable_metarl/AntGoal-v0", _mujoco("AntGoal")),
}
ENV_IDS = {name: gid for name, (gid, _) in _FACTORIES.items()}


def register_envs() -> None:
    for gid, factory in _FACTORIES.values():
        if gid not in gym.registry:
            gym.register(id=gid, entry_point=factory, disable_env_checker=True)


def make_env(name: str, **kwargs):
    """The unwrapped meta-env for a short name (``toy1d``) or a Gymnasium id."""
    for short, (gid, factory) in _FACTORIES.items():
        if name in (short, gid):
            return factory(**kwargs)
    raise ValueError(f"env={name!r}: unknown environment; expected one of {sorted(_FACTORIES)}")
