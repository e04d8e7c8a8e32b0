"""Is a finished run's weak policy lagging its encoder, or has SAC itself gone wrong?

Evaluates the last checkpoint, then runs ``--epochs`` epochs of SAC updates alone (the encoder,
the decoders and the replay unchanged) and evaluates after each. A policy that only lagged a
moved encoder recovers; one that keeps falling has a critic or policy that diverged. Each
evaluation gives the mean score per split and, per task family, the IQM over its tasks (on
Toy1D-multi the mean is ruled by the few velocity targets nearest 0). The run directory is not
written to.

``--critic-channel-power P`` and ``--target-entropy-factor F`` run those epochs with
``sac.critic_channel_power=P`` or ``sac.target_entropy_factor=F`` instead of the run's own;
``--actions`` evaluates with the policy's mean or with sampled actions (default: the run's
``train.eval_actions``).

    python benchmarks/probes/sac_only_epochs.py RUN_DIR [--epochs 3] [--critic-channel-power P]
        [--target-entropy-factor F] [--actions mean|sample] [--out FILE]
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np
import torch

from stable_metarl.algorithms.runner import load_experiment
from stable_metarl.eval.metrics import iqm
from stable_metarl.eval.probe_options import evaluation_keys
from stable_metarl.utils.io import atomic_write_text, strict_dumps


def scores(exp) -> tuple[dict[str, float], dict[str, dict[str, float]]]:
    """(mean score per split, {split: {family: IQM over the family's tasks}})."""
    torch.manual_seed(0)  # the same evaluation noise at every call
    final, _ = exp.evaluate()
    means = {split: float(np.mean(res["scores"])) for split, res in final.items()}
    families = {}
    for split, res in final.items():
        names = [task.family_name for task in exp.eval_tasks[split]]
        families[split] = {
            name: iqm([s for s, n in zip(res["scores"], names, strict=True) if n == name])
            for name in sorted(set(names))
        }
    return means, families


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("run_dir", type=Path)
    ap.add_argument("--epochs", type=int, default=3)
    ap.add_argument("--critic-channel-power", type=float, default=None)
    ap.add_argument("--target-entropy-factor", type=float, default=None)
    ap.add_argument("--actions", choices=("mean", "sample"), default=None, help="default: the run's")
    ap.add_argument("--out", type=Path)
    args = ap.parse_args(argv)
    if args.epochs < 1:
        ap.error(f"--epochs {args.epochs}: expected at least 1")
    torch.set_num_threads(1)
    exp = load_experiment(args.run_dir, evaluation=evaluation_keys(args.actions))
    if not hasattr(exp, "train_policy"):
        ap.error(f"{args.run_dir}: train.algorithm {exp.cfg.train.algorithm!r} has no SAC-only epoch")
    if args.critic_channel_power is not None:
        if args.critic_channel_power < 0:
            ap.error(f"--critic-channel-power {args.critic_channel_power}: expected a value >= 0")
        if args.critic_channel_power > 0 and exp.cfg.train.policy_input not in ("sample", "oracle"):
            ap.error(f"--critic-channel-power: the run's policy input {exp.cfg.train.policy_input!r} names no channel")
        exp.agent.sac.critic_channel_power = args.critic_channel_power
    if args.target_entropy_factor is not None:
        if args.target_entropy_factor <= 0:
            ap.error(f"--target-entropy-factor {args.target_entropy_factor}: expected a value > 0")
        exp.agent.sac.target_entropy = -args.target_entropy_factor * exp.agent.spaces.action.dim
    means, families = scores(exp)
    rows = [{"sac_only_epochs": 0, "scores": means, "family_iqm": families}]
    for k in range(args.epochs):
        stats = exp.train_policy()  # the last update's SAC statistics
        means, families = scores(exp)
        sac = {n: float(v) for n, v in stats.items()}
        rows.append({"sac_only_epochs": k + 1, "scores": means, "family_iqm": families, "sac": sac})
    for row in rows:
        line = "  ".join(f"{split} {v:.3f}" for split, v in row["scores"].items())
        fams = "  ".join(
            f"{split} {name} IQM {v:.3f}" for split, block in row["family_iqm"].items() for name, v in block.items()
        )
        print(f"after {row['sac_only_epochs']} SAC-only epochs: {line}  ({fams})")
    if args.out:
        power = exp.agent.sac.critic_channel_power
        record = {
            "run_dir": str(args.run_dir),
            "epoch": exp.epoch,
            "critic_channel_power": power,
            "target_entropy": exp.agent.sac.target_entropy,
            "eval_actions": exp.cfg.train.eval_actions,
            "rows": rows,
        }
        atomic_write_text(args.out, strict_dumps(record, indent=2))
        print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
