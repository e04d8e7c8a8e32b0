"""Equivariant Soft Actor-Critic."""

from stable_metarl.sac.losses import SACBatch, alpha_loss, critic_loss, critic_target, policy_loss, polyak_update
from stable_metarl.sac.networks import EnsembleCritic, Policy, encoding_channel
from stable_metarl.sac.trainer import NonFiniteLossError, SACTrainer

__all__ = [
    "EnsembleCritic",
    "NonFiniteLossError",
    "Policy",
    "SACBatch",
    "SACTrainer",
    "alpha_loss",
    "critic_loss",
    "critic_target",
    "encoding_channel",
    "policy_loss",
    "polyak_update",
]
