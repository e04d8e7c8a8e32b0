"""Trace a finished Toy1D run's evaluation episodes on its smallest test goals.

Prints, for the ``--goals`` test tasks nearest the origin, the position x, the action a, the
policy's latent sample z and the cluster probabilities at a few steps, and writes them to
RUN_DIR/trace_small_goals.json. This is how the stall near x = 0 was found: a sharp, correct
posterior and a policy that still outputs a ~ 0 there.

    python benchmarks/probes/toy1d_trace.py RUN_DIR [--goals 8] [--split test]
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np
import torch

from stable_metarl.algorithms.runner import load_experiment
from stable_metarl.utils.io import atomic_write_text, strict_dumps

STEPS = [0, 1, 2, 3, 4, 6, 8, 12, 20, 40, 80, 199]


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("run_dir", type=Path)
    parser.add_argument("--goals", type=int, default=8)
    parser.add_argument("--split", default="test", choices=["test", "ood"])
    args = parser.parse_args(argv)
    torch.manual_seed(0)  # the episode's latent-sampling noise: reproducible episodes
    exp = load_experiment(args.run_dir)
    tasks = exp.eval_tasks[args.split]
    ro = exp.evaluate()[1][args.split]
    goals = np.array([float(t.target[0]) for t in tasks])
    out = []
    for i in np.argsort(np.abs(goals))[: args.goals]:
        steps = [
            {
                "t": t,
                "x": float(ro.next_obs[i, t, 0]),
                "a": float(ro.act[i, t, 0]),
                "z": float(ro.enc[i, t, exp.agent.spaces.num_channels]),
                "probs": [round(float(p), 3) for p in ro.posterior_probs[i, t]],
            }
            for t in STEPS
            if t < ro.act.shape[1]
        ]
        out.append({"goal": float(goals[i]), "return": float(ro.returns[i]), "steps": steps})
        print(f"g = {goals[i]:6.2f}  return {float(ro.returns[i]):8.1f}")
        for s in steps:
            print(f"   t={s['t']:3d}  x={s['x']:6.2f}  a={s['a']:5.2f}  z={s['z']:6.2f}  q={s['probs']}")
    atomic_write_text(args.run_dir / "trace_small_goals.json", strict_dumps(out, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
