"""External sanity check of the SAC core alone (trivial group, no encoder) on Pendulum-v1.

3 seeds, every seed reported: mean return of the last 10 episodes within 20 000 env steps,
and update throughput against a minimal plain-PyTorch SAC update of the same sizes, measured in
the same run. Writes benchmarks/results/sac_pendulum.json.

    python benchmarks/sac_pendulum.py [--steps 20000] [--seeds 0 1 2]
"""

from __future__ import annotations

import argparse
import copy
import json
import statistics
import sys
import time
from pathlib import Path

import gymnasium as gym
import numpy as np
import torch
from torch import nn

from stable_metarl.sac import EnsembleCritic, Policy, SACBatch, SACTrainer
from stable_metarl.spaces import AgentSpaces
from stable_metarl.symmetry import Representation, cluster_permutation, trivial_group
from stable_metarl.utils.io import atomic_write_text, strict_dumps

RESULTS = Path(__file__).parent / "results" / "sac_pendulum.json"
PER_SEED = Path(__file__).parent / "results" / "sac_pendulum"
HIDDEN, BATCH = 256, 256


def make_sac(lr=3e-4):
    g = trivial_group()
    t = Representation.trivial(g)
    sp = AgentSpaces(g, t.copies(3), t, t, cluster_permutation(g, 1), 1)
    enc = t  # a constant 1-d "task encoding": the core sees no task
    pol, q = Policy(sp, enc, HIDDEN, 2), EnsembleCritic(sp, enc, HIDDEN, 2)
    return SACTrainer(
        pol,
        q,
        action_dim=1,
        lr=lr,
        gamma=0.99,
        tau=0.005,
        reward_scale=1.0,
        target_entropy_factor=1.0,
        init_alpha=1.0,
        learn_alpha=True,
    )


def run_seed(seed: int, steps: int, start: int = 1000) -> dict:
    torch.manual_seed(seed)
    rng = np.random.default_rng(seed)
    env = gym.make("Pendulum-v1")
    sac = make_sac()
    N = steps
    buf = {k: torch.zeros(N, d) for k, d in (("obs", 3), ("act", 1), ("next", 3))}
    rew = torch.zeros(N)
    obs, _ = env.reset(seed=seed)
    ep_ret, returns = 0.0, []
    t0 = time.perf_counter()
    for t in range(steps):
        if t < start:
            a = rng.uniform(-1, 1, 1)
        else:
            with torch.no_grad():
                a = sac.policy(torch.as_tensor(obs, dtype=torch.float32)[None], torch.zeros(1, 1))[0][0].numpy()
        nxt, r, term, trunc, _ = env.step(2.0 * a)  # tanh output scaled to Pendulum's [-2, 2]
        buf["obs"][t], buf["act"][t], buf["next"][t], rew[t] = (
            torch.as_tensor(obs),
            torch.as_tensor(a),
            torch.as_tensor(nxt),
            r,
        )
        ep_ret += r
        obs = nxt
        if term or trunc:
            returns.append(ep_ret)
            ep_ret = 0.0
            obs, _ = env.reset()
        if t >= start:
            idx = torch.randint(0, t + 1, (BATCH,))
            z = torch.zeros(BATCH, 1)
            sac.update(SACBatch(buf["obs"][idx], buf["act"][idx], rew[idx], buf["next"][idx], torch.zeros(BATCH), z, z))
    return {
        "seed": seed,
        "last10_mean_return": float(np.mean(returns[-10:])),
        "episodes": len(returns),
        "returns": [float(x) for x in returns],
        "wall_clock_s": time.perf_counter() - t0,
    }


