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


def critic_loss(batch: SACBatch, critic: EnsembleCritic, target: torch.Tensor) -> tuple[torch.Tensor, dict]:
    q = critic(batch.obs, batch.act, batch.enc)  # (members, B)
    loss = 0.5 * ((q - target[None]) ** 2).mean(1).sum()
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
