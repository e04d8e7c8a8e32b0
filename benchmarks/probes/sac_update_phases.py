"""Where a SAC update's time goes at a preset's sizes: the critic target, the critic's forward,
backward and optimiser step, the policy loss's forward (through the frozen critic), its backward
and optimiser steps, and the Polyak average, timed apart on one random batch. The phases are
those of ``SACTrainer.update`` (its checks and statistics aside), in its order.

    python benchmarks/probes/sac_update_phases.py [--preset toy1d] [--updates 300] [--repeats 3] [--out FILE]
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path

import torch

from stable_metarl.algorithms.stable import StableExperiment
from stable_metarl.config import apply_overrides, load_preset
from stable_metarl.sac import SACBatch
from stable_metarl.sac.losses import alpha_loss, critic_loss, critic_target, policy_loss, polyak_update
from stable_metarl.utils.io import atomic_write_json

PHASES = (
    "critic_target",
    "critic_forward",
    "critic_backward",
    "critic_step",
    "policy_forward",
    "policy_backward",
    "policy_step",
    "polyak",
)


def timed_update(sac, batch: SACBatch, totals: dict[str, float]) -> None:
    marks = [time.perf_counter()]
    alpha = sac.alpha
    target = critic_target(batch, sac.policy, sac.target_critic, alpha, sac.gamma, sac.reward_scale, sac.symlog_rewards)
    marks.append(time.perf_counter())
    c_loss, _ = critic_loss(batch, sac.critic, target)
    marks.append(time.perf_counter())
    sac.critic_opt.zero_grad(set_to_none=True)
    c_loss.backward()
    marks.append(time.perf_counter())
    sac.critic_opt.step()
    marks.append(time.perf_counter())
    for p in sac.critic.parameters():
        p.requires_grad_(False)
    p_loss, logp, _ = policy_loss(batch, sac.policy, sac.critic, alpha)
    for p in sac.critic.parameters():
        p.requires_grad_(True)
    a_loss, _ = alpha_loss(sac.log_alpha, logp, sac.target_entropy)
    marks.append(time.perf_counter())
    sac.policy_opt.zero_grad(set_to_none=True)
    sac.alpha_opt.zero_grad(set_to_none=True)
    (p_loss + a_loss).backward()
    marks.append(time.perf_counter())
    sac.policy_opt.step()
    sac.alpha_opt.step()
    marks.append(time.perf_counter())
    polyak_update(sac.critic, sac.target_critic, sac.tau)
    marks.append(time.perf_counter())
    for name, start, end in zip(PHASES, marks[:-1], marks[1:], strict=True):
        totals[name] += end - start


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--preset", default="toy1d")
    parser.add_argument("--updates", type=int, default=300)
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--out", type=Path)
    args = parser.parse_args(argv)
    torch.manual_seed(0)
    torch.set_num_threads(1)
    cfg = apply_overrides(load_preset(args.preset), {"train.threads": 1}).validate()
    exp = StableExperiment(cfg)
    sac, spaces = exp.agent.sac, exp.agent.spaces
    obs, act, enc, n = spaces.state.dim, spaces.action.dim, exp.agent.encoding_dim, cfg.sac.batch_size
    batch = SACBatch(
        torch.randn(n, obs), torch.rand(n, act) * 2 - 1, torch.randn(n), torch.randn(n, obs),
        torch.zeros(n), torch.randn(n, enc), torch.randn(n, enc),
    )  # fmt: skip
    warm = dict.fromkeys(PHASES, 0.0)
    for _ in range(30):  # plans, allocator, optimiser states
        timed_update(sac, batch, warm)
    repeats = []
    for _ in range(args.repeats):
        totals = dict.fromkeys(PHASES, 0.0)
        for _ in range(args.updates):
            timed_update(sac, batch, totals)
        repeats.append({k: v / args.updates * 1e3 for k, v in totals.items()})
    ms = {k: statistics.median(r[k] for r in repeats) for k in PHASES}
    total = sum(ms.values())
    for k in PHASES:
        print(f"{k:16s} {ms[k]:6.3f} ms  {ms[k] / total:5.1%}")
    print(f"{'update':16s} {total:6.3f} ms")
    if args.out:
        atomic_write_json(
            args.out,
            {"preset": args.preset, "updates": args.updates, "repeats": repeats, "median_ms": ms, "update_ms": total},
        )
    return 0


if __name__ == "__main__":
    sys.exit(main())
