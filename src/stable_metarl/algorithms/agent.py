"""The STABLE agent: encoder + prior + decoders (trained by the ELBO) and SAC on the detached encoding.

The trivial group gives the TIGR/CEMRL-style agent with exactly this code.
"""

from __future__ import annotations

import torch
from torch import nn

from stable_metarl.config import ExperimentConfig
from stable_metarl.envs.task import EnvSymmetry
from stable_metarl.inference import (
    DecodeTargets,
    MixtureEncoder,
    SymmetricPrior,
    TaskRepresentation,
    TransitionDecoder,
    build_spaces,
    elbo_loss,
)
from stable_metarl.replay import EpisodicReplay
from stable_metarl.sac import EnsembleCritic, Policy, SACBatch, SACTrainer
from stable_metarl.sac.trainer import check_finite, make_adam


class StableAgent(nn.Module):
    def __init__(self, cfg: ExperimentConfig, symmetry: EnvSymmetry) -> None:
        super().__init__()
        enc, sac = cfg.encoder, cfg.sac
        self.cfg = cfg
        self.spaces = build_spaces(
            symmetry,
            latent_dim=enc.latent_dim,
            num_clusters=enc.num_clusters,
            num_channels=enc.num_channels,
            equivariant=cfg.env.group == "declared",
        )
        self.encoder = MixtureEncoder(self.spaces, enc.hidden)
        self.prior = SymmetricPrior(
            self.spaces, sigma=enc.prior_sigma, grid_range=enc.prior_range, learn=enc.learn_prior
        )
        self.decoder = TransitionDecoder(self.spaces, enc.decoder_hidden)
        self.task_rep = TaskRepresentation(
            self.spaces,
            cfg.train.policy_input,
            grid_resolution=cfg.train.grid_resolution,
            grid_range=cfg.train.grid_range,
        )
        policy = Policy(self.spaces, self.task_rep.rep, sac.hidden, sac.layers)
        critic = EnsembleCritic(self.spaces, self.task_rep.rep, sac.hidden, sac.layers)
        self.sac = SACTrainer(
            policy,
            critic,
            action_dim=self.spaces.action.dim,
            lr=sac.lr,
            gamma=sac.gamma,
            tau=sac.tau,
            reward_scale=sac.reward_scale,
            target_entropy_factor=sac.target_entropy_factor,
            init_alpha=sac.init_alpha,
            learn_alpha=sac.learn_alpha,
        )
        self.inference_opt = make_adam(
            list(self.encoder.parameters()) + list(self.decoder.parameters()) + list(self.prior.parameters()), enc.lr
        )

    @property
    def policy(self) -> Policy:
        return self.sac.policy

    # ------------------------------------------------------------------ acting
    @torch.no_grad()
    def encode(self, windows: torch.Tensor, noise: torch.Tensor | None = None) -> torch.Tensor:
        """Context windows (B, T, D_tr) -> detached task encoding (B, E); ``noise`` (B, noise_dim)
        is the episode's latent-sampling noise."""
        return self.task_rep(self.encoder(windows), noise)

    @torch.no_grad()
    def act(self, obs: torch.Tensor, enc: torch.Tensor, *, deterministic: bool) -> torch.Tensor:
        action, _ = self.policy(obs, enc, deterministic=deterministic)
        return action

    # ------------------------------------------------------------------ inference training
    def decode_targets(self, replay: EpisodicReplay, rows: torch.Tensor, times: torch.Tensor) -> DecodeTargets:
        """Transitions the decoders reconstruct for the window ending at step ``times`` (inclusive)."""
        T, mode = self.cfg.encoder.window, self.cfg.encoder.decode
        if mode == "last":
            idx = times[:, None]
        elif mode == "window":
            idx = times[:, None] + torch.arange(-T + 1, 1)[None]
        else:  # "episode": any step of the episode so far (stationary tasks)
            frac = torch.rand(times.shape[0], T)
            idx = (frac * (times[:, None] + 1).float()).long()
        r = rows[:, None].expand_as(idx)
        valid = idx >= 0
        t = idx.clamp_min(0)
        return DecodeTargets(replay.obs[r, t], replay.act[r, t], replay.rew[r, t], replay.next_obs[r, t], valid)

    def elbo_step(self, replay: EpisodicReplay) -> dict[str, float]:
        n = self.cfg.encoder.batch_size
        rows, times = replay.sample_index(n)
        windows = replay.windows(rows, times + 1, self.cfg.encoder.window)
        posterior = self.encoder(windows)
        prior_means, prior_vars = self.prior()
        loss, stats = elbo_loss(
            posterior,
            prior_means,
            prior_vars,
            self.decoder,
            self.decode_targets(replay, rows, times),
            alpha_kl=self.cfg.encoder.alpha_kl,
            beta_kl=self.cfg.encoder.beta_kl,
            scale=self.cfg.encoder.reward_loss_scale,
        )
        check_finite("elbo/loss", loss)
        self.inference_opt.zero_grad(set_to_none=True)
        loss.backward()
        self.inference_opt.step()
        return stats

    # ------------------------------------------------------------------ relabeling and SAC
    @torch.no_grad()
    def relabel_buffer(self, replay: EpisodicReplay, chunk: int = 8192) -> None:
        """Re-encode every stored step with the current encoder (CEMRL/STABLE relabeling)."""
        self.encoder.eval()
        H, T = replay.horizon, self.cfg.encoder.window
        rows = torch.arange(replay.size).repeat_interleave(H + 1)
        ends = torch.arange(H + 1).repeat(replay.size)
        out = torch.empty(rows.shape[0], replay.enc_dim)
        for i in range(0, rows.shape[0], chunk):
            r = rows[i : i + chunk]
            out[i : i + chunk] = self.encode(replay.windows(r, ends[i : i + chunk], T), replay.noise[r])
        replay.enc[: replay.size] = out.reshape(replay.size, H + 1, -1)
        self.encoder.train()

    def sac_batch(self, replay: EpisodicReplay) -> SACBatch:
        rows, times = replay.sample_index(self.cfg.sac.batch_size)
        if self.cfg.train.relabel == "buffer":
            enc, next_enc = replay.enc[rows, times], replay.enc[rows, times + 1]
        else:  # TIGR: encode this batch's windows on the fly
            T = self.cfg.encoder.window
            windows = torch.cat([replay.windows(rows, times, T), replay.windows(rows, times + 1, T)])
            both = self.encode(windows, replay.noise[rows].repeat(2, 1))
            enc, next_enc = both.chunk(2)
        return SACBatch(
            replay.obs[rows, times],
            replay.act[rows, times],
            replay.rew[rows, times],
            replay.next_obs[rows, times],
            torch.zeros(rows.shape[0]),  # toy and MuJoCo meta-tasks truncate, never terminate
            enc,
            next_enc,
        )
