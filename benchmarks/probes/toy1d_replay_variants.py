"""Replay one Toy1D evaluation episode through a run's encoder with its actions edited, to see
which part of the agent's path turns the belief to the wrong side.

The episode is the last checkpoint's evaluation of task TASK of SPLIT. Each variant re-simulates
Toy1D (x' = x + 0.2 clip(a), r = -|x' - g|) from x = 0 with an edited action sequence and
reads the encoder's posterior after t steps: its probability on components whose decoded goal
lies on the goal's side (as in stable_metarl.eval.goal_inference). No policy acts: the edits are
scripted, so the belief is seen apart from the policy's reaction to it.

    python benchmarks/probes/toy1d_replay_variants.py RUN_DIR --split test --task 18 [--out FILE]
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np
import torch

from stable_metarl.algorithms.runner import load_experiment
from stable_metarl.eval.goal_inference import decoded_goals
from stable_metarl.replay import EpisodicReplay
from stable_metarl.utils.io import atomic_write_json

STEPS = (1, 2, 5, 10, 20, 30, 60, 200)
STEP_SIZE = 0.2  # Toy1D's displacement per unit of action


def variants(actions: np.ndarray) -> dict[str, np.ndarray]:
    """The agent's own actions and edits of them, each a (H,) sequence."""
    H = len(actions)
    t = np.arange(H)
    out = {"the agent's actions": actions.copy()}
    v = actions.copy()
    v[0] = 0.0
    out["first action 0"] = v
    v = actions.copy()
    v[0] = -v[0]
    out["first action mirrored"] = v
    v = actions.copy()
    v[1:40] = np.sign(v[1:40]) * np.maximum(np.abs(v[1:40]), 0.3)
    out["actions 1-39 at least 0.3 in size"] = v
    v = actions.copy()
    v[1:] = np.where(t[1:] < 60, -0.1, 0.0)
    out["first action, then -0.1 until step 60"] = v
    out["-0.1 until step 60"] = np.where(t < 60, -0.1, 0.0)
    return out


def simulate(actions: np.ndarray, goal: float) -> tuple[np.ndarray, np.ndarray]:
    x = np.concatenate([[0.0], np.cumsum(STEP_SIZE * np.clip(actions, -1.0, 1.0))])
    return x, -np.abs(x[1:] - goal)


@torch.no_grad()
def side_probabilities(agent, goal: float, episodes: dict[str, np.ndarray], steps) -> dict[str, list[float]]:
    B, H = len(episodes), len(next(iter(episodes.values())))
    replay = EpisodicReplay(B, H, 1, 1, agent.encoding_dim, agent.noise_dim)
    obs, act, rew, nxt = torch.zeros(B, H, 1), torch.zeros(B, H, 1), torch.zeros(B, H), torch.zeros(B, H, 1)
    for i, a in enumerate(episodes.values()):
        x, r = simulate(a, goal)
        obs[i, :, 0], nxt[i, :, 0] = torch.tensor(x[:-1]), torch.tensor(x[1:])
        act[i, :, 0], rew[i] = torch.tensor(np.clip(a, -1.0, 1.0)), torch.tensor(r)
    replay.add(obs, act, rew, nxt, torch.zeros(B, dtype=torch.long), torch.zeros(B, H + 1, agent.encoding_dim))
    times = torch.tensor(steps)[None].expand(B, -1)
    post = agent.posterior_at(replay, torch.arange(B), times)
    probs = post.probs.reshape(B, len(steps), -1)
    means = post.means.reshape(B, len(steps), -1, post.means.shape[-1])
    decoded = decoded_goals(agent.decoder, means, agent.spaces.num_clusters, torch.linspace(-30, 30, 601))
    side = ((torch.sign(decoded) == np.sign(goal)).to(probs) * probs).sum(-1)
    return {name: [round(float(p), 3) for p in side[i]] for i, name in enumerate(episodes)}


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("run_dir", type=Path)
    parser.add_argument("--split", default="test", choices=["test", "ood"])
    parser.add_argument("--task", type=int, required=True, help="index of the evaluation task")
    parser.add_argument("--out", type=Path, default=None)
    args = parser.parse_args(argv)
    torch.manual_seed(0)  # the episode's latent-sampling noise: the evaluation reproduces
    exp = load_experiment(args.run_dir)
    if exp.cfg.env.name != "toy1d":
        raise SystemExit(f"env.name={exp.cfg.env.name!r}: this probe re-simulates Toy1D, expected 'toy1d'")
    tasks = exp.eval_tasks[args.split]
    if not 0 <= args.task < len(tasks):
        raise SystemExit(f"--task={args.task}: expected 0 .. {len(tasks) - 1} for split {args.split}")
    rollout = exp.evaluate()[1][args.split]
    goal = float(tasks[args.task].target[0])
    actions = rollout.act[args.task, :, 0].cpu().numpy().astype(np.float64)
    steps = [t for t in STEPS if t <= len(actions)]
    sides = side_probabilities(exp.agent, goal, variants(actions), steps)
    print(f"goal {goal:+.2f}; the posterior's probability on the goal's side after t steps, t = {steps}")
    for name, p in sides.items():
        print(f"  {name:40s} " + " ".join(f"{v:.2f}" for v in p))
    result = {
        "run": str(args.run_dir.name),
        "split": args.split,
        "task": args.task,
        "goal": goal,
        "return": float(rollout.returns[args.task]),
        "first_actions": [round(float(a), 3) for a in actions[:12]],
        "steps": steps,
        "side_probability": sides,
    }
    if args.out is not None:
        atomic_write_json(args.out, result)
    return 0


if __name__ == "__main__":
    sys.exit(main())
