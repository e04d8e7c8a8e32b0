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
    Posterior,
    SymmetricPrior,
    TaskRepresentation,
    TransitionDecoder,
    build_spaces,
    elbo_loss,
)
from stable_metarl.replay import EpisodicReplay
from stable_metarl.sac import EnsembleCritic, Policy, SACBatch
from stable_metarl.sac.trainer import check_finite, make_adam, sac_trainer_from_config
from stable_metarl.symmetry import Representation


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
        self.encoder = MixtureEncoder(
            self.spaces,
            enc.hidden,
            state_scale=enc.state_input_scale,
            reward_scale=enc.reward_input_scale,
            reward_change_scale=enc.reward_change_scale,
            tie_orbits=enc.tie_orbits,
            input_layers=enc.input_layers,
            reward_gradient_scale=enc.reward_gradient_scale,
        )
        self.prior = SymmetricPrior(
            self.spaces, sigma=enc.prior_sigma, grid_range=enc.prior_range, learn=enc.learn_prior
        )
        self.decoder = TransitionDecoder(
            self.spaces,
            enc.decoder_hidden,
            state_scale=enc.state_input_scale if enc.scale_decoder else 1.0,
            reward_scale=enc.reward_input_scale if enc.scale_decoder else 1.0,
        )
        self.task_rep = TaskRepresentation(
            self.spaces,
            cfg.train.policy_input,
            grid_resolution=cfg.train.grid_resolution,
            grid_range=cfg.train.grid_range,
            grid_smoothing=cfg.train.grid_smoothing,
            confidence=cfg.train.sample_confidence,
            channel_slots=cfg.train.channel_slots,
            oracle_scale=cfg.train.oracle_scale,
            latent_noise=cfg.train.latent_noise,
        )
        sac_spaces, encoding = self.spaces, self.task_rep.rep
        if not sac.equivariant:  # ablation: the same encodings into plain policy and critics
            sac_spaces = build_spaces(
                symmetry,
                latent_dim=enc.latent_dim,
                num_clusters=enc.num_clusters,
                num_channels=enc.num_channels,
                equivariant=False,
            )
            encoding = Representation.trivial(sac_spaces.group, encoding.dim)
        policy = Policy(sac_spaces, encoding, sac.hidden, sac.layers)
        critic = EnsembleCritic(sac_spaces, encoding, sac.hidden, sac.layers)
        self.sac = sac_trainer_from_config(sac, policy, critic, self.spaces.action.dim)
        self.inference_opt = make_adam(
            list(self.encoder.parameters()) + list(self.decoder.parameters()) + list(self.prior.parameters()), enc.lr
        )

    @property
    def policy(self) -> Policy:
        return self.sac.policy

    @property
    def encodings_fixed(self) -> bool:
        """Oracle encodings are the true task: the collector's values are final, never relabeled."""
        return self.task_rep.mode == "oracle"

    # ------------------------------------------------------------------ acting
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
        elif mode == "episode":  # any step of the episode so far (stationary tasks)
            frac = torch.rand(times.shape[0], T)
            idx = (frac * (times[:, None] + 1).float()).long()
        elif mode == "trajectory":  # any step of the whole episode, past or future (VariBAD)
            idx = torch.randint(0, replay.horizon, (times.shape[0], T))
        else:  # "segment": any step, past or future, while the same task was active (non-stationary)
            idx = self._same_segment_steps(replay, rows, times, T)
        r = rows[:, None].expand_as(idx)
        valid = idx >= 0
        t = idx.clamp_min(0)
        return DecodeTargets(replay.obs[r, t], replay.act[r, t], replay.rew[r, t], replay.next_obs[r, t], valid)

    @staticmethod
    def _same_segment_steps(replay: EpisodicReplay, rows: torch.Tensor, times: torch.Tensor, n: int) -> torch.Tensor:
        """Up to n random steps of each row's episode in the segment of step ``times`` (-1: none).

        Draws 4n candidates and keeps those in the segment: with 600-step episodes of three
        200-step tasks about 21 of 64 qualify, and the mask covers any shortfall."""
        cand = torch.randint(0, replay.horizon, (times.shape[0], 4 * n))
        # index only the steps needed (a per-ELBO-step copy of whole (N, H) rows was the cost)
        same = replay.segment[rows[:, None], cand] == replay.segment[rows, times][:, None]
        first = torch.argsort((~same).to(torch.int8), dim=1, stable=True)[:, :n]  # qualifying ones first
        return torch.where(torch.gather(same, 1, first), torch.gather(cand, 1, first), -1)

    def posterior_at(self, replay: EpisodicReplay, rows: torch.Tensor, times: torch.Tensor) -> Posterior:
        """q(c, k, z | context before step t) for rows (N,) and times (N, M): leading axes (N, M).

        context="window": the last T transitions; context="episode": all transitions since the
        episode start, one GRU pass per row serving all M times.
        """
        N, M = times.shape
        if self.cfg.encoder.context == "window":
            windows = replay.windows(rows.repeat_interleave(M), times.reshape(-1), self.cfg.encoder.window)
            post = self.encoder(windows)
            C, K, n = post.means.shape[-3:]
            return Posterior(
                post.probs.reshape(N, M, C, K), post.means.reshape(N, M, C, K, n), post.vars.reshape(N, M, C, K, n)
            )
        length = max(int(times.max()), 1)
        steps = torch.arange(length)[None].expand(N, length)
        sequences = replay.transitions(rows[:, None].expand(N, length), steps)
        return self.encoder.heads(self.encoder.states_at(sequences, times))

    def elbo_step(self, replay: EpisodicReplay) -> dict[str, float]:
        enc = self.cfg.encoder
        per_episode = 1 if enc.context == "window" else enc.times_per_episode
        n_rows = max(1, enc.batch_size // per_episode)
        rows = torch.randint(0, replay.size, (n_rows,))
        times = torch.randint(0, replay.horizon, (n_rows, per_episode))
        posterior = self.posterior_at(replay, rows, times + 1).flatten()  # context up to and including step t
        prior_means, prior_vars = self.prior()
        loss, stats = elbo_loss(
            posterior,
            prior_means,
            prior_vars,
            self.decoder,
            self.decode_targets(replay, rows.repeat_interleave(per_episode), times.reshape(-1)),
            alpha_kl=enc.alpha_kl,
            beta_kl=enc.beta_kl,
            scale=enc.reward_loss_scale,
            objective=enc.objective,
            symlog_rewards=enc.symlog_rewards,
        )
        check_finite("elbo/loss", loss)
        self.inference_opt.zero_grad(set_to_none=True)
        loss.backward()
        self.inference_opt.step()
        return stats

    # ------------------------------------------------------------------ relabeling and SAC
    @torch.no_grad()
    def encodings_at(self, replay: EpisodicReplay, rows: torch.Tensor, times: torch.Tensor) -> torch.Tensor:
        """Detached task encodings (N, M, E) with each episode's own latent-sampling noise."""
        post = self.posterior_at(replay, rows, times).flatten()
        noise = replay.noise[rows].repeat_interleave(times.shape[1], dim=0)
        return self.task_rep(post, noise).reshape(*times.shape, -1)

    @torch.no_grad()
    def relabel_buffer(self, replay: EpisodicReplay, chunk_rows: int = 64) -> None:
        """Re-encode every stored step with the current encoder (CEMRL/STABLE relabeling)."""
        if self.encodings_fixed:
            return
        self.encoder.eval()
        H = replay.horizon
        for i in range(0, replay.size, chunk_rows):
            rows = torch.arange(i, min(i + chunk_rows, replay.size))
            times = torch.arange(H + 1)[None].expand(rows.shape[0], H + 1)
            replay.enc[rows] = self.encodings_at(replay, rows, times)
        self.encoder.train()

    def sac_batch(self, replay: EpisodicReplay) -> SACBatch:
        rows, times = replay.sample_index(self.cfg.sac.batch_size)
        if self.cfg.train.relabel != "batch" or self.encodings_fixed:  # relabeled, or "none": as collected
            enc, next_enc = replay.enc[rows, times], replay.enc[rows, times + 1]
        else:  # TIGR: encode this batch's contexts on the fly
            both = self.encodings_at(replay, rows, torch.stack([times, times + 1], dim=1))
            enc, next_enc = both[:, 0], both[:, 1]
        return SACBatch(
            replay.obs[rows, times],
            replay.act[rows, times],
            replay.rew[rows, times],
            replay.next_obs[rows, times],
            torch.zeros(rows.shape[0]),  # toy and MuJoCo meta-tasks truncate, never terminate
            enc,
            next_enc,
        )
