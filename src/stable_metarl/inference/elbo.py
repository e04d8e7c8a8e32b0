"""The STABLE ELBO loss (SPEC §4, the report's §3.3).

    sum_{c,k} q(c,k|tau) [ L_dec(c, z^(c,k)) + alpha_KL KL(q(z|tau,c,k) || p(z|c,k)) ]
        + beta_KL KL(q(c,k|tau) || Uniform)

(c, k) is enumerated exactly; z^(c,k) is one reparameterised sample per component.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import torch

from stable_metarl.inference.decoder import TransitionDecoder
from stable_metarl.inference.encoder import Posterior
from stable_metarl.utils.symlog import symlog


def gaussian_kl(mean_q: torch.Tensor, var_q: torch.Tensor, mean_p: torch.Tensor, var_p: torch.Tensor) -> torch.Tensor:
    """KL(N(mean_q, diag var_q) || N(mean_p, diag var_p)), summed over the last axis."""
    return 0.5 * (torch.log(var_p / var_q) + (var_q + (mean_q - mean_p) ** 2) / var_p - 1.0).sum(-1)


def categorical_kl_to_uniform(probs: torch.Tensor) -> torch.Tensor:
    """KL(q || Uniform) over the flattened trailing (C, K) axes: sum q log q + log(CK)."""
    flat = probs.flatten(-2)
    return (flat * torch.log(flat.clamp_min(1e-12))).sum(-1) + math.log(flat.shape[-1])


@dataclass
class DecodeTargets:
    """The transitions to reconstruct for every window: (B, D, ...) with a validity mask (B, D)."""

    s: torch.Tensor
    a: torch.Tensor
    r: torch.Tensor
    s_next: torch.Tensor
    mask: torch.Tensor


def elbo_loss(
    posterior: Posterior,
    prior_means: torch.Tensor,
    prior_vars: torch.Tensor,
    decoder: TransitionDecoder,
    targets: DecodeTargets,
    *,
    alpha_kl: float,
    beta_kl: float,
    scale: float = 1.0,
    noise: torch.Tensor | None = None,
    objective: str = "elbo",
    symlog_rewards: bool = False,
    state_weight: float = 1.0,
    channel_balance: float = 0.0,
) -> tuple[torch.Tensor, dict[str, float]]:
    """Returns the mean loss over the batch and diagnostics.

    ``scale`` multiplies states and rewards before the squared errors (keeps Toy1D's rewards of
    up to 25 from dominating the KL terms). ``noise`` (B, C, K, n) fixes the reparameterisation.
    ``symlog_rewards``: the reward decoder's target is sign(r) log(1 + |r|) (``symlog``).
    ``state_weight`` multiplies the state decoder's squared error: where the tasks differ only in
    their rewards (cheetah-vel), the next state says nothing about the task, and its large error
    would otherwise decide the mixture's responsibilities and what z encodes.
    ``channel_balance`` weighs KL(u || Uniform) of the batch's channel usage u (the mean of q(c)
    over its windows). The per-window KL to uniform asks each window to be unsure; this asks every
    channel to be used, so that one channel cannot take every task family once its decoder fits
    them all (the policy then reads one family's z as the other's).
    """
    B, C, K, n = posterior.means.shape
    eps = torch.randn_like(posterior.means) if noise is None else noise
    z = posterior.means + posterior.vars.sqrt() * eps  # (B, C, K, n)
    D = targets.r.shape[1]
    onehot = torch.eye(C, dtype=z.dtype, device=z.device)  # (C, C)
    # broadcast to (B, C, K, D, .)
    expand = lambda x: x[:, None, None].expand(B, C, K, *x.shape[1:])  # noqa: E731
    s, a, s_next = expand(targets.s), expand(targets.a), expand(targets.s_next)
    c_in = onehot[None, :, None, None, :].expand(B, C, K, D, C)
    z_in = z[:, :, :, None, :].expand(B, C, K, D, n)
    pred_s, pred_r = decoder(s, a, c_in, z_in)
    r_target = symlog(targets.r) if symlog_rewards else targets.r
    state_err = 0.5 * ((scale * (pred_s - s_next)) ** 2).sum(-1)
    reward_err = 0.5 * (scale * (pred_r - expand(r_target))) ** 2
    mask = targets.mask[:, None, None, :].to(state_err.dtype)
    masked_mean = lambda e: (e * mask).sum(-1) / mask.sum(-1).clamp_min(1.0)  # noqa: E731  (B, C, K)
    dec = masked_mean(state_weight * state_err + reward_err)
    kl_z = gaussian_kl(posterior.means, posterior.vars, prior_means[None], prior_vars[None])  # (B, C, K)
    per_component = dec + alpha_kl * kl_z  # (B, C, K)
    elbo_term = (posterior.probs * per_component).sum((-1, -2))
    # log q(k) - D loss_k: the log-weight of component k given the D decoded transitions
    D_eff = mask.sum(-1).clamp_min(1.0).flatten()  # (B,)
    log_q = torch.log(posterior.probs.clamp_min(1e-12)).flatten(1)
    log_w = log_q - D_eff[:, None] * per_component.flatten(1)
    if objective == "elbo":
        per_window = elbo_term
    elif objective in ("marginal", "both"):
        # -log sum_k q(k) exp(-D loss_k) / D: the decoded transitions' likelihood under the
        # mixture. Its gradient on the cluster logits is (q(k) - responsibility(k)) / D, which
        # stays nonzero when a confident posterior holds the wrong component (the ELBO's,
        # q(k) (loss_k - mean), vanishes as q saturates).
        per_window = -torch.logsumexp(log_w, dim=-1) / D_eff
        if objective == "both":  # plus the ELBO's strong push to commit
            per_window = per_window + elbo_term
    elif objective == "em":
        # EM: responsibilities r = q exp(-D loss) / Z (no gradient) weight the components'
        # losses, and the cluster logits learn r by cross-entropy at full weight, as a supervised
        # classifier would (the marginal's 1/D left that signal too weak to shape the GRU next
        # to the reconstruction gradients)
        resp = torch.softmax(log_w, dim=-1).detach()
        per_window = (resp * per_component.flatten(1)).sum(-1) - (resp * log_q).sum(-1)
    else:
        raise ValueError(f"encoder.objective={objective!r}: expected 'elbo', 'marginal', 'both' or 'em'")
    kl_cat = categorical_kl_to_uniform(posterior.probs)
    loss = (per_window + beta_kl * kl_cat).mean()
    usage_kl = None
    if C > 1:
        usage = posterior.probs.sum(-1).mean(0)  # (C,)
        usage_kl = (usage * torch.log(usage.clamp_min(1e-12))).sum() + math.log(C)
        if channel_balance > 0:
            loss = loss + channel_balance * usage_kl
    stats = {
        "elbo/loss": loss.item(),
        "elbo/reconstruction": (posterior.probs * dec).sum((-1, -2)).mean().item(),
        "elbo/state_error": (posterior.probs * masked_mean(state_err)).sum((-1, -2)).mean().item(),
        "elbo/reward_error": (posterior.probs * masked_mean(reward_err)).sum((-1, -2)).mean().item(),
        "elbo/kl_z": (posterior.probs * kl_z).sum((-1, -2)).mean().item(),
        "elbo/kl_cluster": kl_cat.mean().item(),
    }
    if usage_kl is not None:
        stats["elbo/channel_usage_kl"] = usage_kl.item()
    return loss, stats
