"""Does a finished run score more when it acts with its stochastic policy, and in which part of
the episode? The evaluation protocol acts with the policy's mean. Here the last checkpoint is
evaluated on its evaluation tasks again, with actions sampled from the policy in a stretch of
steps [start, stop) and the mean elsewhere. A gain from sampling late in the episode says that the
agent, once it stops moving, also stops learning where the goal is: the moves around where it
stays are what the inference needs. A gain from sampling early says the approach lacks
information.

    python benchmarks/probes/stochastic_actions.py RUN_DIR [--stretches 0:0 0:200 0:40 40:200]
        [--out FILE]

``0:0`` is the protocol itself (the mean at every step).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np
import torch

from stable_metarl.algorithms.runner import load_experiment
from stable_metarl.eval.evaluator import evaluate
from stable_metarl.eval.sampled_stretch import SampledInStretch, parse_stretch
from stable_metarl.utils.io import atomic_write_text, strict_dumps

#: where the agent stays: its mean position over the episode's last steps
STAY_STEPS = 50


def evaluate_stretch(exp, start: int, stop: int) -> dict:
    """Per split: the mean normalised score, and how far from the (last) goal the agent stays."""
    torch.manual_seed(0)  # the same policy noise for every stretch
    results, rollouts = evaluate(
        SampledInStretch(exp.agent, start, stop),
        exp.env,
        exp.eval_tasks,
        stochastic_first_action=exp.cfg.train.symmetry_breaking == "stochastic_first_action",
    )
    record = {}
    for split, tasks in exp.eval_tasks.items():
        goals = np.array([np.asarray(getattr(t, "tasks", [t])[-1].target, dtype=np.float64) for t in tasks])
        stay = rollouts[split].next_obs[:, -STAY_STEPS:, : goals.shape[1]].cpu().numpy().mean(1)
        record[split] = {
            "score": results[split]["score"],
            "mean_stay_goal_distance": float(np.linalg.norm(stay - goals, axis=1).mean()),
        }
    return record


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("run_dir")
    parser.add_argument("--stretches", type=parse_stretch, nargs="+", default=[(0, 0), (0, 200), (0, 40), (40, 200)])
    parser.add_argument("--out", type=Path)
    args = parser.parse_args(argv)
    exp = load_experiment(args.run_dir)
    record = {"run_dir": Path(args.run_dir).name, "stay_steps": STAY_STEPS, "stretches": []}
    for start, stop in args.stretches:
        row = {"sampled_steps": [start, stop], **evaluate_stretch(exp, start, stop)}
        record["stretches"].append(row)
        print(
            f"actions sampled in steps [{start}, {stop}): "
            + "; ".join(
                f"{split} score {r['score']:.3f}, stays {r['mean_stay_goal_distance']:.2f} from the goal"
                for split, r in row.items()
                if split != "sampled_steps"
            ),
            flush=True,
        )
    if args.out:
        atomic_write_text(args.out, strict_dumps(record, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
