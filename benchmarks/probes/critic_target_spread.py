"""How far apart do a finished run's task channels put their critic targets?

Draws ``--batches`` SAC batches from the last checkpoint's replay (with their stored encodings),
computes the critic targets, and gives per task channel (the encoding's one-hot) the number of
transitions, the targets' std, and the weight each transition of the channel would get from
``sac.critic_channel_power`` p = 1 and 2 (weights of mean 1 over the batch).

    python benchmarks/probes/critic_target_spread.py RUN_DIR [--batches 3] [--out FILE]
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import torch

from stable_metarl.algorithms.runner import load_experiment
from stable_metarl.algorithms.stable import sac_batch
from stable_metarl.sac import critic_target, encoding_channel
from stable_metarl.sac.losses import channel_weights
from stable_metarl.utils.io import atomic_write_text, strict_dumps

POWERS = (1.0, 2.0)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("run_dir", type=Path)
    parser.add_argument("--batches", type=int, default=3)
    parser.add_argument("--out", type=Path, default=None)
    args = parser.parse_args(argv)
    if args.batches < 1:
        parser.error(f"--batches {args.batches}: expected at least 1")
    torch.set_num_threads(1)
    torch.manual_seed(0)
    exp = load_experiment(args.run_dir)
    if exp.cfg.train.algorithm != "stable" or exp.cfg.train.policy_input not in ("sample", "oracle"):
        parser.error(f"{args.run_dir}: expected a STABLE run whose encodings name a task channel")
    sac, C = exp.agent.sac, exp.cfg.encoder.num_channels
    rows = []
    for i in range(args.batches):
        batch = sac_batch(exp.agent, exp.replay, exp.cfg.sac.batch_size, encode_on_the_fly=False)
        channel = encoding_channel(batch.enc, C)
        with torch.no_grad():
            y = critic_target(batch, sac.policy, sac.target_critic, sac.alpha, sac.gamma, sac.reward_scale)
        weights = {p: channel_weights(y, channel, p) for p in POWERS}
        for c in range(C):
            members = channel == c
            if not members.any():
                continue
            row = {
                "batch": i,
                "channel": c,
                "transitions": int(members.sum()),
                "target_std": float(y[members].std()) if members.sum() > 1 else float("nan"),
            }
            row |= {f"weight_power{p:g}": float(w[members][0]) for p, w in weights.items()}
            rows.append(row)
            print("  ".join(f"{k} {v:.4g}" if isinstance(v, float) else f"{k} {v}" for k, v in row.items()))
    if args.out:
        atomic_write_text(args.out, strict_dumps({"run_dir": str(args.run_dir), "rows": rows}, indent=2))
        print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
