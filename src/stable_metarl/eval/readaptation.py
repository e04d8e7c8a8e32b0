"""Re-adaptation after a task change in non-stationary toy episodes (SPEC §3, §6).

For every segment of a schedule (from a change to the next), measured from where the agent
stood at the change:
- the segment's normalised score: 0 = standing still there, 1 = moving straight to the new
  goal at full speed (the oracle that knows the change);
- the steps until the agent is within ``tol`` of the new goal, and how many more that is than
  the oracle needs (the cost of noticing the change and inferring the new task).
"""

from __future__ import annotations

import numpy as np


def segment_readaptation(rollout, schedules, step_size: float, tol: float = 1.0) -> list[list[dict]]:
    """rollout: obs/next_obs (B, H, d) and task_index (B, H); schedules: B TaskSchedules of goal tasks.
    Returns, per episode, one record per segment (segment 0 starts at the episode start)."""
    out = []
    for b, schedule in enumerate(schedules):
        idx = np.asarray(rollout.task_index[b])
        starts = [0] + [t for t in range(1, idx.size) if idx[t] != idx[t - 1]]
        ends = starts[1:] + [idx.size]
        records = []
        for s, e in zip(starts, ends, strict=True):
            task = schedule.tasks[int(idx[s])]
            g = np.asarray(task.target, dtype=np.float64)
            x0 = rollout.obs[b, s, : g.size].cpu().numpy().astype(np.float64)
            dist = np.linalg.norm(rollout.next_obs[b, s:e, : g.size].cpu().numpy() - g, axis=-1)
            steps = np.arange(1, e - s + 1)
            oracle = np.maximum(np.linalg.norm(g - x0) - step_size * steps, 0.0)
            still = np.full_like(oracle, np.linalg.norm(g - x0))
            gain = still.sum() - oracle.sum()  # returns are minus distance sums
            score = float((still.sum() - dist.sum()) / gain) if gain > 1e-9 else 0.0
            reached = np.nonzero(dist <= tol)[0]
            oracle_reached = int(np.nonzero(oracle <= tol)[0][0]) + 1 if (oracle <= tol).any() else None
            agent_steps = int(reached[0]) + 1 if reached.size else None
            records.append(
                {
                    "segment": len(records),
                    "start": int(s),
                    "score": score,
                    "steps_to_goal": agent_steps,
                    "oracle_steps_to_goal": oracle_reached,
                    "extra_steps": None
                    if agent_steps is None or oracle_reached is None
                    else agent_steps - oracle_reached,
                }
            )
        out.append(records)
    return out


def summarize_readaptation(per_episode: list[list[dict]]) -> list[dict]:
    """Per segment index: mean score, median extra steps, and the share of episodes that reached the goal.

    The median runs over every segment that the straight path completes, counting one the agent
    never completes as infinitely late: a median over only the reached segments would call an
    agent that reaches 40 % of its goals (those that lay next to it) as quick as the straight
    path. It is None when at least half the segments were never completed.
    """
    n_seg = max(len(r) for r in per_episode)
    rows = []
    for k in range(n_seg):
        segs = [r[k] for r in per_episode if len(r) > k]
        extra = [
            np.inf if s["steps_to_goal"] is None else s["steps_to_goal"] - s["oracle_steps_to_goal"]
            for s in segs
            if s["oracle_steps_to_goal"] is not None
        ]
        median = float(np.median(extra)) if extra else np.inf
        rows.append(
            {
                "segment": k,
                "score": float(np.mean([s["score"] for s in segs])),
                "median_extra_steps": median if np.isfinite(median) else None,
                "reached": float(np.mean([s["steps_to_goal"] is not None for s in segs])),
                "episodes": len(segs),
            }
        )
    return rows


def compact_records(per_episode: list[list[dict]]) -> list[list[dict]]:
    """The fields a summary reads, per episode and segment: what a result file keeps, so that
    summaries over several seeds pool episodes rather than take medians of medians."""
    keep = ("score", "steps_to_goal", "oracle_steps_to_goal")
    return [[{k: seg[k] for k in keep} for seg in episode] for episode in per_episode]
