"""What a finished run scores when its policy reads a component drawn at another temperature.

With ``policy_input=sample`` the policy reads one mixture component, drawn once per episode from
the posterior (``train.component_temperature`` 1). Below 1 the draw leans to the likeliest
component. Here the last checkpoint is evaluated again on its evaluation tasks at each
temperature, ``--repeats`` times with different random streams (the draw and, under the sampled
protocol, the actions), without touching the run. On the non-stationary Toy1D it also gives the
share of segments after a task change in which the agent reaches the new goal.

    python benchmarks/probes/component_temperature.py RUN_DIR [--temperatures 1 0.2]
        [--repeats 5] [--out FILE]
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np
import torch

from stable_metarl.algorithms.runner import load_experiment
from stable_metarl.eval.readaptation import segment_readaptation
from stable_metarl.utils.io import atomic_write_text, strict_dumps


def reached_after_change(exp, split: str, rollout) -> tuple[float, list[dict]]:
    """Share of the segments after a task change in which the agent comes within a unit of the new
    goal, and the missed ones: the goals before and after the change, and where the agent stood at
    the change and at the segment's end."""
    schedules = exp.eval_tasks[split]
    episodes = segment_readaptation(rollout, schedules, exp.env.base.step_size)
    after = [(b, r) for b, records in enumerate(episodes) for r in records if r["segment"] > 0]
    misses = []
    for b, r in after:
        if r["steps_to_goal"] is None:
            idx, s = np.asarray(rollout.task_index[b]), r["start"]
            changes = np.nonzero(idx[s + 1 :] != idx[s])[0]
            end = s + int(changes[0]) if changes.size else idx.size - 1
            targets = [float(schedules[b].tasks[int(idx[t])].target[0]) for t in (s - 1, s)]
            misses.append(
                {
                    "episode": b,
                    "segment": r["segment"],
                    "previous_goal": targets[0],
                    "goal": targets[1],
                    "x_at_change": float(rollout.obs[b, s, 0]),
                    "x_at_end": float(rollout.next_obs[b, end, 0]),
                }
            )
    return float(np.mean([r["steps_to_goal"] is not None for _, r in after])), misses


def spread(values) -> dict:
    return {"median": float(np.median(values)), "min": float(np.min(values)), "max": float(np.max(values))}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("run_dir", type=Path)
    ap.add_argument("--temperatures", type=float, nargs="+", default=[1.0, 0.2])
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--out", type=Path)
    args = ap.parse_args(argv)
    if any(t <= 0 for t in args.temperatures):
        ap.error(f"--temperatures {args.temperatures}: expected values > 0")
    if args.repeats < 1:
        ap.error(f"--repeats {args.repeats}: expected at least 1")
    torch.set_num_threads(1)
    exp = load_experiment(args.run_dir)
    if exp.cfg.train.policy_input != "sample":
        ap.error(f"{args.run_dir}: train.policy_input is {exp.cfg.train.policy_input!r}; expected 'sample'")
    nonstationary = exp.cfg.env.name == "toy1d-nonstationary"
    rows = []
    for temperature in args.temperatures:
        exp.agent.task_rep.component_temperature = temperature
        per_repeat = []
        for repeat in range(args.repeats):
            torch.manual_seed(repeat)
            final, rollouts = exp.evaluate()
            rec, missed = {}, {}
            for split, ro in rollouts.items():
                scores = np.asarray(final[split]["scores"], dtype=np.float64)
                rec[split] = {"mean": float(scores.mean()), "median": float(np.median(scores))}
                if nonstationary:
                    rec[split]["reached_after_change"], missed[split] = reached_after_change(exp, split, ro)
            per_repeat.append(rec | ({"missed": missed} if nonstationary else {}))
        splits = list(exp.eval_tasks)
        summary = {
            split: {key: spread([r[split][key] for r in per_repeat]) for key in per_repeat[0][split]}
            for split in splits
        }
        rows.append({"temperature": temperature, "summary": summary, "repeats": per_repeat})
        line = "  ".join(
            f"{split} " + " ".join(f"{k} {v['median']:.3f}" for k, v in s.items()) for split, s in summary.items()
        )
        print(f"T={temperature:g}: {line}", flush=True)
    out = {
        "run_dir": str(args.run_dir),
        "env": exp.cfg.env.name,
        "eval_actions": exp.cfg.train.eval_actions,
        "trained_temperature": exp.cfg.train.component_temperature,
        "repeats": args.repeats,
        "rows": rows,
    }
    if args.out:
        atomic_write_text(args.out, strict_dumps(out, indent=2))
        print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