def plain_update_fn():
    """A minimal plain SAC update of the same sizes: two nn.Sequential critics, one policy."""

    def mlp(i, o):
        return nn.Sequential(
            nn.Linear(i, HIDDEN), nn.ReLU(), nn.Linear(HIDDEN, HIDDEN), nn.ReLU(), nn.Linear(HIDDEN, o)
        )

    pol, q1, q2 = mlp(4, 2), mlp(5, 1), mlp(5, 1)
    t1, t2 = copy.deepcopy(q1), copy.deepcopy(q2)
    log_alpha = torch.zeros((), requires_grad=True)
    opt_p = torch.optim.Adam(pol.parameters(), 3e-4)
    opt_q = torch.optim.Adam(list(q1.parameters()) + list(q2.parameters()), 3e-4)
    opt_a = torch.optim.Adam([log_alpha], 3e-4)

    def sample(x):
        mean, log_std = pol(x).chunk(2, -1)
        log_std = log_std.clamp(-20, 2)
        u = mean + log_std.exp() * torch.randn_like(mean)
        logp = (-0.5 * ((u - mean) / log_std.exp()) ** 2 - log_std - 0.9189385).sum(-1)
        logp = logp - (2 * (0.6931472 - u - nn.functional.softplus(-2 * u))).sum(-1)
        return torch.tanh(u), logp

    def update(b: SACBatch):
        alpha = log_alpha.exp().detach()
        with torch.no_grad():
            a2, lp2 = sample(torch.cat([b.next_obs, b.next_enc], -1))
            x2 = torch.cat([b.next_obs, a2, b.next_enc], -1)
            y = b.rew + 0.99 * (torch.min(t1(x2), t2(x2)).squeeze(-1) - alpha * lp2)
        x = torch.cat([b.obs, b.act, b.enc], -1)
        lq = 0.5 * ((q1(x).squeeze(-1) - y) ** 2).mean() + 0.5 * ((q2(x).squeeze(-1) - y) ** 2).mean()
        opt_q.zero_grad()
        lq.backward()
        opt_q.step()
        a, lp = sample(torch.cat([b.obs, b.enc], -1))
        xa = torch.cat([b.obs, a, b.enc], -1)
        lpi = (alpha * lp - torch.min(q1(xa), q2(xa)).squeeze(-1)).mean()
        opt_p.zero_grad()
        lpi.backward()
        opt_p.step()
        la = -(log_alpha * (lp.detach() - 1.0)).mean()
        opt_a.zero_grad()
        la.backward()
        opt_a.step()
        with torch.no_grad():
            for s, t in zip(
                list(q1.parameters()) + list(q2.parameters()),
                list(t1.parameters()) + list(t2.parameters()),
                strict=True,
            ):
                t.lerp_(s, 0.005)

    return update


def throughput(repeats: int = 5, n: int = 200) -> dict:
    b = SACBatch(
        torch.randn(BATCH, 3),
        torch.rand(BATCH, 1) * 2 - 1,
        -torch.rand(BATCH),
        torch.randn(BATCH, 3),
        torch.zeros(BATCH),
        torch.zeros(BATCH, 1),
        torch.zeros(BATCH, 1),
    )
    ours, plain = make_sac(), plain_update_fn()
    rates_ours, rates_plain = [], []
    for _ in range(repeats):
        for fn, out in ((ours.update, rates_ours), (plain, rates_plain)):
            fn(b)
            t = time.perf_counter()
            for _ in range(n):
                fn(b)
            out.append(n / (time.perf_counter() - t))
    ratios = [a / p for a, p in zip(rates_ours, rates_plain, strict=True)]
    return {
        "ours_updates_per_s": statistics.median(rates_ours),
        "plain_updates_per_s": statistics.median(rates_plain),
        "ratio_median": statistics.median(ratios),
        "ratio_min": min(ratios),
        "ratio_max": max(ratios),
    }


def aggregate() -> dict:
    seeds = [json.loads(p.read_text()) for p in sorted(PER_SEED.glob("seed*.json"))]
    out = {"seeds": seeds}
    tp = PER_SEED / "throughput.json"
    if tp.exists():
        out["throughput"] = json.loads(tp.read_text())
    if seeds:
        out["mean_last10"] = float(np.mean([s["last10_mean_return"] for s in seeds]))
        out["worst_seed_last10"] = float(np.min([s["last10_mean_return"] for s in seeds]))
    atomic_write_text(RESULTS, strict_dumps(out, indent=2))
    return out


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--steps", type=int, default=20_000)
    parser.add_argument("--seeds", type=int, nargs="*", default=[0, 1, 2])
    parser.add_argument("--throughput", action=argparse.BooleanOptionalAction, default=True)
    args = parser.parse_args(argv)
    PER_SEED.mkdir(parents=True, exist_ok=True)
    if args.throughput:
        tp = throughput()
        atomic_write_text(PER_SEED / "throughput.json", strict_dumps(tp, indent=2))
        print(strict_dumps(tp), flush=True)
    for seed in args.seeds:  # one file per seed: instances with disjoint seeds can run in parallel
        res = run_seed(seed, args.steps)
        atomic_write_text(PER_SEED / f"seed{seed}.json", strict_dumps(res, indent=2))
        print(seed, res["last10_mean_return"], f"{res['wall_clock_s']:.0f}s", flush=True)
        aggregate()
    aggregate()
    return 0


if __name__ == "__main__":
    sys.exit(main())
