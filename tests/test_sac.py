"""SAC losses on hand-made batches (the loss is a testable unit)."""

import copy
import dataclasses
import math

import pytest
import torch

from stable_metarl.envs import Toy1D
from stable_metarl.sac import (
    EnsembleCritic,
    Policy,
    SACBatch,
    SACTrainer,
    alpha_loss,
    critic_loss,
    critic_target,
    policy_loss,
    polyak_update,
)
from stable_metarl.sac.losses import channel_weights
from stable_metarl.spaces import build_spaces
from stable_metarl.symmetry import direct_sum


def parts(seed=0):
    torch.manual_seed(seed)
    sp = build_spaces(Toy1D().symmetry, latent_dim=1, num_clusters=2, num_channels=1, equivariant=True)
    enc = direct_sum(sp.channels, sp.latent)
    pol, q = Policy(sp, enc, 16, 2), EnsembleCritic(sp, enc, 16, 2)
    B = 32
    batch = SACBatch(
        torch.randn(B, 1),
        torch.rand(B, 1) * 2 - 1,
        -torch.rand(B) * 5,
        torch.randn(B, 1),
        (torch.rand(B) < 0.3).float(),
        torch.randn(B, 2),
        torch.randn(B, 2),
    )
    return sp, pol, q, batch


def test_critic_target_formula():
    sp, pol, q, batch = parts()
    target_q = copy.deepcopy(q)
    alpha = torch.tensor(0.2)
    torch.manual_seed(5)
    y = critic_target(batch, pol, target_q, alpha, 0.9, 0.5)
    torch.manual_seed(5)
    with torch.no_grad():
        a2, logp2 = pol(batch.next_obs, batch.next_enc)
        qs = target_q(batch.next_obs, a2, batch.next_enc)
        manual = 0.5 * batch.rew + 0.9 * (1 - batch.done) * (torch.minimum(qs[0], qs[1]) - 0.2 * logp2)
    assert torch.allclose(y, manual)
    # symlog rewards: only the reward term changes, to 0.5 sign(r) log(1 + |r|)
    torch.manual_seed(5)
    y_log = critic_target(batch, pol, target_q, alpha, 0.9, 0.5, symlog_rewards=True)
    squashed = torch.sign(batch.rew) * torch.log1p(batch.rew.abs())
    assert torch.allclose(y_log - y, 0.5 * (squashed - batch.rew), atol=1e-6)
    assert not torch.allclose(y_log, y)


def test_channel_weights_count_each_channel_in_its_own_units():
    torch.manual_seed(0)
    wide, narrow = torch.randn(40) * 10.0, torch.randn(24) * 0.1
    target, channel = torch.cat([wide, narrow]), torch.tensor([0] * 40 + [1] * 24)
    w = channel_weights(target, channel, 2.0)
    assert torch.isclose(w.mean(), torch.tensor(1.0))
    # constant within a channel, std_c^-2 between them
    assert torch.allclose(w[:40], w[0]) and torch.allclose(w[40:], w[40])
    assert torch.isclose(w[40] / w[0], (wide.std() / narrow.std()) ** 2, rtol=1e-4)
    # every channel's weighted squared spread about its own mean is then the same
    spread = [(w[channel == c] * (target[channel == c] - target[channel == c].mean()) ** 2).sum() for c in (0, 1)]
    assert torch.isclose(spread[0] / 39, spread[1] / 23, rtol=1e-4)
    # one channel alone: plain weights; a channel of one transition takes the batch's std
    assert torch.allclose(channel_weights(target, torch.zeros(64, dtype=torch.long), 2.0), torch.ones(64))
    lone = channel_weights(target, torch.tensor([0] * 63 + [1]), 1.0)
    assert torch.isclose(lone[-1] / lone[0], target[:63].std() / target.std(), rtol=1e-4)


def test_critic_loss_with_channel_power():
    sp, pol, q, batch = parts()
    target = torch.randn(batch.rew.shape[0])
    plain, _ = critic_loss(batch, q, target)
    assert torch.isclose(plain, critic_loss(batch, q, target, 0.0)[0])
    channel = (torch.arange(target.shape[0]) % 2).long()
    with torch.no_grad():
        sq = (q(batch.obs, batch.act, batch.enc) - target[None]) ** 2
    w = channel_weights(target, channel, 2.0)
    weighted, _ = critic_loss(dataclasses.replace(batch, channel=channel), q, target, 2.0)
    assert torch.isclose(weighted, 0.5 * (sq * w[None]).mean(1).sum(), rtol=1e-5)
    assert not torch.isclose(weighted, plain)
    with pytest.raises(ValueError, match="SACBatch.channel"):
        critic_loss(batch, q, target, 2.0)


