"""How does a finished run's latent encode a one-dimensional task parameter (cheetah-vel's v*)?

Re-encodes every stored episode of the run's replay with the checkpoint's encoder (what SAC reads
after a relabel) and fits z = slope * target + intercept at a few steps of the episode, with the
correlation and the spread of z within one task. Two runs whose latents name the task equally well
(|corr| near 1, similar |slope|) but learn differently point at the policy, not the encoder. Extra
checkpoints (copies of the run's ``last.pt`` taken while it trained) show whether the mapping that
SAC learns on drifts.

    python benchmarks/probes/latent_mapping.py RUN_DIR [--checkpoint FILE ...] [--out FILE]
"""

from __future__ import annotations

import argparse
import os
import shutil
import sys
import tempfile
from pathlib import Path

import numpy as np

from stable_metarl.algorithms.runner import load_experiment
from stable_metarl.utils.io import atomic_write_text, strict_dumps

#: steps of the episode whose encoding is read
READ_STEPS = (1, 5, 20, 100)


def mapping(run_dir: Path) -> dict:
    exp = load_experiment(run_dir)
    enc = exp.cfg.encoder
    if exp.cfg.train.policy_input != "sample" or enc.latent_dim != 1 or exp.cfg.train.channel_slots:
        raise SystemExit(
            f"{run_dir}: expected train.policy_input='sample', encoder.latent_dim=1 and no channel slots "
            f"(got {exp.cfg.train.policy_input!r}, {enc.latent_dim}, {exp.cfg.train.channel_slots})"
        )
    n = exp.replay.size
    ids = exp.replay.task_id[:n].numpy()
    target = np.array([float(np.ravel(exp.train_tasks[i].target)[0]) for i in ids])
    exp.relabel()
    z_axis = exp.agent.spaces.num_channels  # the encoding is (channel one-hot, z, ...)
    out = {"epoch": exp.epoch, "env_steps": exp.env_steps, "steps": {}}
    for t in READ_STEPS:
        z = exp.replay.enc[:n, t, z_axis].numpy().astype(np.float64)
        slope, intercept = np.polyfit(target, z, 1)
        within = np.mean([z[ids == i].std() for i in np.unique(ids) if (ids == i).sum() > 1])
        out["steps"][str(t)] = {
            "slope": float(slope),
            "intercept": float(intercept),
            "corr": float(np.corrcoef(z, target)[0, 1]),
            "within_task_std": float(within),
        }
    return out


def at_checkpoint(run_dir: Path, checkpoint: Path) -> dict:
    """The mapping of another checkpoint of the same run (a scratch run dir that links it)."""
    scratch = Path(tempfile.mkdtemp())
    try:
        shutil.copy(run_dir / "config.yaml", scratch / "config.yaml")
        (scratch / "checkpoints").mkdir()
        os.symlink(checkpoint.resolve(), scratch / "checkpoints" / "last.pt")
        return mapping(scratch)
    finally:
        shutil.rmtree(scratch)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("run_dir", type=Path)
    parser.add_argument("--checkpoint", type=Path, action="append", default=[])
    parser.add_argument("--out", type=Path)
    args = parser.parse_args(argv)
    record = {"run_dir": args.run_dir.name, "last": mapping(args.run_dir)}
    record["checkpoints"] = [at_checkpoint(args.run_dir, c) for c in args.checkpoint]
    for m in [record["last"], *record["checkpoints"]]:
        s = m["steps"]["100"]
        print(
            f"epoch {m['epoch']}: z = {s['slope']:.3f} target + {s['intercept']:.3f} after 100 steps, "
            f"corr {s['corr']:.3f}, within-task std {s['within_task_std']:.3f}"
        )
    if args.out:
        atomic_write_text(args.out, strict_dumps(record, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
