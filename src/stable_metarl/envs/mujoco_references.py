"""Reference returns of the MuJoCo meta-tasks, so that their scores are normalised like the toy ones.

- Standing still: the return of the zero action from the env's seed-0 reset, by simulation
  (ant-goal: from the noise-free initial pose, so that the reference is D4-symmetric).
- The oracle: a goal-told SAC agent trained once (``benchmarks/mujoco_oracle_reference.py``). Its
  returns on a grid of targets are cached in ``mujoco_oracle_returns.json`` beside this file, with
  the command and run that made them; a task's oracle return is interpolated along its target
  (cheetah-vel, cheetah-dir) or over a polar grid of goals covering the disc (ant-goal). A task
  without one reports returns only (``oracle_return`` is None).
"""

from __future__ import annotations

import json
from functools import cache, lru_cache
from pathlib import Path

import numpy as np

ORACLE_FILE = Path(__file__).with_name("mujoco_oracle_returns.json")


@cache
def _oracle_table(path: Path = ORACLE_FILE) -> dict:
    return json.loads(path.read_text()) if path.exists() else {}


def oracle_curve(env_name: str, path: Path = ORACLE_FILE) -> tuple[np.ndarray, np.ndarray] | None:
    """(targets, oracle returns), sorted by target, or None where no oracle is cached."""
    entry = _oracle_table(path).get(env_name)
    if entry is None:
        return None
    if "radii" in entry:
        raise ValueError(f"{env_name}: the cached oracle is a polar grid of goals, not a curve along a 1-D target")
    targets, returns = np.asarray(entry["targets"], dtype=np.float64), np.asarray(entry["returns"], dtype=np.float64)
    order = np.argsort(targets)
    return targets[order], returns[order]


def interpolated_oracle_return(env_name: str, target: np.ndarray, path: Path = ORACLE_FILE) -> float | None:
    """The cached oracle's return at ``target``, or None. A one-dimensional target: linear between
    grid points, the nearest end beyond them. A goal in the plane, where the table is a polar grid
    (``radii`` x ``angles``): bilinear in (radius, angle), periodic in the angle."""
    entry = _oracle_table(path).get(env_name)
    if entry is None:
        return None
    target = np.asarray(target, dtype=np.float64).ravel()
    if "radii" in entry:
        if target.size != 2:
            raise ValueError(
                f"{env_name}: the cached oracle is indexed by a goal in the plane, got shape {target.shape}"
            )
        return polar_interpolate(entry["radii"], entry["angles"], entry["returns"], target)
    if target.size != 1:
        raise ValueError(f"{env_name}: the cached oracle is indexed by a 1-D target, got shape {target.shape}")
    return float(np.interp(target[0], *oracle_curve(env_name, path)))


def polar_interpolate(radii, angles, values, goal: np.ndarray) -> float:
    """Bilinear interpolation of ``values`` (len(radii), len(angles)) at a planar ``goal``; the
    angles are increasing in [0, 2 pi) and wrap around, a radius beyond the grid takes its end."""
    radii, angles, values = (np.asarray(a, dtype=np.float64) for a in (radii, angles, values))
    if values.shape != (radii.size, angles.size):
        raise ValueError(f"oracle table: returns of shape {values.shape}, expected ({radii.size}, {angles.size})")
    r = float(np.clip(np.hypot(*goal), radii[0], radii[-1]))
    theta = float(np.arctan2(goal[1], goal[0]) % (2 * np.pi))
    # the angle's cell: from the last grid angle to the first, across 2 pi, where needed
    hi = int(np.searchsorted(angles, theta, side="right")) % angles.size
    lo = (hi - 1) % angles.size
    span = (angles[hi] - angles[lo]) % (2 * np.pi) or 2 * np.pi
    w = ((theta - angles[lo]) % (2 * np.pi)) / span
    by_radius = (1 - w) * values[:, lo] + w * values[:, hi]
    return float(np.interp(r, radii, by_radius))


def simulated_still_return(env_cls, horizon: int, task) -> float:
    """Return of the zero action over one episode of ``task`` from the seed-0 reset (of the env
    built with the class's ``still_env_kwargs``)."""
    env = _scratch_env(env_cls, horizon)
    env.reset(seed=0, options={"task": task})
    total, done = 0.0, False
    zero = np.zeros(env.action_space.shape)
    while not done:
        _, reward, terminated, truncated, _ = env.step(zero)
        total += reward
        done = terminated or truncated
    return total


@lru_cache(maxsize=8)
def _scratch_env(env_cls, horizon: int):
    """One instance per class for reference rollouts, so that an env's own state is never touched;
    built with the class's ``still_env_kwargs``."""
    return env_cls(horizon=horizon, **getattr(env_cls, "still_env_kwargs", {}))
