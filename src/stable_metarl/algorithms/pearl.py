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

import time

import numpy as np
import torch
from torch import nn

from stable_metarl.algorithms.checkpoint import load_loop_state, loop_state
from stable_metarl.algorithms.collector import Rollout
from stable_metarl.algorithms.stable import finish_epoch, pick_tasks, task_pools
from stable_metarl.config import ExperimentConfig
from stable_metarl.envs import make_env
from stable_metarl.eval.evaluator import rollout_results
from stable_metarl.inference import build_spaces
from stable_metarl.replay import EpisodicReplay
from stable_metarl.sac import EnsembleCritic, Policy, SACBatch
from stable_metarl.sac.trainer import make_adam, sac_trainer_from_config
from stable_metarl.symmetry import Representation


class PearlEncoder(nn.Module):
    """(s, a, r, s') -> Gaussian factor (mean, var) of z; ``posterior`` multiplies the factors."""

    def __init__(
        self, obs_dim: int, act_dim: int, latent_dim: int, hidden: int, layers: int, *, state_scale, reward_scale
    ) -> None:
        super().__init__()
        dims = [2 * obs_dim + act_dim + 1] + [hidden] * layers
        mods: list[nn.Module] = []
        for a, b in zip(dims[:-1], dims[1:], strict=True):
            mods += [nn.Linear(a, b), nn.ReLU()]
        self.net = nn.Sequential(*mods, nn.Linear(dims[-1], 2 * latent_dim))
        scale = [state_scale] * obs_dim + [1.0] * act_dim + [reward_scale] + [state_scale] * obs_dim
        self.register_buffer("input_scale", torch.tensor(scale, dtype=torch.float32))
        self.latent_dim = latent_dim

    def factors(self, transitions: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """(..., 2L + A + 1) -> mean, var (..., n)."""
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


def _pack(obs, act, rew, next_obs) -> torch.Tensor:
    return torch.cat([obs, act, rew[..., None], next_obs], dim=-1)


class PearlAgent(nn.Module):
    def __init__(self, cfg: ExperimentConfig, symmetry) -> None:
        super().__init__()
        p, sac, enc = cfg.pearl, cfg.sac, cfg.encoder
        self.cfg = cfg
        self.spaces = build_spaces(symmetry, latent_dim=p.latent_dim, num_clusters=1, num_channels=1, equivariant=False)
        d, a = self.spaces.state.dim, self.spaces.action.dim
        self.encoder = PearlEncoder(
            d,
            a,
            p.latent_dim,
            p.hidden,
            p.layers,
            state_scale=enc.state_input_scale,
            reward_scale=enc.reward_input_scale,
        )
        encoding = Representation.trivial(self.spaces.group, p.latent_dim)
        self.sac = sac_trainer_from_config(
            sac,
            Policy(self.spaces, encoding, sac.hidden, sac.layers),
            EnsembleCritic(self.spaces, encoding, sac.hidden, sac.layers),
            a,
        )
        self.encoder_opt = make_adam(self.encoder.parameters(), p.lr)

    @torch.no_grad()
    def act(self, obs: torch.Tensor, z: torch.Tensor, *, deterministic: bool) -> torch.Tensor:
        action, _ = self.sac.policy(obs, z, deterministic=deterministic)
        return action


@torch.no_grad()
def pearl_rollout(
    agent: PearlAgent,
    batched_env,
    tasks,
    *,
    deterministic: bool,
    z: torch.Tensor | None = None,
    context: tuple[torch.Tensor, torch.Tensor] | None = None,
) -> Rollout:
    """B episodes in lockstep. With ``z`` (B, n) the episode holds it (PEARL's collection and
    exploration); without, z is the posterior mean of ``context`` (precision-weighted sums
    (B, n) each, from earlier episodes) and of this episode so far, updated every step."""
    batched_env.set_tasks(tasks)
    obs = torch.as_tensor(batched_env.reset(), dtype=torch.float32)
    B, H, n = batched_env.num_envs, batched_env.horizon, agent.encoder.latent_dim
    a_dim = agent.spaces.action.dim
    out = {k: torch.zeros(B, H, obs.shape[1]) for k in ("obs", "next_obs")}
    out_act, out_rew = torch.zeros(B, H, a_dim), torch.zeros(B, H)
    zs = torch.zeros(B, H + 1, n)
    task_index = np.zeros((B, H), dtype=np.int64)
    weight_sum, weighted_mean_sum = context if context is not None else (torch.zeros(B, n), torch.zeros(B, n))
    weight_sum, weighted_mean_sum = weight_sum.clone(), weighted_mean_sum.clone()
    agent.eval()
    for t in range(H + 1):
        z_t = z if z is not None else weighted_mean_sum / (1.0 + weight_sum)
        zs[:, t] = z_t
        if t == H:
            break
        action = agent.act(obs, z_t, deterministic=deterministic)
        task_index[:, t] = batched_env.active_task_index()
        next_obs, rew, _ = batched_env.step(action.numpy().astype(np.float64))
        next_obs = torch.as_tensor(next_obs, dtype=torch.float32)
        rew = torch.as_tensor(rew, dtype=torch.float32)
        out["obs"][:, t], out_act[:, t], out_rew[:, t], out["next_obs"][:, t] = obs, action, rew, next_obs
        mean, var = agent.encoder.factors(_pack(obs, action, rew, next_obs))
        weight_sum += 1.0 / var
        weighted_mean_sum += mean / var
        obs = next_obs
    agent.train()
    return Rollout(
        out["obs"],
        out_act,
        out_rew,
        out["next_obs"],
        zs,
        zs,
        torch.ones(B, H + 1, 1),
        task_index,
        torch.zeros(B, 0),
    )


def context_sums(agent: PearlAgent, ro: Rollout) -> tuple[torch.Tensor, torch.Tensor]:
    """Precision-weighted sums over every transition of the rollouts: what ``pearl_rollout`` continues."""
    with torch.no_grad():
        mean, var = agent.encoder.factors(_pack(ro.obs, ro.act, ro.rew, ro.next_obs))
    return (1.0 / var).sum(1), (mean / var).sum(1)


class PearlExperiment:
    """PEARL's training loop with the interface ``TrainingRun`` drives (run_epoch, evaluate, state)."""

    def __init__(self, cfg: ExperimentConfig) -> None:
        cfg.validate()
        self.cfg = cfg
        tr = cfg.train
        if tr.threads:
            torch.set_num_threads(tr.threads)
        torch.manual_seed(tr.seed)
        self.env = make_env(cfg.env.name)
        self.agent = PearlAgent(cfg, self.env.symmetry)
        self.rng = np.random.default_rng(tr.seed)
        self.train_tasks, self.eval_tasks = task_pools(cfg, self.env)
        self.collector_env = self.env.batched(tr.tasks_per_epoch)
        s = self.agent.spaces
        self.replay = EpisodicReplay(
            tr.buffer_episodes, self.collector_env.horizon, s.state.dim, s.action.dim, cfg.pearl.latent_dim
        )
        self.epoch = self.env_steps = self.sac_updates = 0
        self._index_tasks()

    # ------------------------------------------------------------------ per-task sampling
    def _index_tasks(self) -> None:
        """Rows of the replay grouped by task, so that a task's context and batch come from it alone."""
        ids = self.replay.task_id[: self.replay.size]
        self._order = torch.argsort(ids, stable=True)
        self._counts = torch.bincount(ids, minlength=len(self.train_tasks))
        self._starts = torch.cumsum(self._counts, 0) - self._counts
        self._tasks_with_data = torch.nonzero(self._counts).squeeze(1)

    def _task_transitions(self, tasks: torch.Tensor, n: int) -> tuple[torch.Tensor, ...]:
        """n random stored transitions of each task: obs, act, rew, next_obs with leading (M, n)."""
        k = (torch.rand(tasks.shape[0], n) * self._counts[tasks][:, None]).long()
        rows = self._order[self._starts[tasks][:, None] + k]
        times = torch.randint(0, self.replay.horizon, rows.shape)
        r = self.replay
        return r.obs[rows, times], r.act[rows, times], r.rew[rows, times], r.next_obs[rows, times]

    def _posterior_of(self, tasks: torch.Tensor):
        ctx = _pack(*self._task_transitions(tasks, self.cfg.pearl.context_size))
        return self.agent.encoder.posterior(ctx)

    # ------------------------------------------------------------------ one epoch
    def run_epoch(self) -> dict:
        tr, p = self.cfg.train, self.cfg.pearl
        times: dict[str, float] = {}
        t0 = time.perf_counter()
        pick = pick_tasks(self)
        tasks = [self.train_tasks[i] for i in pick]
        n = p.latent_dim
        z = torch.randn(len(pick), n)  # prior samples: exploration data
        pick_t = torch.as_tensor(pick)
        if self.epoch >= tr.initial_epochs:  # the rest act on a posterior sample of the task's data
            use_post = (torch.rand(len(pick)) < p.posterior_fraction) & (self._counts[pick_t] > 0)
            if use_post.any():
                with torch.no_grad():
                    mean, var = self._posterior_of(pick_t[use_post])
                z[use_post] = mean + var.sqrt() * torch.randn_like(mean)
        ro = pearl_rollout(self.agent, self.collector_env, tasks, deterministic=False, z=z)
        self.replay.add(ro.obs, ro.act, ro.rew, ro.next_obs, pick_t, ro.enc)
        self._index_tasks()
        self.env_steps += ro.rew.numel()
        times["collect_s"] = time.perf_counter() - t0
        stats: dict[str, float] = {"train/return": float(ro.returns.mean())}
        if self.epoch + 1 >= tr.initial_epochs:
            t0 = time.perf_counter()
            for _ in range(tr.policy_steps):
                stats.update(self.update())
            self.sac_updates += tr.policy_steps
            times["sac_s"] = time.perf_counter() - t0
        return finish_epoch(self, stats, times)

    def update(self) -> dict[str, float]:
        """One SAC update on a meta-batch of tasks, each with z sampled from its own posterior."""
        p, B = self.cfg.pearl, self.cfg.sac.batch_size
        have = self._tasks_with_data
        M = min(p.meta_batch, B)
        tasks = have[torch.randint(0, have.shape[0], (M,))]
        mean, var = self._posterior_of(tasks)
        z = mean + var.sqrt() * torch.randn_like(mean)  # (M, n), reparameterised: the critic trains it
        per_task = B // M
        obs, act, rew, next_obs = self._task_transitions(tasks, per_task)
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
            z = ctx[1] / (1.0 + ctx[0])
            z = z + (1.0 / (1.0 + ctx[0])).sqrt() * torch.randn(len(tasks), n)  # posterior sample
            episode = pearl_rollout(self.agent, env, tasks, deterministic=True, z=z)
            w, wm = context_sums(self.agent, episode)
            ctx = (ctx[0] + w, ctx[1] + wm)
        return ctx[1] / (1.0 + ctx[0]), (1.0 / (1.0 + ctx[0])).sqrt()

    def evaluate(self) -> tuple[dict, dict[str, Rollout]]:
        """Both protocols on test and OOD tasks; the rollouts returned are the zero-shot ones."""
        results, rollouts = {}, {}
        for split, tasks in self.eval_tasks.items():
            env = self.env.batched(len(tasks))
            zero_shot = pearl_rollout(self.agent, env, tasks, deterministic=True)
            final_z, _ = self.explore(env, tasks)
            scored = pearl_rollout(self.agent, env, tasks, deterministic=True, z=final_z)
            results[split] = rollout_results(self.env, tasks, zero_shot)
            protocol = rollout_results(self.env, tasks, scored)
            results[split]["protocol_return"] = protocol["return"]
            results[split]["protocol_score"] = protocol["score"]
            results[split]["protocol_scores"] = protocol["scores"]
            results[split]["protocol_returns"] = protocol["returns"]
            rollouts[split] = zero_shot
        return results, rollouts

    # ------------------------------------------------------------------ checkpointing
    def state_dict(self) -> dict:
        return loop_state(self) | {"encoder_opt": self.agent.encoder_opt.state_dict()}

    def load_state_dict(self, state: dict) -> None:
        load_loop_state(self, state)
        self.agent.encoder_opt.load_state_dict(state["encoder_opt"])
        self._index_tasks()
