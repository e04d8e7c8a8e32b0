"""Rollouts of B tasks in lockstep with the online encoder (SPEC §5 step 1, evaluation in §5 step 5)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch

from stable_metarl.algorithms.agent import StableAgent


@dataclass
class Rollout:
    """B episodes of H steps: obs/act/rew/next_obs (B, H, .), enc (B, H+1, E), returns (B,)."""

    obs: torch.Tensor
    act: torch.Tensor
    rew: torch.Tensor
    next_obs: torch.Tensor
    enc: torch.Tensor
    posterior_means: torch.Tensor  # (B, H+1, n): mean of the most likely component (for plots)
    posterior_probs: torch.Tensor  # (B, H+1, C*K)
    task_index: np.ndarray  # (B, H) active task of non-stationary schedules
    noise: torch.Tensor  # (B, noise_dim) the episode's latent-sampling noise
    component_means: torch.Tensor | None = None  # (B, H+1, C*K, n): every component's mean

    @property
    def returns(self) -> torch.Tensor:
        return self.rew.sum(1)


@torch.no_grad()
def rollout(
    agent: StableAgent,
    batched_env,
    tasks,
    *,
    deterministic: bool,
    stochastic_first_action: bool,
    persistent_actions: bool = False,
    start_states: np.ndarray | None = None,
) -> Rollout:
    """``persistent_actions``: every episode holds one uniformly random action throughout (warm-up
    exploration: it travels far, so the data show which side the task is on). ``start_states``
    (B, d): where the episodes start (toy envs; default x = 0)."""
    batched_env.set_tasks(tasks)
    start = batched_env.reset() if start_states is None else batched_env.reset(start=start_states)
    obs = torch.as_tensor(start, dtype=torch.float32)
    B, H, T = batched_env.num_envs, batched_env.horizon, agent.cfg.encoder.window
    d, a_dim = obs.shape[1], agent.spaces.action.dim
    context = torch.zeros(B, T, 2 * d + a_dim + 3)  # rolling window, zeros = before the episode start
    out_obs, out_act, out_rew, out_next = (
        torch.zeros(B, H, d),
        torch.zeros(B, H, a_dim),
        torch.zeros(B, H),
        torch.zeros(B, H, d),
    )
    encs = torch.zeros(B, H + 1, agent.task_rep.dim)
    n = agent.spaces.latent.dim
    means = torch.zeros(B, H + 1, n)
    component_means = torch.zeros(B, H + 1, agent.spaces.num_channels * agent.spaces.num_clusters, n)
    probs = torch.zeros(B, H + 1, agent.spaces.num_channels * agent.spaces.num_clusters)
    task_index = np.zeros((B, H), dtype=np.int64)
    agent.eval()
    noise = agent.task_rep.sample_noise(B)
    held = torch.rand(B, a_dim) * 2 - 1 if persistent_actions else None
    whole_episode = agent.cfg.encoder.context == "episode"
    h = torch.zeros(B, agent.encoder.hidden_dim)  # GRU state over the episode so far
    for t in range(H + 1):
        post = agent.encoder.heads(h) if whole_episode else agent.encoder(context)
        if agent.task_rep.mode == "oracle":
            families, targets = batched_env.active_targets()
            enc = agent.task_rep.oracle(torch.as_tensor(families), torch.as_tensor(targets))
        else:
            enc = agent.task_rep(post, noise)
        flat_p = post.probs.reshape(B, -1)
        best = flat_p.argmax(-1)
        encs[:, t], probs[:, t] = enc, flat_p
        component_means[:, t] = post.means.reshape(B, -1, n)
        means[:, t] = component_means[torch.arange(B), t, best]
        if t == H:
            break
        # The symmetric fixed point (SPEC §4): a deterministic equivariant policy at x=0 with a
        # symmetric belief outputs 0; a stochastic first action is one explicit way out.
        det = deterministic and not (stochastic_first_action and t == 0)
        action = held if held is not None else agent.act(obs, enc, deterministic=det)
        task_index[:, t] = batched_env.active_task_index()
        next_obs, rew, _ = batched_env.step(action.numpy().astype(np.float64))
        next_obs = torch.as_tensor(next_obs, dtype=torch.float32)
        rew = torch.as_tensor(rew, dtype=torch.float32)
        out_obs[:, t], out_act[:, t], out_rew[:, t], out_next[:, t] = obs, action, rew, next_obs
        r_prev = rew if t == 0 else out_rew[:, t - 1]  # the replay buffer's rule: no change at step 0
        step = torch.cat([obs, action, rew[:, None], next_obs, torch.ones(B, 1), (rew - r_prev)[:, None]], dim=-1)
        if whole_episode:
            h = agent.encoder.step(step, h)
        else:
            context = torch.cat([context[:, 1:], step[:, None]], dim=1)
        obs = next_obs
    agent.train()
    return Rollout(out_obs, out_act, out_rew, out_next, encs, means, probs, task_index, noise, component_means)
