"""Gymnasium registration under the ``stable_metarl/`` namespace, and ``make_env`` by short name."""

from __future__ import annotations

import difflib
import functools
from dataclasses import dataclass

import gymnasium as gym

from stable_metarl.envs.nonstationary import NonStationaryEnv
from stable_metarl.envs.toy import Toy1D, Toy1DMulti, Toy1DVelocity, Toy2D, ToyMetaEnv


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
    raise ValueError(unknown_env_message(name))


def unknown_env_message(name) -> str:
    known = sorted(_FACTORIES)
    close = difflib.get_close_matches(str(name).lower(), known, n=1, cutoff=0.6)
    hint = f"; did you mean {close[0]!r}?" if close else ""
    return f"env.name={name!r}: unknown environment{hint} Expected one of {known}"


@dataclass(frozen=True)
class EnvFacts:
    """What config validation needs to know of an env, without training on it."""

    group_order: int
    parameter_dim: int
    num_families: int
    nonstationary: bool
    toy: bool


@functools.cache
def env_facts(name: str) -> EnvFacts:
    """EnvFacts of a registered env; ValueError (with a near miss) for an unknown name."""
    env = make_env(name)
    try:
        sym = env.symmetry
        base = getattr(env, "base", env)
        return EnvFacts(
            group_order=int(sym.group.order),
            parameter_dim=int(sym.parameter_rep.dim),
            num_families=len(getattr(base, "families", ()) or getattr(base, "family_names", ()) or (0,)),
            nonstationary=isinstance(env, NonStationaryEnv),
            toy=isinstance(base, ToyMetaEnv),
        )
    finally:
        env.close()
