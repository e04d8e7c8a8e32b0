"""Is the equivariant encoder slow to learn, or is the symmetric inference problem harder?

Collects a preset's warm-up epochs (held random actions, as in training), then trains the
encoder's GRU with a linear head, supervised, to regress the *active* task parameter (scaled by
1/10) from the context after each step: no ELBO, no mixture, no policy. Three probes:

- ``declared``: the equivariant GRU and head on the buffer as collected (train tasks only);
- ``trivial``: plain layers on the same data. Train goals lie on one side, so a plain GRU may use
  that (g > 0 on Toy1D) where an equivariant one must read the side from the trajectory;
- ``trivial-mirrored``: plain layers on data in which every sequence and its target are moved by
  a random group element (the declared representations): the symmetric problem without
  equivariant layers. If it learns as slowly as ``declared``, the layers are not the culprit.

    python benchmarks/probes/regression_probe.py PRESET [key=value ...] [--steps 400] [--every 50]
        [--probes declared trivial trivial-mirrored] [--out FILE]
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np
import torch

from stable_metarl.algorithms.stable import StableExperiment
from stable_metarl.config import apply_overrides, load_preset, parse_overrides
from stable_metarl.envs.nonstationary import TaskSchedule
from stable_metarl.nn import EquivariantLinear
from stable_metarl.spaces import build_spaces
from stable_metarl.utils.io import atomic_write_text, strict_dumps

TARGET_SCALE = 0.1  # Toy goals reach 25: keeps the regression targets near the GRU's output scale


def active_targets(exp: StableExperiment, rows: torch.Tensor, times: torch.Tensor) -> torch.Tensor:
    """The task parameter active at (row, time): (N, M, n)."""
    out = []
    for r, ts in zip(rows.tolist(), times.tolist(), strict=True):
        task = exp.train_tasks[int(exp.replay.task_id[r])]
        schedule = task.tasks if isinstance(task, TaskSchedule) else (task,)  # stationary: one segment
        out.append([schedule[s].target for s in exp.replay.segment[r, ts].tolist()])
    return torch.tensor(np.array(out), dtype=torch.float32) * TARGET_SCALE


def mirror_matrices(exp: StableExperiment) -> tuple[torch.Tensor, torch.Tensor]:
    """The declared group's matrices on transitions and on the task parameter, (|G|, d, d)."""
    enc = exp.cfg.encoder
    spaces = build_spaces(
        exp.env.symmetry,
        latent_dim=enc.latent_dim,
        num_clusters=enc.num_clusters,
        num_channels=enc.num_channels,
        equivariant=True,
    )
    as_t = lambda rep: torch.tensor(rep.matrices, dtype=torch.float32)  # noqa: E731
    return as_t(spaces.transition), as_t(spaces.latent)


def probe(preset: str, overrides: dict, name: str, steps: int, every: int, seed: int) -> list[float]:
    group = "declared" if name == "declared" else "trivial"
    cfg = apply_overrides(load_preset(preset), {**overrides, "env.group": group, "train.seed": seed})
    if cfg.train.initial_epochs < 2:  # the last warm-up epoch already trains the encoder
        raise ValueError(f"train.initial_epochs={cfg.train.initial_epochs}: the probe needs >= 2 warm-up epochs")
    exp = StableExperiment(cfg)
    for _ in range(cfg.train.initial_epochs - 1):  # warm-up collection only: nothing trained yet
        exp.run_epoch()
    mirror = mirror_matrices(exp) if name == "trivial-mirrored" else None
    encoder, replay = exp.agent.encoder, exp.replay
    head = EquivariantLinear(encoder.gru.rho_hidden, exp.agent.spaces.latent)
    reads = [p for n, p in encoder.named_parameters() if n.startswith(("gru.", "features."))]
    opt = torch.optim.Adam([*reads, *head.parameters()], lr=cfg.encoder.lr)
    n_rows, per_row = 16, 16
    curve, window, t0 = [], [], time.perf_counter()
    for step in range(1, steps + 1):
        rows = torch.randint(0, replay.size, (n_rows,))
        times = torch.randint(0, replay.horizon, (n_rows, per_row))
        length = int(times.max()) + 1
        seq = replay.transitions(
            rows[:, None].expand(n_rows, length), torch.arange(length)[None].expand(n_rows, length)
        )
        target = active_targets(exp, rows, times)
        if mirror is not None:
            g = torch.randint(0, mirror[0].shape[0], (n_rows,))
            seq = torch.einsum("bij,blj->bli", mirror[0][g], seq)
            target = torch.einsum("bij,bmj->bmi", mirror[1][g], target)
        pred = head(encoder.states_at(seq, times + 1))  # context up to and including step t
        loss = ((pred - target) ** 2).mean()
        opt.zero_grad(set_to_none=True)
        loss.backward()
        opt.step()
        window.append(loss.item())
        if step % every == 0:
            curve.append(float(np.mean(window)))
            window = []
            print(f"{name:17s} step {step:5d}  mse {curve[-1]:.4f}  ({time.perf_counter() - t0:.0f} s)", flush=True)
    return curve


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("preset")
    parser.add_argument("overrides", nargs="*", help="key=value config overrides")
    parser.add_argument("--steps", type=int, default=400)
    parser.add_argument("--every", type=int, default=50)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--probes", nargs="+", default=["declared", "trivial", "trivial-mirrored"],
                        choices=["declared", "trivial", "trivial-mirrored"])  # fmt: skip
    parser.add_argument("--out", type=Path, default=None, help="write the curves as JSON here")
    args = parser.parse_args(argv)
    overrides = parse_overrides(args.overrides)
    torch.manual_seed(args.seed)
    curves = {name: probe(args.preset, overrides, name, args.steps, args.every, args.seed) for name in args.probes}
    if args.out is not None:
        record = {"preset": args.preset, "overrides": overrides, "steps": args.steps, "every": args.every,
                  "seed": args.seed, "mse": curves}  # fmt: skip
        atomic_write_text(args.out, strict_dumps(record, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
