"""Is a Toy2D run short of the oracle because of its encoder or its policy? Per evaluation task of
the last checkpoint: the goal, the decoded goal (where the reward decoder, given the most likely
component's mean after the whole episode, predicts the highest reward for standing still), and
where the agent stays over the last 50 steps. Decoded-goal error close to the stay error: the
encoder's precision limits the score; a small decoded error with a large stay error: the policy.

With ``--elbo-steps N`` it then takes N more ELBO steps on the run's replay (at ``--elbo-lr``, the
run's encoder lr if not given), with the policy unchanged, and measures again: whether more or
slower ELBO training would sharpen the inference. With ``--sac-epochs N`` it instead takes N more
epochs of SAC updates alone (encoder and replay unchanged) and measures after each: whether the
policy, given encodings that stop moving, comes closer to the decoded goal.

    python benchmarks/probes/toy2d_goal_precision.py RUN_DIR [--elbo-steps N] [--elbo-lr LR]
        [--sac-epochs N] [--out FILE]
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np
import torch

from stable_metarl.algorithms.runner import load_experiment
from stable_metarl.utils.io import atomic_write_text, strict_dumps

#: the decoded goal is searched on this square grid (Toy2D's goals lie in the disc of radius 10)
GRID_BOUND, GRID_POINTS = 12.0, 121


def _final_belief(agent, rollout) -> tuple[torch.Tensor, torch.Tensor]:
    """(B, 2) mean and (B, C) one-hot channel of the most likely component after the episode."""
    probs, means = rollout.posterior_probs[:, -1], rollout.component_means[:, -1]  # (B, M), (B, M, 2)
    best = probs.argmax(-1)
    z = means[torch.arange(len(best)), best]
    return z, torch.nn.functional.one_hot(best // agent.spaces.num_clusters, agent.spaces.num_channels).to(z)


@torch.no_grad()
def decoded_goals_2d(agent, rollout) -> np.ndarray:
    """(B, 2): the reward decoder's peak on a grid, for the most likely component after the episode."""
    axis = torch.linspace(-GRID_BOUND, GRID_BOUND, GRID_POINTS)
    grid = torch.stack(torch.meshgrid(axis, axis, indexing="ij"), -1).reshape(-1, 2)
    out = []
    for zb, cb in zip(*_final_belief(agent, rollout), strict=True):
        _, reward = agent.decoder(grid, torch.zeros_like(grid), cb.expand(len(grid), -1), zb.expand(len(grid), -1))
        out.append(grid[reward.argmax()].numpy())
    return np.array(out)


@torch.no_grad()
def predicted_rewards(agent, rollout, points: np.ndarray) -> np.ndarray:
    """(B,): the reward the decoder predicts for standing still at each episode's point, given the
    same final belief: does the inference explain the rewards the agent sees where it stays?"""
    z, channel = _final_belief(agent, rollout)
    s = torch.as_tensor(points, dtype=z.dtype)
    _, reward = agent.decoder(s, torch.zeros_like(s), channel, z)
    return reward.numpy()


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("run_dir")
    parser.add_argument("--elbo-steps", type=int, default=0, help="ELBO steps after the first measurement")
    parser.add_argument("--elbo-lr", type=float, help="their learning rate (default: the run's encoder.lr)")
    parser.add_argument("--sac-epochs", type=int, default=0, help="SAC-only epochs after the first measurement")
    parser.add_argument("--out", type=Path)
    args = parser.parse_args(argv)
    if args.elbo_steps and args.sac_epochs:
        parser.error(
            "--elbo-steps and --sac-epochs: expected one of them, each is measured against the run as it ended"
        )
    exp = load_experiment(args.run_dir)
    record = {"run_dir": Path(args.run_dir).name, "grid_spacing": 2 * GRID_BOUND / (GRID_POINTS - 1)}
    record |= measure(exp)
    if args.elbo_steps:
        lr = exp.cfg.encoder.lr if args.elbo_lr is None else args.elbo_lr
        for group in exp.elbo.opt.param_groups:
            group["lr"] = lr
        torch.manual_seed(0)
        for _ in range(args.elbo_steps):
            exp.elbo.step(exp.replay)
        print(f"after {args.elbo_steps} more ELBO steps at lr {lr:g}:")
        record["after_elbo_steps"] = {"steps": args.elbo_steps, "lr": lr, **measure(exp)}
    if args.sac_epochs:
        record["after_sac_epochs"] = []
        for k in range(args.sac_epochs):
            exp.train_policy()
            print(f"after {k + 1} SAC-only epochs:")
            record["after_sac_epochs"].append({"epochs": k + 1, **measure(exp)})
    if args.out:
        atomic_write_text(args.out, strict_dumps(record, indent=1) + "\n")
    return 0


def measure(exp) -> dict:
    """Per split: the score and the mean decoded-goal, stay-goal and stay-decoded distances."""
    torch.manual_seed(0)  # the same evaluation noise at every call
    results, rollouts = exp.evaluate()
    record = {}
    for split, ro in rollouts.items():
        goals = np.array([np.asarray(t.target, dtype=np.float64) for t in exp.eval_tasks[split]])
        decoded = decoded_goals_2d(exp.agent, ro)
        stay = ro.next_obs[:, -50:, :2].cpu().numpy().mean(1)
        seen = ro.rew[:, -50:].cpu().numpy().mean(1)  # the rewards where it stays
        predicted = predicted_rewards(exp.agent, ro, stay)
        dist = lambda a, b: np.linalg.norm(a - b, axis=1)  # noqa: E731
        # the stay error split along the straight path from the start (the origin) to the goal
        # and across it: rewards seen on that path pin the distance along it to first order, an
        # offset across it only to second order
        heading = goals / np.maximum(np.linalg.norm(goals, axis=1, keepdims=True), 1e-9)
        miss = stay - goals
        along = (miss * heading).sum(1)
        across = miss[:, 0] * heading[:, 1] - miss[:, 1] * heading[:, 0]
        record[split] = {
            "score": results[split]["score"],
            "mean_decoded_goal_error": float(dist(decoded, goals).mean()),
            "mean_stay_goal_distance": float(dist(stay, goals).mean()),
            "mean_stay_decoded_distance": float(dist(stay, decoded).mean()),
            "mean_stay_error_along_path": float(np.abs(along).mean()),
            "mean_stay_error_across_path": float(np.abs(across).mean()),
            "mean_reward_seen_at_stay": float(seen.mean()),
            "mean_reward_predicted_at_stay": float(predicted.mean()),
            "tasks": [
                {
                    "goal": g.tolist(),
                    "decoded": d.tolist(),
                    "stay": s.tolist(),
                    "reward_seen_at_stay": float(rs),
                    "reward_predicted_at_stay": float(rp),
                    "score": float(sc),
                }
                for g, d, s, rs, rp, sc in zip(
                    goals, decoded, stay, seen, predicted, results[split]["scores"], strict=True
                )
            ],
        }
        r = record[split]
        print(
            f"{split}: score {r['score']:.3f}  decoded goal {r['mean_decoded_goal_error']:.2f} from the goal, "
            f"the agent {r['mean_stay_goal_distance']:.2f} from the goal and "
            f"{r['mean_stay_decoded_distance']:.2f} from the decoded goal ({r['mean_stay_error_along_path']:.2f} "
            f"along the path from the start, {r['mean_stay_error_across_path']:.2f} across it); reward there "
            f"{r['mean_reward_seen_at_stay']:.2f}, predicted {r['mean_reward_predicted_at_stay']:.2f}"
        )
    return record


if __name__ == "__main__":
    sys.exit(main())
