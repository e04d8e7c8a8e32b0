"""PEARL baseline: product of Gaussians, where the encoder's gradients come from, and its loop."""

import copy

import numpy as np
import pytest
import torch

from stable_metarl.algorithms.pearl import PearlEncoder, PearlExperiment, kl_to_standard_normal
from stable_metarl.algorithms.runner import load_experiment, train
from stable_metarl.replay.transition import TransitionLayout
from stable_metarl.sac.losses import SACBatch, critic_loss, critic_target
from tiny_config import tiny_config

PEARL = {"train.algorithm": "pearl", "env.group": "trivial", "train.epochs": 3, "env.num_train_tasks": 6}


def tiny(**extra):
    return tiny_config(**{**PEARL, **extra})


def test_posterior_is_the_product_of_factors_and_prior():
    torch.manual_seed(0)
    enc = PearlEncoder(TransitionLayout(1, 1), 3, 8, 2, state_scale=0.1, reward_scale=0.1).double()
    ctx = torch.randn(2, 5, 4, dtype=torch.float64)
    mean, var = enc.posterior(ctx)
    m_i, v_i = enc.factors(ctx)
    for b in range(2):  # closed form, one task at a time: precisions add, means are precision-weighted
        prec = 1.0 + (1.0 / v_i[b]).sum(0)
        assert torch.allclose(var[b], 1.0 / prec, atol=1e-12)
        assert torch.allclose(mean[b], (m_i[b] / v_i[b]).sum(0) / prec, atol=1e-12)
    perm = torch.randperm(5)
    assert torch.allclose(enc.posterior(ctx[:, perm])[0], mean, atol=1e-12)  # order does not matter
    empty_mean, empty_var = enc.posterior(ctx, mask=torch.zeros(2, 5, dtype=torch.float64))
    assert torch.equal(empty_mean, torch.zeros_like(mean)) and torch.equal(empty_var, torch.ones_like(var))


def test_kl_to_standard_normal_matches_monte_carlo():
    mean, var = torch.tensor([[0.5, -1.0]], dtype=torch.float64), torch.tensor([[0.3, 2.0]], dtype=torch.float64)
    z = mean + var.sqrt() * torch.randn(200_000, 2, dtype=torch.float64, generator=torch.Generator().manual_seed(0))
    log_q = (-0.5 * ((z - mean) ** 2 / var + torch.log(2 * torch.pi * var))).sum(-1)
    log_p = (-0.5 * (z**2 + np.log(2 * np.pi))).sum(-1)
    assert abs(float((log_q - log_p).mean()) - float(kl_to_standard_normal(mean, var))) < 0.01


def test_encoder_learns_from_the_critic_only_never_from_the_policy():
    """The gradient reaching z in an update equals the critic loss's gradient alone."""
    exp = PearlExperiment(tiny())
    exp.run_epoch()
    sac = exp.agent.sac
    B, n = 16, exp.cfg.pearl.latent_dim
    obs, act, rew, nxt = exp.replay.sample_task_steps(torch.tensor([0]), B)
    z = torch.randn(B, n, requires_grad=True)
    batch = SACBatch(obs[0], act[0], rew[0], nxt[0], torch.zeros(B), z, z)
    reference = copy.deepcopy(sac)
    torch.manual_seed(5)
    target = critic_target(batch, reference.policy, reference.target_critic, reference.alpha, sac.gamma, 0.1)
    z_ref = z.detach().clone().requires_grad_(True)
    ref_batch = SACBatch(batch.obs, batch.act, batch.rew, batch.next_obs, batch.done, z_ref, z_ref.detach())
    loss, _ = critic_loss(ref_batch, reference.critic, target)
    (expected,) = torch.autograd.grad(loss, z_ref)
    sac.reward_scale = 0.1
    torch.manual_seed(5)
    sac.update(batch)
    assert expected.abs().sum() > 0
    assert torch.allclose(z.grad, expected, atol=1e-6), "the policy or the target leaked gradients into z"


def test_pearl_trains_evaluates_both_protocols_and_resumes_identically(tmp_path):
    full = train(tiny(), tmp_path / "full", progress=False)
    for split in ("test", "ood"):
        assert len(full.summary[split]["scores"]) == 3
        assert len(full.summary[f"{split}_protocol"]["scores"]) == 3
        assert len(full.summary[f"{split}_protocol"]["returns"]) == 3  # what an env without an oracle reports
    assert full.summary["algorithm"] == "pearl"
    train(tiny(), tmp_path / "cut", progress=False, stop_after_epochs=2)
    resumed = train(None, tmp_path / "cut", resume=True, progress=False)
    assert resumed.summary["test"]["scores"] == full.summary["test"]["scores"]
    assert resumed.summary["ood_protocol"]["scores"] == full.summary["ood_protocol"]["scores"]
    exp = load_experiment(tmp_path / "full")
    results, rollouts = exp.evaluate()
    assert set(results["test"]) >= {"score", "protocol_score", "protocol_scores", "protocol_returns"}
    assert len(results["test"]["protocol_returns"]) == len(exp.eval_tasks["test"])
    assert rollouts["ood"].posterior_means.shape[-1] == exp.cfg.pearl.latent_dim


@pytest.mark.parametrize("key,value", [("pearl.context_size", 0), ("pearl.posterior_fraction", 1.5)])
def test_bad_pearl_config_names_the_key(key, value):
    with pytest.raises(ValueError, match=key.replace(".", r"\.")):
        tiny(**{key: value}).validate()
