"""How well the encoder has inferred a 1-D goal over an evaluation episode: which side of the
start it puts the goal on, and where its decoder says the goal is.

This separates the two learners inside STABLE: a run whose policy lags has a sharp, right belief
early; a run whose encoder lags does not. The decoded goal of a mixture component is where the
reward decoder, given that component's mean, predicts the highest reward for standing still
(f_rew(x, a=0, c, z) peaks at x = g for the reward -|x - g|).
"""

from __future__ import annotations

import numpy as np
import torch

#: steps of the episode at which the belief is read (0: before the first transition)
INFERENCE_STEPS = (1, 5, 20, 200)


@torch.no_grad()
def decoded_goals(decoder, component_means: torch.Tensor, num_clusters: int, grid: torch.Tensor) -> torch.Tensor:
    """(..., C*K, 1) component means -> (..., C*K) the position of each component's decoded
    reward peak on ``grid`` (M,) of candidate positions."""
    *lead, ck, n = component_means.shape
    if n != 1:
        raise ValueError(f"decoded_goals: expected a 1-D latent per component, got {n}")
    z = component_means.reshape(-1, 1, 1).expand(-1, grid.numel(), 1)  # (P, M, 1)
    c = torch.nn.functional.one_hot(torch.arange(ck) // num_clusters, ck // num_clusters).to(z)
    c = c.repeat(int(np.prod(lead, dtype=np.int64)), 1)[:, None].expand(-1, grid.numel(), -1)
    x = grid.to(z)[None, :, None].expand(z.shape[0], -1, 1)
    _, reward = decoder(x, torch.zeros_like(x), c, z)
    return grid.to(z)[reward.argmax(-1)].reshape(*lead, ck)


def decoded_beliefs(agent, rollout, steps, *, bound: float = 30.0) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """After each of ``steps`` steps of every episode: the decoded goal of each mixture component
    and its probability, (B, S, C*K) each, and the decoded goal of the most likely one (B, S)."""
    grid = torch.linspace(-bound, bound, int(20 * bound) + 1)
    means = rollout.component_means[:, steps]  # (B, S, C*K, 1)
    probs = rollout.posterior_probs[:, steps].cpu().numpy()  # (B, S, C*K)
    decoded = decoded_goals(agent.decoder, means, agent.spaces.num_clusters, grid).cpu().numpy()
    best = np.take_along_axis(decoded, probs.argmax(-1)[..., None], -1)[..., 0]
    return decoded, probs, best


def goal_inference(agent, rollout, tasks, *, steps=INFERENCE_STEPS, bound: float = 30.0) -> dict[str, float]:
    """``side_prob_t{t}``: the posterior's probability on components whose decoded goal lies on
    the true goal's side, after t steps, mean over tasks; ``goal_error_t{t}``: |decoded goal of
    the most likely component - goal|, mean over tasks."""
    if rollout.component_means is None:
        return {}
    goals = np.array([float(np.asarray(t.target).reshape(-1)[0]) for t in tasks])
    steps = [t for t in steps if t < rollout.component_means.shape[1]]
    decoded, probs, best = decoded_beliefs(agent, rollout, steps, bound=bound)
    right_side = np.sign(decoded) == np.sign(goals)[:, None, None]
    side_prob = (probs * right_side).sum(-1)  # (B, S)
    error = np.abs(best - goals[:, None])
    out = {}
    for i, t in enumerate(steps):
        out[f"side_prob_t{t}"] = float(side_prob[:, i].mean())
        out[f"goal_error_t{t}"] = float(error[:, i].mean())
    return out
