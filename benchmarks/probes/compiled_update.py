"""Would ``torch.compile`` make a SAC update of the Toy1D recipe cheaper on the CPU?

A Toy1D update spends most of its time dispatching small operators, not computing (an epoch's
2 048 updates are what a run costs). Compiling could fuse those operators. Three trainers built
from the same seed, each taking the same random batch: the library's eager update; the same
with the policy's and critics' forwards compiled (``torch.compile(module.forward)``); and the
whole ``update`` compiled. Reports the seconds the first calls took (compilation included) and
the milliseconds per update afterwards, the variants alternated over ``--rounds`` so that a busy
machine slows them alike, with each variant's ratio to the eager update in the same round.

    python benchmarks/probes/compiled_update.py [--rounds 5] [--updates 200] [--out FILE]
"""

from __future__ import annotations

import argparse
import logging
import statistics
import sys
import time
import timeit
from pathlib import Path

import torch

from stable_metarl.algorithms.stable import StableExperiment
from stable_metarl.config import apply_overrides, load_preset
from stable_metarl.sac import SACBatch
from stable_metarl.utils.io import atomic_write_json


def experiment(seed: int) -> StableExperiment:
    torch.manual_seed(seed)
    return StableExperiment(apply_overrides(load_preset("toy1d"), {"train.threads": 1}).validate())


def compile_networks(sac) -> None:
    for net in (sac.policy, sac.critic, sac.target_critic):
        net.forward = torch.compile(net.forward, dynamic=False)


def ms_per_update(update, batch: SACBatch, n: int) -> float:
    return timeit.timeit(lambda: update(batch), number=n) / n * 1e3


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--rounds", type=int, default=5)
    parser.add_argument("--updates", type=int, default=200)
    parser.add_argument("--out", type=Path, default=None)
    args = parser.parse_args(argv)
    torch.set_num_threads(1)
    torch._logging.set_logs(dynamo=logging.ERROR)  # graph-break warnings are the expected outcome here
    torch._dynamo.config.recompile_limit = 64  # let the compiled variants settle instead of falling back
    exps = {name: experiment(0) for name in ("eager", "compiled_networks", "compiled_update")}
    sacs = {name: exp.agent.sac for name, exp in exps.items()}
    exp = exps["eager"]
    sp, B, enc = exp.agent.spaces, exp.cfg.sac.batch_size, exp.agent.encoding_dim
    torch.manual_seed(1)
    batch = SACBatch(
        torch.randn(B, sp.state.dim), torch.rand(B, sp.action.dim) * 2 - 1, torch.randn(B),
        torch.randn(B, sp.state.dim), torch.zeros(B), torch.randn(B, enc), torch.randn(B, enc),
    )  # fmt: skip
    compile_networks(sacs["compiled_networks"])
    updates = {
        "eager": sacs["eager"].update,
        "compiled_networks": sacs["compiled_networks"].update,
        "compiled_update": torch.compile(sacs["compiled_update"].update, dynamic=False),
    }
    first_calls_s = {}
    for name, update in updates.items():  # compilation happens in the first calls
        t0 = time.perf_counter()
        for _ in range(20):
            update(batch)
        first_calls_s[name] = time.perf_counter() - t0
    ms: dict[str, list[float]] = {name: [] for name in updates}
    for _ in range(args.rounds):
        for name, update in updates.items():
            ms[name].append(ms_per_update(update, batch, args.updates))
    out = {"preset": "toy1d", "rounds": args.rounds, "updates_per_round": args.updates, "variants": {}}
    for name in updates:
        ratios = [m / e for m, e in zip(ms[name], ms["eager"], strict=True)]
        out["variants"][name] = {
            "first_20_calls_s": first_calls_s[name],
            "ms_per_update": ms[name],
            "ms_median": statistics.median(ms[name]),
            "ratio_to_eager": {"median": statistics.median(ratios), "min": min(ratios), "max": max(ratios)},
        }
        r = out["variants"][name]["ratio_to_eager"]
        print(
            f"{name:18s} first 20 calls {first_calls_s[name]:6.1f} s, then {statistics.median(ms[name]):5.2f} ms "
            f"an update (x{r['median']:.2f} [{r['min']:.2f}, {r['max']:.2f}] of eager)"
        )
    if args.out:
        atomic_write_json(args.out, out)
    return 0


if __name__ == "__main__":
    sys.exit(main())
