"""Zero-shot evaluation within one episode on test and OOD tasks (SPEC §5 step 5)."""

from __future__ import annotations

import numpy as np

from stable_metarl.collection import Rollout, rollout
from stable_metarl.eval.goal_inference import goal_inference
from stable_metarl.eval.metrics import normalized_score

#: analyses an env can ask for (its ``evaluation_analyses``): (agent, rollout, tasks) -> scalars,
#: merged into that split's results; they read the STABLE encoder and decoders, so agents without
#: them (PEARL) and agents told the task (the oracle, whose encoder is never trained) skip them
ANALYSES = {"goal_inference": goal_inference}


def evaluate(
    agent,
    env,
    tasks_by_split: dict,
    *,
    stochastic_first_action: bool,
    deterministic: bool = True,
    probe_steps: int = 0,
) -> tuple[dict, dict[str, Rollout]]:
    """The policy's mean action (``deterministic``) or sampled actions, after ``probe_steps``
    probing actions; returns per-split mean return and normalised score, and the rollouts."""
    results, rollouts = {}, {}
    for split, tasks in tasks_by_split.items():
        batched = env.batched(len(tasks))
        ro = rollout(
            agent,
            agent.belief(batched),
            batched,
            tasks,
            deterministic=deterministic,
            stochastic_first_action=stochastic_first_action,
            probe_steps=probe_steps,
        )
        results[split] = rollout_results(env, tasks, ro)
        if hasattr(agent, "decoder") and not agent.encodings_fixed:
            for name in getattr(env, "evaluation_analyses", ()):
                results[split].update(ANALYSES[name](agent, ro, tasks))
        rollouts[split] = ro
    return results, rollouts


def rollout_results(env, tasks, ro: Rollout) -> dict:
    """Mean return, normalised scores (NaN without an oracle's return), final distance to the
    (last) target, and the share of episodes that left the origin in their first 10 steps."""
    returns = ro.returns.cpu().numpy().astype(np.float64)
    oracles = [env.oracle_return(t) for t in tasks] if hasattr(env, "oracle_return") else None
    if oracles is not None and None not in oracles:
        stills = np.array([env.still_return(t) for t in tasks])
        if getattr(env, "score_range", "task") == "split":
            # one range for every task of the split (MuJoCo): a trained oracle is no better than
            # standing still where that is nearly optimal (cheetah-vel's v* near 0), and a range
            # of its own would divide by about zero there
            span = float(np.mean(oracles) - stills.mean())
            scores = (returns - stills) / span if abs(span) > 1e-12 else np.zeros(len(tasks))
        else:
            scores = np.array([normalized_score(r, o, s) for r, o, s in zip(returns, oracles, stills, strict=True)])
    else:  # a MuJoCo task without a cached oracle: returns only
        scores = np.full(len(tasks), np.nan)
    targets = np.array([np.asarray(getattr(t, "tasks", [t])[-1].target) for t in tasks])
    final_x = ro.next_obs[:, -1, : targets.shape[1]].cpu().numpy()  # toy envs and ant: position first
    return {
        "return": float(returns.mean()),
        "returns": returns.tolist(),  # per task: what the suite aggregates where no oracle scores
        "score": float(scores.mean()),
        "scores": scores.tolist(),
        "final_distance": float(np.linalg.norm(final_x - targets, axis=-1).mean()),
        "left_origin": float((ro.next_obs[:, :10].abs().amax(dim=(1, 2)) > 0.1).float().mean()),
    }
