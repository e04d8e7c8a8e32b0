"""How much of an epoch's ELBO steps can hide behind its SAC updates: the same work (ELBO steps
and SAC updates on a Toy1D warm-up buffer) done one after the other in one thread, at once in two
Python threads of one process, and at once with the ELBO in the worker process that
``train.parallel_inference`` uses. Run it on idle cores: the ratios are what it measures.

    python benchmarks/probes/inference_overlap.py [--elbo-steps 64] [--sac-updates 512] [--repeats 3] [--out FILE]
"""

from __future__ import annotations

import argparse
import sys
import threading
import time
from pathlib import Path

import numpy as np
import torch

from stable_metarl.algorithms.inference_worker import InferenceWorker, inference_state
from stable_metarl.algorithms.stable import StableExperiment
from stable_metarl.config import apply_overrides, load_preset
from stable_metarl.utils.io import atomic_write_text, strict_dumps


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--preset", default="toy1d")
    parser.add_argument("--elbo-steps", type=int, default=64)
    parser.add_argument("--sac-updates", type=int, default=512)
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--out", type=Path)
    args = parser.parse_args(argv)
    torch.set_num_threads(1)
    cfg = apply_overrides(load_preset(args.preset), {"train.seed": 10, "train.threads": 1}).validate()
    exp = StableExperiment(cfg)
    for _ in range(cfg.train.initial_epochs):  # the warm-up buffer
        exp.collect()
        exp.epoch += 1

    def elbo() -> None:
        for _ in range(args.elbo_steps):
            exp.elbo.step(exp.replay)

    def sac() -> None:
        for _ in range(args.sac_updates):
            exp.agent.sac.update(exp.sac_batch())

    def threads() -> None:
        worker = threading.Thread(target=elbo)
        worker.start()
        sac()
        worker.join()

    process = InferenceWorker(cfg, exp.replay)

    def in_process_worker() -> None:
        process.submit(inference_state(exp.agent, exp.elbo), exp.replay, args.elbo_steps, 0.0, torch.get_rng_state())
        sac()
        process.result()

    ways = {"one after the other": lambda: (elbo(), sac()), "two threads": threads, "worker process": in_process_worker}
    seconds: dict[str, list[float]] = {name: [] for name in ways}
    try:
        in_process_worker()  # the worker builds its modules once; not timed
        for _ in range(args.repeats):  # the ways alternate, so drifts in machine speed hit all alike
            for name, run in ways.items():
                t0 = time.perf_counter()
                run()
                seconds[name].append(time.perf_counter() - t0)
    finally:
        process.close()
    base = np.array(seconds["one after the other"])
    result = {
        "preset": args.preset,
        "elbo_steps": args.elbo_steps,
        "sac_updates": args.sac_updates,
        "seconds": seconds,
        "speedup_median_min_max": {
            name: [float(np.median(r)), float(r.min()), float(r.max())]
            for name in ways
            for r in [base / np.array(seconds[name])]
        },
    }
    for name, (med, lo, hi) in result["speedup_median_min_max"].items():
        print(f"{name}: {np.median(seconds[name]):.2f} s, {med:.2f}x [{lo:.2f}, {hi:.2f}]")
    if args.out:
        atomic_write_text(args.out, strict_dumps(result, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
