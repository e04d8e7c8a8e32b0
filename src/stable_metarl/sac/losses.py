"""SAC losses as pure functions of a batch (Haarnoja et al. 2018, with learned temperature)."""

from __future__ import annotations

from dataclasses import dataclass

import torch

from stable_metarl.sac.networks import EnsembleCritic, Policy
from stable_metarl.utils.symlog import symlog


@dataclass
class SACBatch:
    """Transitions (B, .) with the task encodings of s (enc) and s' (next_enc)."""

    obs: torch.Tensor
    act: torch.Tensor
    rew: torch.Tensor
    next_obs: torch.Tensor
    done: torch.Tensor
    enc: torch.Tensor
    next_enc: torch.Tensor
    channel: torch.Tensor | None = None  # (B,) the task channel of each encoding, where it names one


def critic_target(
    batch: SACBatch,
    policy: Policy,
    target_critic: EnsembleCritic,
    alpha: torch.Tensor,
    gamma: float,
    reward_scale: float,
    symlog_rewards: bool = False,
) -> torch.Tensor:
    """y = scale * r + gamma (1 - d) (min_i Q_targ,i(s', a') - alpha log pi(a'|s')), a' ~ pi;
    with ``symlog_rewards`` r is replaced by sign(r) log(1 + |r|)."""
    with torch.no_grad():
        next_a, next_logp = policy(batch.next_obs, batch.next_enc)
        q_next = target_critic(batch.next_obs, next_a, batch.next_enc).min(0).values
        r = symlog(batch.rew) if symlog_rewards else batch.rew
        return reward_scale * r + gamma * (1.0 - batch.done) * (q_next - alpha * next_logp)


def channel_weights(target: torch.Tensor, channel: torch.Tensor, power: float) -> torch.Tensor:
    """(B,) weights std_c^-power of the targets of each transition's channel c, mean 1 over the
    batch. With power 2 a family whose returns span a small range (Toy1D-multi's velocities
    beside its goals) has its errors counted in its own units instead of below the wide family's.
    A channel with fewer than two transitions in the batch takes the batch's std."""
    y = target.detach()
    C = int(channel.max()) + 1
    count = torch.bincount(channel, minlength=C).to(y)
    mean = torch.zeros(C, dtype=y.dtype, device=y.device).index_add_(0, channel, y) / count.clamp_min(1)
    sq = torch.zeros(C, dtype=y.dtype, device=y.device).index_add_(0, channel, (y - mean[channel]) ** 2)
    std = (sq / (count - 1).clamp_min(1)).sqrt()  # unbiased, as Tensor.std
    std = torch.where(count > 1, std, y.std()).clamp_min(1e-6)[channel]
    w = std.pow(-power)
    return w / w.mean()


def critic_loss(
    batch: SACBatch, critic: EnsembleCritic, target: torch.Tensor, channel_power: float = 0.0
) -> tuple[torch.Tensor, dict]:
    """0.5 sum_i mean_b w_b (Q_i(s_b, a_b) - y_b)^2, w = 1, or ``channel_weights`` of the batch's
    channels with ``channel_power`` > 0."""
    q = critic(batch.obs, batch.act, batch.enc)  # (members, B)
    sq = (q - target[None]) ** 2
    if channel_power > 0:
        if batch.channel is None:
            raise ValueError("channel_power > 0 needs the batch's task channels (SACBatch.channel)")
        sq = sq * channel_weights(target, batch.channel, channel_power)[None]
    loss = 0.5 * sq.mean(1).sum()
    return loss, {"sac/critic_loss": loss.item(), "sac/q_mean": q.mean().item()}


def policy_loss(
    batch: SACBatch, policy: Policy, critic: EnsembleCritic, alpha: torch.Tensor
) -> tuple[torch.Tensor, torch.Tensor, dict]:
    """E[alpha log pi(a|s) - min_i Q_i(s, a)], a ~ pi reparameterised. Also returns log pi."""
    a, logp = policy(batch.obs, batch.enc)
    q = critic(batch.obs, a, batch.enc).min(0).values
    loss = (alpha * logp - q).mean()
    return loss, logp, {"sac/policy_loss": loss.item(), "sac/entropy": -logp.mean().item()}


def alpha_loss(log_alpha: torch.Tensor, logp: torch.Tensor, target_entropy: float) -> tuple[torch.Tensor, dict]:
    """Temperature loss -log_alpha * (log pi + H_target): alpha grows when entropy is below target."""
    loss = -(log_alpha * (logp.detach() + target_entropy)).mean()
    return loss, {"sac/alpha": log_alpha.exp().item()}


@torch.no_grad()
def polyak_update(source: torch.nn.Module, target: torch.nn.Module, tau: float) -> None:
    """theta_targ <- tau theta + (1 - tau) theta_targ, as one foreach call (the same values as a
    lerp_ per parameter, without a Python loop over them)."""
    src, dst = list(source.parameters()), list(target.parameters())
    if len(src) != len(dst):
        raise ValueError(f"polyak_update: {len(src)} source parameters against {len(dst)} target ones")
    torch._foreach_lerp_(dst, src, tau)
