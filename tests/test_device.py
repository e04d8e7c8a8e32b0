"""train.device: where networks, optimisers, replay and inference live, and checkpoints across devices."""

import pytest
import torch

from stable_metarl.algorithms.pearl import PearlExperiment
from stable_metarl.algorithms.runner import load_experiment, train
from stable_metarl.algorithms.stable import StableExperiment
from stable_metarl.config import ConfigError, apply_overrides
from tiny_config import tiny_config

CUDA = torch.cuda.is_available()
DEVICES = ["cpu", pytest.param("cuda", marks=pytest.mark.skipif(not CUDA, reason="no CUDA device here"))]


def _trained(cls, device: str):
    algorithm = "pearl" if cls is PearlExperiment else "stable"
    cfg = tiny_config(
        **{"train.algorithm": algorithm, "train.device": device, "train.epochs": 2, "train.initial_epochs": 1}
    )
    exp = cls(cfg)
    for _ in range(cfg.train.epochs):  # an update epoch: optimiser states exist
        exp.run_epoch()
    return exp


@pytest.mark.parametrize("device", DEVICES)
@pytest.mark.parametrize("cls", [StableExperiment, PearlExperiment])
def test_every_tensor_lives_on_the_configured_device(device, cls):
    exp = _trained(cls, device)
    assert all(opt.state for opt in exp.optimizers().values())  # the states the check reads exist
    assert exp.tensors_off_device() == []
    assert exp.replay.obs.device.type == device and next(exp.agent.parameters()).device.type == device


def test_a_tensor_off_the_device_is_named():
    exp = _trained(StableExperiment, "cpu")
    exp.replay.noise = torch.empty(exp.replay.noise.shape, device="meta")  # negative control
    assert exp.tensors_off_device() == ["replay.noise"]


@pytest.mark.skipif(CUDA, reason="this machine has CUDA")
def test_cuda_is_refused_without_cuda():
    with pytest.raises(ConfigError, match=r"train.device='cuda': CUDA is not available.*train.device='cpu'"):
        apply_overrides(tiny_config(), {"train.device": "cuda"}).validate()
    with pytest.raises(ConfigError, match="CUDA is not available"):
        StableExperiment(apply_overrides(tiny_config(), {"train.device": "cuda:1"}))


def test_a_device_name_is_checked_before_anything_runs():
    with pytest.raises(ConfigError, match=r"train.device='gpu': expected 'cpu', 'cuda' or 'cuda:N'"):
        apply_overrides(tiny_config(), {"train.device": "gpu"}).validate()


@pytest.mark.skipif(not CUDA, reason="no CUDA device here")
def test_a_cuda_checkpoint_continues_on_the_cpu(tmp_path):
    cfg = tiny_config(**{"train.device": "cuda", "train.epochs": 2, "train.initial_epochs": 1})
    train(cfg, tmp_path / "run", progress=False, stop_after_epochs=1)
    exp = load_experiment(tmp_path / "run", device="cpu")
    assert exp.tensors_off_device() == [] and exp.epoch == 1
    record = exp.run_epoch()
    assert torch.isfinite(torch.tensor(record["eval/test_return"]))
    back = load_experiment(tmp_path / "run")  # on the device it trained on
    assert back.device.type == "cuda" and back.tensors_off_device() == []
