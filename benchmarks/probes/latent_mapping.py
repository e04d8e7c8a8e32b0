"""How does a finished run's latent encode its task parameter (cheetah-vel's v*, ant-goal's goal)?

Re-encodes every stored episode of the run's replay with the checkpoint's encoder (what SAC reads
after a relabel) and fits z = slope * target + intercept at a few steps of the episode, with the
correlation and the spread of z within one task (a goal in the plane: z = A goal + b, with the
share of each latent axis's variance that the fit explains). Two runs whose latents name the task equally well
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
    target_dim = int(np.size(exp.train_tasks[0].target))
    if exp.cfg.train.policy_input != "sample" or enc.latent_dim != target_dim or exp.cfg.train.channel_slots:
        raise SystemExit(
            f"{run_dir}: expected train.policy_input='sample', encoder.latent_dim={target_dim} (the task "
            f"parameter's dimension) and no channel slots (got {exp.cfg.train.policy_input!r}, "
            f"{enc.latent_dim}, {exp.cfg.train.channel_slots})"
        )
    n = exp.replay.size
    ids = exp.replay.task_id[:n].numpy()
    target = np.array([np.ravel(exp.train_tasks[i].target) for i in ids], dtype=np.float64)  # (n, d)
    exp.relabel()
    z_axis = exp.agent.spaces.num_channels  # the encoding is (channel one-hot, z, ...)
    out = {"epoch": exp.epoch, "env_steps": exp.env_steps, "steps": {}}
    for t in READ_STEPS:
        z = exp.replay.enc[:n, t, z_axis : z_axis + target_dim].numpy().astype(np.float64)
        within = np.mean([z[ids == i].std(axis=0).mean() for i in np.unique(ids) if (ids == i).sum() > 1])
        if target_dim == 1:
            slope, intercept = np.polyfit(target[:, 0], z[:, 0], 1)
            fit = {
                "slope": float(slope),
                "intercept": float(intercept),
                "corr": float(np.corrcoef(z[:, 0], target[:, 0])[0, 1]),
            }
        else:  # z = A target + b by least squares, and the share of z's variance it explains
            design = np.hstack([target, np.ones((n, 1))])
            coef, *_ = np.linalg.lstsq(design, z, rcond=None)
            residual = z - design @ coef
            fit = {
                "matrix": coef[:-1].T.tolist(),
                "offset": coef[-1].tolist(),
                "r2": (1 - residual.var(axis=0) / z.var(axis=0)).tolist(),
            }
        out["steps"][str(t)] = {**fit, "within_task_std": float(within)}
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
        if "slope" in s:
            fit = f"z = {s['slope']:.3f} target + {s['intercept']:.3f}, corr {s['corr']:.3f}"
        else:
            fit = f"z = {np.round(s['matrix'], 3).tolist()} target + ..., R^2 {np.round(s['r2'], 3).tolist()}"
        print(f"epoch {m['epoch']}: {fit} after 100 steps, within-task std {s['within_task_std']:.3f}")
    if args.out:
        atomic_write_text(args.out, strict_dumps(record, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