def test_critic_per_channel_reads_and_trains_only_the_named_channels_twin():
    torch.manual_seed(0)
    sp = build_spaces(Toy1D().symmetry, latent_dim=1, num_clusters=2, num_channels=2, equivariant=True)
    enc_rep = direct_sum(sp.channels, sp.latent)
    critic = EnsembleCritic(sp, enc_rep, 16, 2, channels=2)
    B = 12
    s, a = torch.randn(B, 1), torch.rand(B, 1) * 2 - 1
    channel = torch.tensor([0, 1] * (B // 2))
    e = torch.cat([torch.nn.functional.one_hot(channel, 2).float(), torch.randn(B, 1)], dim=-1)
    q = critic(s, a, e)
    assert q.shape == (2, B)
    with torch.no_grad():  # all four members: channel c's twin is members 2c and 2c + 1
        x = torch.cat([s, a, e], dim=-1)
        every = critic.net(x.unsqueeze(0).expand(4, *x.shape)).squeeze(-1)
    for b in range(B):
        c = int(channel[b])
        assert torch.allclose(q[:, b], every[2 * c : 2 * c + 2, b])
    # transitions of channel 0 alone leave channel 1's twin without a gradient
    critic(s[channel == 0], a[channel == 0], e[channel == 0]).sum().backward()
    for p in critic.parameters():
        assert p.grad[2:].abs().max() == 0 and p.grad[:2].abs().max() > 0
    # a channel count the encoding cannot name is refused
    with pytest.raises(ValueError, match="channels=4"):
        EnsembleCritic(sp, enc_rep, 16, 2, channels=4)


def test_ensemble_equals_two_separate_critics():
    sp, pol, q, batch = parts()
    # member i of the ensemble is the same network as a single-member critic with its weights
    for i in range(2):
        single = EnsembleCritic(sp, direct_sum(sp.channels, sp.latent), 16, 2, members=1)
        state = {k: v[i : i + 1] for k, v in q.state_dict().items()}
        single.load_state_dict(state)
        assert torch.allclose(
            single(batch.obs, batch.act, batch.enc)[0], q(batch.obs, batch.act, batch.enc)[i], atol=1e-6
        )


def test_polyak_update_exact():
    _, _, q, _ = parts()
    tgt = copy.deepcopy(q)
    with torch.no_grad():
        for p in tgt.parameters():
            p.normal_()
    before = [p.clone() for p in tgt.parameters()]
    polyak_update(q, tgt, 0.25)
    for b, p, t in zip(before, q.parameters(), tgt.parameters(), strict=True):
        assert torch.allclose(t, 0.25 * p + 0.75 * b, atol=1e-7)


def test_temperature_moves_toward_target_entropy():
    sp, pol, q, batch = parts()
    for target_factor, direction in ((5.0, -1), (-5.0, +1)):
        # target entropy -5: far below the policy's entropy -> alpha falls; +5 -> alpha rises
        tr = SACTrainer(
            copy.deepcopy(pol),
            copy.deepcopy(q),
            action_dim=1,
            lr=1e-2,
            gamma=0.99,
            tau=0.005,
            reward_scale=1.0,
            target_entropy_factor=target_factor,
            init_alpha=0.5,
            learn_alpha=True,
        )
        for _ in range(10):
            tr.update(batch)
        assert (tr.alpha.item() - 0.5) * direction > 0
        assert math.isclose(tr.target_entropy, -target_factor)


def test_update_changes_networks_and_target_lags():
    sp, pol, q, batch = parts()
    tr = SACTrainer(
        pol,
        q,
        action_dim=1,
        lr=1e-3,
        gamma=0.99,
        tau=0.005,
        reward_scale=1.0,
        target_entropy_factor=1.0,
        init_alpha=0.2,
        learn_alpha=True,
    )
    p0 = [p.clone() for p in pol.parameters()]
    t0 = [p.clone() for p in tr.target_critic.parameters()]
    tr.update(batch)
    assert any(not torch.equal(a, b) for a, b in zip(p0, pol.parameters(), strict=True))
    moved = max((a - b).abs().max().item() for a, b in zip(t0, tr.target_critic.parameters(), strict=True))
    assert 0 < moved < 1e-3


def test_one_backward_for_policy_and_temperature_gives_each_its_own_gradient():
    """update() backpropagates the policy and temperature losses together; the result equals
    stepping each optimiser on its own loss, one backward each (the textbook order)."""
    sp, pol, q, batch = parts()
    kwargs = dict(action_dim=1, lr=1e-2, gamma=0.9, tau=0.01, reward_scale=1.0, target_entropy_factor=1.0)
    tr = SACTrainer(pol, q, init_alpha=0.3, learn_alpha=True, **kwargs)
    ref = copy.deepcopy(tr)
    torch.manual_seed(3)
    for _ in range(3):
        tr.update(batch)
    torch.manual_seed(3)
    for _ in range(3):
        alpha = ref.alpha
        target = critic_target(batch, ref.policy, ref.target_critic, alpha, ref.gamma, ref.reward_scale)
        c_loss, _ = critic_loss(batch, ref.critic, target)
        ref.critic_opt.zero_grad()
        c_loss.backward()
        ref.critic_opt.step()
        for p in ref.critic.parameters():
            p.requires_grad_(False)
        p_loss, logp, _ = policy_loss(batch, ref.policy, ref.critic, alpha)
        for p in ref.critic.parameters():
            p.requires_grad_(True)
        ref.policy_opt.zero_grad()
        p_loss.backward()
        ref.policy_opt.step()
        a_loss, _ = alpha_loss(ref.log_alpha, logp, ref.target_entropy)
        ref.alpha_opt.zero_grad()
        a_loss.backward()
        ref.alpha_opt.step()
        polyak_update(ref.critic, ref.target_critic, ref.tau)
    assert not math.isclose(tr.alpha.item(), 0.3)  # the temperature did move
    for (name, a), b in zip(tr.state_dict().items(), ref.state_dict().values(), strict=True):
        assert torch.allclose(a, b, atol=1e-6), name
