"""The toy envs' one step, vectorised over any leading batch axis (SPEC §3)."""

from __future__ import annotations

import numpy as np

GOAL, VELOCITY = 0, 1
FAMILY_NAMES = ("goal", "velocity")


def toy_step(
    x: np.ndarray, action: np.ndarray, family: np.ndarray, target: np.ndarray, step_size: float
) -> tuple[np.ndarray, np.ndarray]:
    """x (..., d), action (..., d), family (...), target (..., d) -> (x', reward (...))."""
    a = np.clip(action, -1.0, 1.0)
    x_new = x + step_size * a
    goal_err = np.sqrt(np.sum((x_new - target) ** 2, axis=-1))
    vel_err = np.sqrt(np.sum((a - target) ** 2, axis=-1))  # (x' - x)/step == clipped a
    return x_new, -np.where(family == VELOCITY, vel_err, goal_err)
