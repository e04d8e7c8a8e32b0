"""The critic-action probe (benchmarks/probes): the reward decoder's best action at an encoding."""

import importlib.util
from pathlib import Path
from types import SimpleNamespace

import torch

PROBE = Path(__file__).parents[1] / "benchmarks" / "probes" / "critic_action_choice.py"
spec = importlib.util.spec_from_file_location("critic_action_choice", PROBE)
probe = importlib.util.module_from_spec(spec)
spec.loader.exec_module(probe)


class VelocityDecoder(torch.nn.Module):
    """Decodes a velocity task's reward -|a - z| (channel 1) and a flat one elsewhere."""

    def forward(self, s, a, c, z):
        r = torch.where(c[:, 1] > 0.5, -(a[:, 0] - z[:, 0]).abs(), torch.zeros_like(z[:, 0]))
        return s, r


def experiment(mode: str = "sample", channel_slots: bool = False):
    rep = SimpleNamespace(mode=mode, channel_slots=channel_slots)
    agent = SimpleNamespace(
        task_rep=rep, decoder=VelocityDecoder(), spaces=SimpleNamespace(latent=SimpleNamespace(dim=1))
    )
    return SimpleNamespace(agent=agent, cfg=SimpleNamespace(encoder=SimpleNamespace(num_channels=2)))


def test_decoder_argmax_is_the_velocity_the_encoding_means():
    grid = torch.linspace(-1.0, 1.0, 81)
    enc = torch.tensor([[0.0, 1.0, 0.3, 0.9, -1.0], [0.0, 1.0, -0.75, 0.9, -1.0], [0.0, 1.0, 2.0, 0.9, -1.0]])
    obs, act = torch.zeros(3, 1), torch.zeros(3, 1)
    best = probe.decoder_argmax(experiment(), obs, enc, act, grid)
    torch.testing.assert_close(best, torch.tensor([0.3, -0.75, 1.0]))  # beyond the range: its edge


def test_decoder_argmax_needs_a_components_sample():
    grid = torch.linspace(-1.0, 1.0, 5)
    args = (torch.zeros(1, 1), torch.zeros(1, 5), torch.zeros(1, 1), grid)
    assert probe.decoder_argmax(experiment(mode="belief"), *args) is None
    assert probe.decoder_argmax(experiment(channel_slots=True), *args) is None
