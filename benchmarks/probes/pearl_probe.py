"""Does a finished PEARL run's policy use its task variable z?

PEARL's own protocol (exploration episodes, then the posterior mean) is run on the run's test
and OOD tasks, and the scored episode is repeated with z taken from another task's posterior
(each task gets the next one's) and with z = 0 (the prior mean). A policy that reads z scores
lower with the wrong one; one that ignores it scores the same. Also reported: how far apart the
tasks' posterior means are (their spread over the mean posterior std) and, on 1-D toy envs, the
correlation of each latent dimension with the target; and the two losses that train the encoder
(the critic's and the weighted KL, from the run's metrics). Writes --out (JSON) if given.

    python benchmarks/probes/pearl_probe.py RUN_DIR [RUN_DIR ...] [--out FILE]
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np
import torch

from stable_metarl.algorithms.runner import load_experiment
from stable_metarl.collection import rollout
from stable_metarl.eval.evaluator import rollout_results
from stable_metarl.eval.metrics import iqm
from stable_metarl.utils.io import atomic_write_text, read_metrics, strict_dumps


def probe_run(run_dir: Path) -> dict:
    torch.manual_seed(0)
    exp = load_experiment(run_dir)
    if exp.cfg.train.algorithm != "pearl":
        raise ValueError(f"{run_dir}: train.algorithm={exp.cfg.train.algorithm!r}, expected 'pearl'")
    agent, n = exp.agent, exp.cfg.pearl.latent_dim
    out = {"run_dir": str(run_dir), "splits": {}}
    for split, tasks in exp.eval_tasks.items():
        env = exp.env.batched(len(tasks))
        z, std = exp.explore(env, tasks)
        variants = {"own z": z, "next task's z": z.roll(1, dims=0), "z = 0": torch.zeros_like(z)}
        scores = {}
        for name, zv in variants.items():
            r = rollout_results(exp.env, tasks, rollout(agent, agent.belief(z=zv), env, tasks, deterministic=True))
            scores[name] = {"iqm": iqm(np.asarray(r["scores"])), "mean": r["score"]}
        targets = np.array([np.asarray(t.target, dtype=np.float64).ravel()[0] for t in tasks])
        corr = [float(np.corrcoef(z[:, d].numpy(), targets)[0, 1]) for d in range(n)]
        out["splits"][split] = {
            "scores": scores,
            "z_spread_over_posterior_std": float(z.std(0).mean() / std.mean()),
            "corr_z_target": corr,
        }
    # the two losses that train PEARL's encoder, over the run's last 10 epochs
    rows = read_metrics(Path(run_dir) / "metrics.jsonl")
    rows = [r for r in rows if "pearl/kl" in r][-10:]
    out["critic_loss"] = float(np.mean([r["sac/critic_loss"] for r in rows]))
    # pearl/kl is per task; the loss sums it over the meta-batch
    out["weighted_kl"] = (
        float(np.mean([r["pearl/kl"] for r in rows])) * exp.cfg.pearl.kl_weight * exp.cfg.pearl.meta_batch
    )
    return out


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("run_dirs", nargs="+", type=Path)
    parser.add_argument("--out", type=Path)
    args = parser.parse_args(argv)
    runs = []
    for run_dir in args.run_dirs:
        r = probe_run(run_dir)
        runs.append(r)
        print(f"{run_dir}: critic loss {r['critic_loss']:.3f}, weighted KL {r['weighted_kl']:.3f} (last 10 epochs)")
        for split, s in r["splits"].items():
            cells = "  ".join(f"{k}: IQM {v['iqm']:.3f}" for k, v in s["scores"].items())
            corr = ", ".join(f"{c:+.2f}" for c in s["corr_z_target"])
            print(
                f"{run_dir} {split}: {cells}  | z spread / posterior std {s['z_spread_over_posterior_std']:.2f}"
                f"  corr(z_d, target) [{corr}]"
            )
    if args.out:
        args.out.parent.mkdir(parents=True, exist_ok=True)
        atomic_write_text(args.out, strict_dumps({"runs": runs}, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
