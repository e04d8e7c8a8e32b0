"""B episodes of B tasks stepped in lockstep (SPEC §5 step 1; evaluation in §5 step 5).

The loop is the same for every agent: read the belief, act, step the envs, fold the
transitions into the belief. What the agent believes, and how, is the ``Belief``'s business.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch

from stable_metarl.collection.belief import Belief


@dataclass
class Rollout:
    """B episodes of H steps: obs/act/rew/next_obs (B, H, .), enc (B, H+1, E), returns (B,)."""

    obs: torch.Tensor
    act: torch.Tensor
    rew: torch.Tensor
    next_obs: torch.Tensor
    enc: torch.Tensor
    posterior_means: torch.Tensor  # (B, H+1, n): mean of the most likely component (for plots)
    posterior_probs: torch.Tensor  # (B, H+1, M) weights of the belief's components
    task_index: np.ndarray  # (B, H) active task of non-stationary schedules
    noise: torch.Tensor  # (B, noise_dim) the episode's latent-sampling noise
    component_means: torch.Tensor  # (B, H+1, M, n): every component's mean

    @property
    def returns(self) -> torch.Tensor:
        return self.rew.sum(1)


def probe_actions(action_rep, batch: int) -> torch.Tensor:
    """(batch, A): the full step along the first action axis, each turned by a group element
    drawn uniformly. The set of probes is the axis's orbit, so the probing agent stays
    equivariant in distribution: a mirrored task sees the mirrored probes as often."""
    matrices = torch.as_tensor(action_rep.matrices, dtype=torch.float32)  # (|G|, A, A)
    elements = torch.randint(matrices.shape[0], (batch,))
    return matrices[elements, :, 0]


@torch.no_grad()
def rollout(
    agent,
    belief: Belief,
    batched_env,
    tasks,
    *,
    deterministic: bool,
    stochastic_first_action: bool = False,
    persistent_actions: bool = False,
    probe_steps: int = 0,
    start_states: np.ndarray | None = None,
) -> Rollout:
    """One episode per task; ``agent.act(obs, enc, deterministic=)`` chooses the actions.

    ``stochastic_first_action``: sample the first action even when deterministic (a way out of
    the symmetric fixed point: at x = 0 with a symmetric belief, a deterministic equivariant
    policy outputs 0, SPEC §4). ``persistent_actions``: every episode holds one uniformly random
    action throughout (warm-up exploration: it travels far, so the data show which side the task
    is on). ``probe_steps``: the first N actions are ``probe_actions`` (held actions take
    precedence). ``start_states`` (B, d): where the episodes start (toy envs; default x = 0)."""
    batched_env.set_tasks(tasks)
    start = batched_env.reset() if start_states is None else batched_env.reset(start=start_states)
    obs = torch.as_tensor(start, dtype=torch.float32)
    B, H, d = batched_env.num_envs, batched_env.horizon, obs.shape[1]
    a_dim, layout = agent.spaces.action.dim, agent.spaces.layout
    out_obs, out_act, out_rew, out_next = (
        torch.zeros(B, H, d),
        torch.zeros(B, H, a_dim),
        torch.zeros(B, H),
        torch.zeros(B, H, d),
    )
    task_index = np.zeros((B, H), dtype=np.int64)
    agent.eval()
    state = belief.initial(B)
    held = torch.rand(B, a_dim) * 2 - 1 if persistent_actions else None
    probe = probe_actions(agent.spaces.action, B) if probe_steps and held is None else None
    readouts = []
    for t in range(H + 1):
        readout = belief.encode(state)
        readouts.append(readout)
        if t == H:
            break
        det = deterministic and not (stochastic_first_action and t == 0)
        if held is not None:
            action = held
        elif probe is not None and t < probe_steps:
            action = probe
        else:
            action = agent.act(obs, readout.enc, deterministic=det)
        task_index[:, t] = batched_env.active_task_index()
        next_obs, rew, _ = batched_env.step(action.cpu().numpy().astype(np.float64))
        next_obs = torch.as_tensor(next_obs, dtype=torch.float32)
        rew = torch.as_tensor(rew, dtype=torch.float32)
        out_obs[:, t], out_act[:, t], out_rew[:, t], out_next[:, t] = obs, action, rew, next_obs
        r_prev = rew if t == 0 else out_rew[:, t - 1]  # as the replay stores it: no change at step 0
        state = belief.update(state, layout.pack(obs, action, rew, next_obs, r_prev))
        obs = next_obs
    agent.train()
    probs = torch.stack([r.probs for r in readouts], dim=1)
    means = torch.stack([r.means for r in readouts], dim=1)
    best = probs.argmax(-1)  # (B, H+1)
    best_means = torch.gather(means, 2, best[..., None, None].expand(B, H + 1, 1, means.shape[-1]))[:, :, 0]
    return Rollout(
        out_obs,
        out_act,
        out_rew,
        out_next,
        torch.stack([r.enc for r in readouts], dim=1),
        best_means,
        probs,
        task_index,
        belief.episode_noise(state),
        means,
    )
