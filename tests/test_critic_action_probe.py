"""The critic-action probe (benchmarks/probes) finds the grid action a critic prefers."""

import importlib.util
from pathlib import Path

import numpy as np
import torch

from stable_metarl.envs import Task
from stable_metarl.envs.toy_dynamics import GOAL, VELOCITY

PROBE = Path(__file__).parents[1] / "benchmarks" / "probes" / "critic_action_choice.py"
spec = importlib.util.spec_from_file_location("critic_action_choice", PROBE)
probe = importlib.util.module_from_spec(spec)
spec.loader.exec_module(probe)


def peaked_critic(obs, act, enc):
    """Two members, each peaked at the action enc[:, 0] along the first axis; the second lower."""
    q = -((act[:, 0] - enc[:, 0]) ** 2) - 0.1 * act[:, 1] ** 2
    return torch.stack([q, q - 1.0])


def test_critic_values_vary_the_first_axis_alone_and_take_the_ensemble_min():
    obs = torch.zeros(3, 1)
    act = torch.tensor([[0.0, 0.5], [0.3, -0.5], [0.9, 0.2]])
    peaks = torch.tensor([[-0.5], [0.25], [0.75]])
    q = probe.critic_values(peaked_critic, obs, act, peaks, probe.GRID)
    assert q.shape == (3, probe.GRID.shape[0])
    np.testing.assert_allclose(probe.GRID[q.argmax(1)].numpy(), [-0.5, 0.25, 0.75], atol=1e-6)
    # the other axis stays at the given action, and the lower member is the one read
    i = int(torch.argmin((probe.GRID - 0.25).abs()))
    assert torch.isclose(q[1, i], torch.tensor(-0.1 * 0.25 - 1.0))


def test_ideal_action_only_where_the_task_names_one():
    assert probe.ideal_action(Task(VELOCITY, np.array([-0.4]), "velocity")) == -0.4
    assert probe.ideal_action(Task(VELOCITY, np.array([1.7]), "velocity")) == 1.0  # the dynamics clip
    assert probe.ideal_action(Task(GOAL, np.array([3.0]), "goal")) is None
