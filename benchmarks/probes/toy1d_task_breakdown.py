"""Per evaluation task of a Toy1D run's last checkpoint: score, where the agent is after 5 and 20
steps and at the end, and how far it hovers from the goal over the last 50 steps.

    python benchmarks/probes/toy1d_task_breakdown.py RUN_DIR [--out FILE]
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

from stable_metarl.algorithms.runner import load_experiment
from stable_metarl.utils.io import atomic_write_text, strict_dumps


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("run_dir")
    parser.add_argument("--out", type=Path)
    args = parser.parse_args(argv)
    exp = load_experiment(args.run_dir)
    results, rollouts = exp.evaluate()
    out = {"run_dir": args.run_dir, "epoch": exp.epoch, "splits": {}}
    for split, ro in rollouts.items():
        rows = []
        for b, task in enumerate(exp.eval_tasks[split]):
            g, x = float(task.target[0]), ro.next_obs[b, :, 0].numpy()
            rows.append(
                {
                    "goal": g,
                    "score": results[split]["scores"][b],
                    "x_after_5": float(x[4]),
                    "x_after_20": float(x[19]),
                    "x_end": float(x[-1]),
                    "hover_error_last_50": float(np.abs(x[-50:] - g).mean()),
                }
            )
        rows.sort(key=lambda r: abs(r["goal"]))
        out["splits"][split] = {"score": results[split]["score"], "tasks": rows}
        print(f"{split}: mean score {results[split]['score']:.3f}")
        for r in rows:
            print("  " + "  ".join(f"{k} {v:6.2f}" for k, v in r.items()))
    if args.out:
        atomic_write_text(args.out, strict_dumps(out, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
