"""Does a Toy1D run's policy stop where its encoder says the goal is? Per evaluation task of the
last checkpoint: the goal, the decoded goal of the most likely component after the whole episode,
and where the agent stays over the last 50 steps. ``--sac-epochs N`` then runs N epochs of SAC
updates alone (the encoder and the replay unchanged) and evaluates after each: a bias that
more policy training removes is lag, one that stays is where SAC settled.

    python benchmarks/probes/toy1d_policy_bias.py RUN_DIR [--sac-epochs N] [--out FILE]
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np
import torch

from stable_metarl.algorithms.runner import load_experiment
from stable_metarl.eval.goal_inference import decoded_beliefs
from stable_metarl.utils.io import atomic_write_text, strict_dumps


def measure(exp) -> dict:
    torch.manual_seed(0)  # the same evaluation noise at every call
    results, rollouts = exp.evaluate()
    out = {}
    for split, ro in rollouts.items():
        goals = np.array([float(t.target[0]) for t in exp.eval_tasks[split]])
        decoded = decoded_beliefs(exp.agent, ro, [ro.component_means.shape[1] - 1])[2][:, 0]  # after the episode
        stay = ro.next_obs[:, -50:, 0].numpy().mean(1)
        out[split] = {
            "score": results[split]["score"],
            "median_stay_over_goal": float(np.median(stay / goals)),
            "mean_abs_stay_minus_goal": float(np.abs(stay - goals).mean()),
            "mean_abs_decoded_minus_goal": float(np.abs(decoded - goals).mean()),
            "tasks": [
                {"goal": float(g), "decoded": float(d), "stay": float(s), "score": float(sc)}
                for g, d, s, sc in sorted(
                    zip(goals, decoded, stay, results[split]["scores"], strict=True), key=lambda r: abs(r[0])
                )
            ],
        }
    return out


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("run_dir")
    parser.add_argument("--sac-epochs", type=int, default=0)
    parser.add_argument("--out", type=Path)
    args = parser.parse_args(argv)
    exp = load_experiment(args.run_dir)
    steps = [{"sac_only_epochs": 0, **measure(exp)}]
    for k in range(args.sac_epochs):
        exp.train_policy()
        steps.append({"sac_only_epochs": k + 1, **measure(exp)})
    for s in steps:
        print(
            f"after {s['sac_only_epochs']} SAC-only epochs: "
            + " | ".join(
                f"{split} score {s[split]['score']:.3f}, stays at {s[split]['median_stay_over_goal']:.3f} x goal, "
                f"|stay - goal| {s[split]['mean_abs_stay_minus_goal']:.3f}, "
                f"|decoded - goal| {s[split]['mean_abs_decoded_minus_goal']:.3f}"
                for split in ("test", "ood")
            )
        )
    if args.out:
        record = {"run": Path(args.run_dir).name, "epoch": exp.epoch, "steps": steps}
        atomic_write_text(args.out, strict_dumps(record, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
