"""ELBO training of STABLE's encoder, prior and decoders on windows of the episodic replay (SPEC §4).

Beside ``SACTrainer``: it owns the inference optimiser, draws the ELBO batch (episodes, the
times whose context is encoded, and the steps the decoders reconstruct) and takes one step.
"""

from __future__ import annotations

import torch

from stable_metarl.config import EncoderConfig
from stable_metarl.inference import DecodeTargets, elbo_loss
from stable_metarl.replay import EpisodicReplay
from stable_metarl.sac.trainer import check_finite, make_adam


class ElboTrainer:
    def __init__(self, agent, cfg: EncoderConfig) -> None:
        self.agent, self.cfg = agent, cfg
        params = [*agent.encoder.parameters(), *agent.decoder.parameters(), *agent.prior.parameters()]
        self.opt = make_adam(params, cfg.lr)

    def set_progress(self, progress: float) -> None:
        """Sets the lr for a point of training, 0 (first epoch) to 1 (last): ``lr * lr_decay**progress``.
        A fine posterior late in training needs smaller steps than finding the task early does."""
        lr = self.cfg.lr * self.cfg.lr_decay ** min(max(progress, 0.0), 1.0)
        for group in self.opt.param_groups:
            group["lr"] = lr

    def decode_targets(self, replay: EpisodicReplay, rows: torch.Tensor, times: torch.Tensor) -> DecodeTargets:
        """Transitions the decoders reconstruct for the context ending at step ``times`` (inclusive)."""
        T, mode = self.cfg.window, self.cfg.decode
        if mode == "last":
            idx = times[:, None]
        elif mode == "window":
            idx = times[:, None] + torch.arange(-T + 1, 1)[None]
        elif mode == "episode":  # any step of the episode so far (stationary tasks)
            frac = torch.rand(times.shape[0], T)
            idx = (frac * (times[:, None] + 1).float()).long()
        elif mode == "trajectory":  # any step of the whole episode, past or future (VariBAD)
            idx = torch.randint(0, replay.horizon, (times.shape[0], T))
        elif mode == "mixed":  # the last T // 2 steps, and the rest from anywhere in the episode:
            # the recent steps pin the belief to the rewards where the agent is, the others keep
            # it explaining the whole path (which carries the goal's direction)
            recent = T // 2
            idx = torch.cat(
                [
                    torch.randint(0, replay.horizon, (times.shape[0], T - recent)),
                    times[:, None] + torch.arange(-recent + 1, 1)[None],
                ],
                dim=1,
            )
        else:  # "segment": any step, past or future, while the same task was active (non-stationary)
            idx = replay.segment_steps(rows, times, T)
        valid = idx >= 0
        return DecodeTargets(*replay.steps(rows[:, None].expand_as(idx), idx.clamp_min(0)), valid)

    def step(self, replay: EpisodicReplay) -> dict[str, float]:
        """One ELBO step; raises NonFiniteLossError on a NaN/inf loss."""
        cfg = self.cfg
        per_episode = 1 if cfg.context == "window" else cfg.times_per_episode
        n_rows = max(1, cfg.batch_size // per_episode)
        rows = torch.randint(0, replay.size, (n_rows,))
        times = torch.randint(0, replay.horizon, (n_rows, per_episode))
        posterior = self.agent.posterior_at(replay, rows, times + 1).flatten()  # context up to and including t
        prior_means, prior_vars = self.agent.prior()
        loss, stats = elbo_loss(
            posterior,
            prior_means,
            prior_vars,
            self.agent.decoder,
            self.decode_targets(replay, rows.repeat_interleave(per_episode), times.reshape(-1)),
            alpha_kl=cfg.alpha_kl,
            beta_kl=cfg.beta_kl,
            scale=cfg.reward_loss_scale,
            objective=cfg.objective,
            symlog_rewards=cfg.symlog_rewards,
            state_weight=cfg.state_loss_weight,
            channel_balance=cfg.channel_balance,
        )
        check_finite("elbo/loss", loss)
        self.opt.zero_grad(set_to_none=True)
        loss.backward()
        self.opt.step()
        return stats
