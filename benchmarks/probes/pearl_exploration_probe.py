"""Why does a finished PEARL run score worse after its exploration episodes than zero-shot?

Per evaluation task: one exploration episode acting on the prior mean z = 0 (the same start as
the zero-shot episode, without its per-step updates), its mean reward, and the return of a
scored episode acting on the posterior mean of that episode's transitions; next to it the
zero-shot return (z updated every step from the episode so far). On a 1-D task parameter
(cheetah-vel's v*) the table is sorted by it, so that a reward that names two parameters (|v - v*|
from one gait's velocity v) shows as the tasks on either side of that velocity. Writes --out
(JSON) if given.

    python benchmarks/probes/pearl_exploration_probe.py RUN_DIR [--split test] [--out FILE]
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np
import torch

from stable_metarl.algorithms.pearl import context_sums, posterior_mean
from stable_metarl.algorithms.runner import load_experiment
from stable_metarl.collection import rollout
from stable_metarl.eval.evaluator import rollout_results
from stable_metarl.utils.io import atomic_write_text, strict_dumps


def probe_run(run_dir: Path, split: str) -> dict:
    torch.manual_seed(0)
    exp = load_experiment(run_dir)
    if exp.cfg.train.algorithm != "pearl":
        raise SystemExit(f"{run_dir}: train.algorithm={exp.cfg.train.algorithm!r}, expected 'pearl'")
    tasks = exp.eval_tasks[split]
    env = exp.env.batched(len(tasks))
    agent = exp.agent
    z0 = torch.zeros(len(tasks), exp.cfg.pearl.latent_dim)
    explore = rollout(agent, agent.belief(z=z0), env, tasks, deterministic=True)
    z = posterior_mean(*context_sums(agent, explore))
    after = rollout_results(exp.env, tasks, rollout(agent, agent.belief(z=z), env, tasks, deterministic=True))
    zero_shot = rollout_results(exp.env, tasks, rollout(agent, agent.belief(), env, tasks, deterministic=True))
    rows = [
        {
            "target": np.asarray(task.target).astype(float).tolist(),
            "exploration_mean_reward": float(explore.rew[b].mean()),
            "return_after_exploration": float(after["returns"][b]),
            "return_zero_shot": float(zero_shot["returns"][b]),
        }
        for b, task in enumerate(tasks)
    ]
    rows.sort(key=lambda r: r["target"])
    return {
        "run_dir": str(run_dir),
        "split": split,
        "tasks": rows,
        "mean_return_after_exploration": float(np.mean(after["returns"])),
        "mean_return_zero_shot": float(np.mean(zero_shot["returns"])),
    }


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("run_dir", type=Path)
    parser.add_argument("--split", default="test", choices=["test", "ood"])
    parser.add_argument("--out", type=Path, default=None)
    args = parser.parse_args(argv)
    res = probe_run(args.run_dir, args.split)
    print("| target | exploration's mean reward | return after it | zero-shot return |")
    print("|---|---|---|---|")
    for r in res["tasks"]:
        target = ", ".join(f"{t:.2f}" for t in r["target"])
        print(
            f"| {target} | {r['exploration_mean_reward']:.2f} | {r['return_after_exploration']:.1f} | "
            f"{r['return_zero_shot']:.1f} |"
        )
    after, zero_shot = res["mean_return_after_exploration"], res["mean_return_zero_shot"]
    print(f"mean: after exploration {after:.1f}, zero-shot {zero_shot:.1f}")
    if args.out is not None:
        atomic_write_text(args.out, strict_dumps(res, indent=2))
        print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
