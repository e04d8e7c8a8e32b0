"""The STABLE agent's networks: encoder, prior and decoders (trained by ``ElboTrainer``), and SAC
on the detached task encoding (``SACTrainer``). The agent acts, gives the collector its belief
and encodes stored contexts; the training loop lives in ``algorithms/stable.py``.

The trivial group gives the TIGR/CEMRL-style agent with exactly this code.
"""

from __future__ import annotations

import torch
from torch import nn

from stable_metarl.config import ExperimentConfig
from stable_metarl.envs.task import EnvSymmetry
from stable_metarl.inference import MixtureEncoder, Posterior, SymmetricPrior, TaskRepresentation, TransitionDecoder
from stable_metarl.inference.belief import InferredBelief, OracleBelief
from stable_metarl.replay import EpisodicReplay
from stable_metarl.sac import EnsembleCritic, Policy
from stable_metarl.sac.trainer import sac_trainer_from_config
from stable_metarl.spaces import build_spaces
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
            reward_slope_scale=enc.reward_slope_scale,
            reward_slope_min_step=enc.reward_slope_min_step,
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
            component_temperature=cfg.train.component_temperature,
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
        channels = enc.num_channels if sac.critic_per_channel else 1
        critic = EnsembleCritic(sac_spaces, encoding, sac.hidden, sac.layers, channels=channels)
        self.sac = sac_trainer_from_config(sac, policy, critic, self.spaces.action.dim)

    @property
    def policy(self) -> Policy:
        return self.sac.policy

    @property
    def encodings_fixed(self) -> bool:
        """Oracle encodings are the true task: the collector's values are final, never relabeled."""
        return self.task_rep.mode == "oracle"

    @property
    def encoding_dim(self) -> int:
        return self.task_rep.dim

    @property
    def noise_dim(self) -> int:
        return self.task_rep.noise_dim

    # ------------------------------------------------------------------ acting
    def belief(self, batched_env) -> InferredBelief | OracleBelief:
        """What the collector tracks in ``batched_env``'s episodes."""
        if self.encodings_fixed:
            return OracleBelief(self.task_rep, batched_env)
        enc = self.cfg.encoder
        return InferredBelief(self.encoder, self.task_rep, context=enc.context, window=enc.window)

    @torch.no_grad()
    def act(self, obs: torch.Tensor, enc: torch.Tensor, *, deterministic: bool) -> torch.Tensor:
        action, _ = self.policy(obs, enc, deterministic=deterministic)
        return action

    # ------------------------------------------------------------------ inference on stored episodes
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

    # ------------------------------------------------------------------ encodings of stored contexts (relabeling)
    @torch.no_grad()
    def encodings_at(self, replay: EpisodicReplay, rows: torch.Tensor, times: torch.Tensor) -> torch.Tensor:
        """Detached task encodings (N, M, E) with each episode's own latent-sampling noise."""
        post = self.posterior_at(replay, rows, times).flatten()
        noise = replay.episode_noise(rows).repeat_interleave(times.shape[1], dim=0)
        return self.task_rep(post, noise).reshape(*times.shape, -1)
