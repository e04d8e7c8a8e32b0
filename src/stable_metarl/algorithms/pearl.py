"""PEARL (Rakelly et al. 2019), the off-policy meta-RL baseline STABLE is measured against (SPEC §6).

A per-transition MLP maps (s, a, r, s') to a Gaussian factor over z; the posterior is the product
of the factors and the prior N(0, I) (so an empty context gives the prior). The encoder learns
only through the critic's Bellman error plus a KL to N(0, I); the policy sees z detached. Plain
(non-equivariant) networks and this library's SAC, replay and run directory.

Evaluation, reported separately (``eval/<split>_score`` is the zero-shot one, comparable to STABLE):
- zero-shot: one episode; z is the posterior mean of the transitions seen so far in it;
- PEARL's protocol: ``exploration_episodes`` episodes with z sampled (first from the prior, then
  from the posterior of what was seen), then the scored episode with the posterior mean of all of
  them (``eval/<split>_protocol_score``).
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import torch
from torch import nn

from stable_metarl.algorithms.experiment import EpochTimer, ExperimentBase, on_device
from stable_metarl.collection import Readout, Rollout, rollout
from stable_metarl.config import ExperimentConfig
from stable_metarl.eval.evaluator import rollout_results
from stable_metarl.replay.transition import TransitionLayout
from stable_metarl.sac import EnsembleCritic, Policy, SACBatch
from stable_metarl.sac.trainer import make_adam, sac_trainer_from_config
from stable_metarl.spaces import build_spaces
from stable_metarl.symmetry import Representation


class PearlEncoder(nn.Module):
    """(s, a, r, s') -> Gaussian factor (mean, var) of z; ``posterior`` multiplies the factors."""

    def __init__(
        self, layout: TransitionLayout, latent_dim: int, hidden: int, layers: int, *, state_scale, reward_scale
    ) -> None:
        super().__init__()
        self.layout = layout
        dims = [layout.core_dim] + [hidden] * layers
        mods: list[nn.Module] = []
        for a, b in zip(dims[:-1], dims[1:], strict=True):
            mods += [nn.Linear(a, b), nn.ReLU()]
        self.net = nn.Sequential(*mods, nn.Linear(dims[-1], 2 * latent_dim))
        scale = layout.per_field(state=state_scale, action=1.0, reward=reward_scale, mask=1.0, reward_change=1.0)
        self.register_buffer("input_scale", scale[: layout.core_dim].clone())
        self.latent_dim = latent_dim

    def factors(self, transitions: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """Core transitions (s, a, r, s') (..., core_dim) -> mean, var (..., n)."""
        out = self.net(transitions * self.input_scale)
        mean, pre_var = out.split(self.latent_dim, dim=-1)
        return mean, nn.functional.softplus(pre_var).clamp_min(1e-7)

    def posterior(self, transitions: torch.Tensor, mask: torch.Tensor | None = None):
        """q(z | context) for contexts (M, N, D) with optional mask (M, N): mean, var (M, n)."""
        mean, var = self.factors(transitions)
        weight = 1.0 / var if mask is None else mask[..., None] / var
        precision = 1.0 + weight.sum(-2)  # the prior N(0, I) is one factor
        post_var = 1.0 / precision
        return post_var * (weight * mean).sum(-2), post_var


def kl_to_standard_normal(mean: torch.Tensor, var: torch.Tensor) -> torch.Tensor:
    """KL(N(mean, var) || N(0, I)) summed over the last axis."""
    return 0.5 * (var + mean**2 - 1.0 - torch.log(var)).sum(-1)


class PearlAgent(nn.Module):
    def __init__(self, cfg: ExperimentConfig, symmetry) -> None:
        super().__init__()
        p, sac, enc = cfg.pearl, cfg.sac, cfg.encoder
        self.cfg = cfg
        self.spaces = build_spaces(symmetry, latent_dim=p.latent_dim, num_clusters=1, num_channels=1, equivariant=False)
        a = self.spaces.action.dim
        self.encoder = PearlEncoder(
            self.spaces.layout,
            p.latent_dim,
            p.hidden,
            p.layers,
            state_scale=enc.state_input_scale,
            reward_scale=enc.reward_input_scale,
        )
        encoding = Representation.trivial(self.spaces.group, p.latent_dim)
        self.sac = sac_trainer_from_config(
            replace(sac, critic_channel_power=0.0),  # PEARL's z names no task channel
            Policy(self.spaces, encoding, sac.hidden, sac.layers),
            EnsembleCritic(self.spaces, encoding, sac.hidden, sac.layers),
            a,
        )
        self.encoder_opt = make_adam(self.encoder.parameters(), p.lr)

    @torch.no_grad()
    def act(self, obs: torch.Tensor, z: torch.Tensor, *, deterministic: bool) -> torch.Tensor:
        action, _ = self.sac.policy(obs, z, deterministic=deterministic)
        return action

    @property
    def encoding_dim(self) -> int:
        return self.encoder.latent_dim

    @property
    def noise_dim(self) -> int:
        return 0  # PEARL draws no per-episode noise that relabeling would need

    def belief(self, batched_env=None, *, z: torch.Tensor | None = None, context=None) -> PearlBelief:
        """With ``z`` (B, n) every episode holds it (PEARL's collection and exploration); without,
        z is the posterior mean of ``context`` (``context_sums`` of earlier episodes) and of the
        episode so far, updated every step. ``batched_env`` is not read (the signature is the
        one the evaluator calls)."""
        return PearlBelief(self.encoder, z=z, context=context)


@dataclass
class PearlState:
    weight_sum: torch.Tensor  # (B, n): sum of the factors' precisions
    weighted_mean_sum: torch.Tensor  # (B, n): sum of precision-weighted means


class PearlBelief:
    """The product of the per-transition Gaussian factors and the prior N(0, I)."""

    def __init__(self, encoder: PearlEncoder, *, z: torch.Tensor | None, context=None) -> None:
        self.encoder, self.z, self.context = encoder, z, context

    def initial(self, batch: int) -> PearlState:
        n = self.encoder.latent_dim
        if self.context is None:
            return PearlState(torch.zeros(batch, n), torch.zeros(batch, n))
        return PearlState(self.context[0].clone(), self.context[1].clone())

    def update(self, state: PearlState, transition: torch.Tensor) -> PearlState:
        mean, var = self.encoder.factors(self.encoder.layout.core(transition))
        return PearlState(state.weight_sum + 1.0 / var, state.weighted_mean_sum + mean / var)

    def encode(self, state: PearlState) -> Readout:
        z = self.z if self.z is not None else posterior_mean(state.weight_sum, state.weighted_mean_sum)
        return Readout(z, torch.ones(z.shape[0], 1), z[:, None])

    def episode_noise(self, state: PearlState) -> torch.Tensor:
        return torch.zeros(state.weight_sum.shape[0], 0)


def posterior_mean(weight_sum: torch.Tensor, weighted_mean_sum: torch.Tensor) -> torch.Tensor:
    """Mean of the product of factors given by their precision and precision-weighted mean sums,
    with the prior N(0, I) as one more factor."""
    return weighted_mean_sum / (1.0 + weight_sum)


def posterior_std(weight_sum: torch.Tensor) -> torch.Tensor:
    """Std of that product."""
    return (1.0 / (1.0 + weight_sum)).sqrt()


def context_sums(agent: PearlAgent, ro: Rollout) -> tuple[torch.Tensor, torch.Tensor]:
    """Precision-weighted sums over every transition of the rollouts: what a belief continues."""
    with torch.no_grad():
        mean, var = agent.encoder.factors(agent.encoder.layout.pack_core(ro.obs, ro.act, ro.rew, ro.next_obs))
    return (1.0 / var).sum(1), (mean / var).sum(1)


class PearlExperiment(ExperimentBase):
    """PEARL's training loop, driven by ``runner.TrainingRun`` like STABLE's."""

    def build_agent(self) -> PearlAgent:
        return PearlAgent(self.cfg, self.env.symmetry)

    def _posterior_of(self, tasks: torch.Tensor):
        steps = self.replay.sample_task_steps(tasks, self.cfg.pearl.context_size)
        return self.agent.encoder.posterior(self.agent.encoder.layout.pack_core(*steps))

    # ------------------------------------------------------------------ one epoch
    @on_device
    def run_epoch(self) -> dict:
        timer = EpochTimer()
        with timer("collect_s"):
            ro = self.collect()
        stats: dict[str, float] = {"train/return": float(ro.returns.mean())}
        if self.updating:
            with timer("sac_s"):
                for _ in range(self.cfg.train.policy_steps):
                    stats |= self.update()
                self.sac_updates += self.cfg.train.policy_steps
        record = self.end_epoch(stats, timer.times)
        if self.evaluation_due:
            record |= self.evaluation_record()
        return record

    def collect(self) -> Rollout:
        """Episodes act on a prior sample of z (exploration data), or, for a share
        ``posterior_fraction`` of the tasks with data, on a posterior sample of their stored steps."""
        tr, p = self.cfg.train, self.cfg.pearl
        pick = self.pick_tasks()
        tasks = [self.train_tasks[i] for i in pick]
        z = torch.randn(len(pick), p.latent_dim)
        pick_t = torch.as_tensor(pick)
        if self.epoch >= tr.initial_epochs:
            counts = self.replay.task_counts(len(self.train_tasks))
            use_post = (torch.rand(len(pick)) < p.posterior_fraction) & (counts[pick_t] > 0)
            if use_post.any():
                with torch.no_grad():
                    mean, var = self._posterior_of(pick_t[use_post])
                z[use_post] = mean + var.sqrt() * torch.randn_like(mean)
        ro = rollout(self.agent, self.agent.belief(z=z), self.collector_env, tasks, deterministic=False)
        self.replay.add(ro.obs, ro.act, ro.rew, ro.next_obs, pick_t, ro.enc)
        self.env_steps += ro.rew.numel()
        return ro

    def update(self) -> dict[str, float]:
        """One SAC update on a meta-batch of tasks, each with z sampled from its own posterior."""
        p, B = self.cfg.pearl, self.cfg.sac.batch_size
        have = self.replay.tasks_with_data()
        M = min(p.meta_batch, B)
        tasks = have[torch.randint(0, have.shape[0], (M,))]
        mean, var = self._posterior_of(tasks)
        z = mean + var.sqrt() * torch.randn_like(mean)  # (M, n), reparameterised: the critic trains it
        per_task = B // M
        obs, act, rew, next_obs = self.replay.sample_task_steps(tasks, per_task)
        z_b = z[:, None].expand(M, per_task, z.shape[-1]).reshape(M * per_task, -1)
        flat = lambda x: x.reshape(M * per_task, *x.shape[2:])  # noqa: E731
        batch = SACBatch(flat(obs), flat(act), flat(rew), flat(next_obs), torch.zeros(M * per_task), z_b, z_b)
        kl = kl_to_standard_normal(mean, var).sum()  # summed over the meta-batch, as in the reference
        stats = self.agent.sac.update(batch, aux_loss=p.kl_weight * kl, aux_opt=self.agent.encoder_opt)
        stats["pearl/kl"] = kl.item() / M
        return stats

    # ------------------------------------------------------------------ evaluation
    def explore(self, env, tasks) -> tuple[torch.Tensor, torch.Tensor]:
        """PEARL's own protocol before the scored episode: ``pearl.exploration_episodes`` episodes,
        each acting on a sample of the posterior so far. Returns the posterior (mean, std)."""
        n = self.cfg.pearl.latent_dim
        ctx = (torch.zeros(len(tasks), n), torch.zeros(len(tasks), n))
        for _ in range(self.cfg.pearl.exploration_episodes):
            z = posterior_mean(*ctx) + posterior_std(ctx[0]) * torch.randn(len(tasks), n)  # posterior sample
            episode = rollout(self.agent, self.agent.belief(z=z), env, tasks, deterministic=True)
            w, wm = context_sums(self.agent, episode)
            ctx = (ctx[0] + w, ctx[1] + wm)
        return posterior_mean(*ctx), posterior_std(ctx[0])

    @on_device
    def evaluate(self) -> tuple[dict, dict[str, Rollout]]:
        """Both protocols on test and OOD tasks; the rollouts returned are the zero-shot ones."""
        results, rollouts = {}, {}
        for split, tasks in self.eval_tasks.items():
            env = self.env.batched(len(tasks))
            mean = self.cfg.train.eval_actions == "mean"  # the scored episodes; exploration keeps the mean
            zero_shot = rollout(self.agent, self.agent.belief(), env, tasks, deterministic=mean)
            final_z, _ = self.explore(env, tasks)
            scored = rollout(self.agent, self.agent.belief(z=final_z), env, tasks, deterministic=mean)
            results[split] = rollout_results(self.env, tasks, zero_shot)
            protocol = rollout_results(self.env, tasks, scored)
            results[split]["protocol_return"] = protocol["return"]
            results[split]["protocol_score"] = protocol["score"]
            results[split]["protocol_scores"] = protocol["scores"]
            results[split]["protocol_returns"] = protocol["returns"]
            rollouts[split] = zero_shot
        return results, rollouts

    # ------------------------------------------------------------------ checkpointing
    def extra_optimizers(self) -> dict:
        return {"encoder_opt": self.agent.encoder_opt}
