"""SAC optimisation: one ``update(batch)`` = critic step, policy step, temperature step, Polyak."""

from __future__ import annotations

import copy
import dataclasses
import math

import torch

from stable_metarl.sac.losses import SACBatch, alpha_loss, critic_loss, critic_target, policy_loss, polyak_update
from stable_metarl.sac.networks import EnsembleCritic, Policy


class NonFiniteLossError(RuntimeError):
    """A loss became NaN or inf; ``name`` says which."""

    def __init__(self, name: str, value: float) -> None:
        super().__init__(f"loss {name!r} is not finite ({value})")
        self.name = name


def check_finite(name: str, loss: torch.Tensor) -> None:
    if not torch.isfinite(loss):
        raise NonFiniteLossError(name, loss.item())


def make_adam(params, lr: float) -> torch.optim.Optimizer:
    params = list(params)
    try:  # fused Adam is 5-15 % faster on CPU
        return torch.optim.Adam(params, lr=lr, fused=True)
    except (RuntimeError, TypeError):
        return torch.optim.Adam(params, lr=lr)


class SACTrainer(torch.nn.Module):
    def __init__(
        self,
        policy: Policy,
        critic: EnsembleCritic,
        *,
        action_dim: int,
        lr: float,
        gamma: float,
        tau: float,
        reward_scale: float,
        target_entropy_factor: float,
        symlog_rewards: bool = False,
        critic_channel_power: float = 0.0,
        init_alpha: float,
        learn_alpha: bool,
    ) -> None:
        super().__init__()
        self.policy, self.critic = policy, critic
        self.target_critic = copy.deepcopy(critic).eval()
        for p in self.target_critic.parameters():
            p.requires_grad_(False)
        self.log_alpha = torch.nn.Parameter(torch.tensor(math.log(init_alpha)), requires_grad=learn_alpha)
        self.gamma, self.tau, self.reward_scale = gamma, tau, reward_scale
        self.symlog_rewards = symlog_rewards
        self.critic_channel_power = float(critic_channel_power)
        self.target_entropy = -target_entropy_factor * action_dim
        self.learn_alpha = learn_alpha
        self.policy_opt = make_adam(policy.parameters(), lr)
        self.critic_opt = make_adam(critic.parameters(), lr)
        self.alpha_opt = make_adam([self.log_alpha], lr)

    def train(self, mode: bool = True):
        super().train(mode)
        self.target_critic.eval()  # target weights stay cached between Polyak updates
        return self

    @property
    def alpha(self) -> torch.Tensor:
        return self.log_alpha.exp().detach()

    def update(
        self,
        batch: SACBatch,
        aux_loss: torch.Tensor | None = None,
        aux_opt: torch.optim.Optimizer | None = None,
    ) -> dict[str, float]:
        """One SAC update. ``aux_loss`` is added to the critic loss and ``aux_opt`` steps with the
        critic: PEARL's encoder learns through the Bellman error (its z in ``batch.enc`` carries
        gradients) plus its KL. The policy always sees the encodings detached."""
        alpha = self.alpha
        target = critic_target(
            batch, self.policy, self.target_critic, alpha, self.gamma, self.reward_scale, self.symlog_rewards
        )
        c_loss, stats = critic_loss(batch, self.critic, target, self.critic_channel_power)
        check_finite("sac/critic_loss", c_loss)
        total = c_loss if aux_loss is None else c_loss + aux_loss
        if aux_loss is not None:
            check_finite("sac/aux_loss", aux_loss)
        self.critic_opt.zero_grad(set_to_none=True)
        if aux_opt is not None:
            aux_opt.zero_grad(set_to_none=True)
        total.backward()
        self.critic_opt.step()
        if aux_opt is not None:
            aux_opt.step()
        batch = dataclasses.replace(batch, enc=batch.enc.detach(), next_enc=batch.next_enc.detach())

        for p in self.critic.parameters():  # the policy step must not move the critic
            p.requires_grad_(False)
        p_loss, logp, p_stats = policy_loss(batch, self.policy, self.critic, alpha)
        for p in self.critic.parameters():
            p.requires_grad_(True)
        check_finite("sac/policy_loss", p_loss)
        stats.update(p_stats)
        loss = p_loss
        if self.learn_alpha:
            # one backward for both: the policy loss sees alpha detached and the temperature loss
            # log pi detached, so each optimiser gets exactly its own loss's gradient
            a_loss, a_stats = alpha_loss(self.log_alpha, logp, self.target_entropy)
            check_finite("sac/alpha_loss", a_loss)
            stats.update(a_stats)
            loss = p_loss + a_loss
            self.alpha_opt.zero_grad(set_to_none=True)
        self.policy_opt.zero_grad(set_to_none=True)
        loss.backward()
        self.policy_opt.step()
        if self.learn_alpha:
            self.alpha_opt.step()
        polyak_update(self.critic, self.target_critic, self.tau)
        return stats


def sac_trainer_from_config(sac_cfg, policy: Policy, critic: EnsembleCritic, action_dim: int) -> SACTrainer:
    """A SACTrainer with the hyperparameters of a ``SACConfig``."""
    return SACTrainer(
        policy,
        critic,
        action_dim=action_dim,
        lr=sac_cfg.lr,
        gamma=sac_cfg.gamma,
        tau=sac_cfg.tau,
        reward_scale=sac_cfg.reward_scale,
        symlog_rewards=sac_cfg.symlog_rewards,
        critic_channel_power=sac_cfg.critic_channel_power,
        target_entropy_factor=sac_cfg.target_entropy_factor,
        init_alpha=sac_cfg.init_alpha,
        learn_alpha=sac_cfg.learn_alpha,
    )
