"""The family probe (benchmarks/probes): the policy's spread at the steps it acted on, and its aim."""

import importlib.util
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import torch

PROBE = Path(__file__).parents[1] / "benchmarks" / "probes" / "family_probe.py"
spec = importlib.util.spec_from_file_location("family_probe", PROBE)
probe = importlib.util.module_from_spec(spec)
spec.loader.exec_module(probe)


class SpreadFromEncoding(torch.nn.Module):
    """A policy whose log-std is the encoding's first entry, so each step's spread is known."""

    def distribution(self, s, e):
        return torch.zeros_like(s), e[:, :1]


def test_policy_std_is_the_per_episode_mean_of_each_steps_std():
    exp = SimpleNamespace(agent=SimpleNamespace(sac=SimpleNamespace(policy=SpreadFromEncoding())))
    obs = torch.zeros(2, 3, 1)
    log_std = torch.log(torch.tensor([[0.1, 0.2, 0.3], [1.0, 1.0, 4.0]]))
    enc = torch.stack([log_std, torch.zeros(2, 3)], dim=-1)  # (B, T, E)
    np.testing.assert_allclose(probe.policy_std(exp, obs, enc), [0.2, 2.0], rtol=1e-6)


def test_policy_std_is_none_for_an_agent_without_a_sac_policy():
    assert (
        probe.policy_std(SimpleNamespace(agent=SimpleNamespace()), torch.zeros(1, 1, 1), torch.zeros(1, 1, 1)) is None
    )


def test_velocity_aim_fits_the_velocity_reached_against_targets_away_from_zero():
    tasks = [{"target": v, "velocity": 0.5 * v + 0.1} for v in (0.3, 0.6, 0.9, -0.5)]
    tasks.append({"target": 0.05, "velocity": 3.0})  # below min_target: left out
    aim = probe.velocity_aim(tasks)
    assert aim["tasks"] == 4
    np.testing.assert_allclose(aim["slope"], 0.5, rtol=1e-9)
    errors = [abs(0.1 - 0.5 * v) for v in (0.3, 0.6, 0.9, -0.5)]
    np.testing.assert_allclose(aim["median_abs_error"], np.median(errors), rtol=1e-9)
    assert probe.velocity_aim(tasks[:2]) is None  # too few tasks to fit
