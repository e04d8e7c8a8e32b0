"""SAC updates per second at a preset's network sizes: the library's ``SACTrainer.update`` against
a minimal plain-PyTorch SAC update of the same sizes and the same steps (critic target with a
sampled next action, twin critic loss, policy loss, temperature loss, Polyak averaging).

The library's networks are equivariant layers; with the trivial group (every MuJoCo cheetah task)
they compute plain linear maps, so what the ratio measures is the cost of the machinery around
them. The two updates alternate in rounds, so a busy machine slows both alike.

    python benchmarks/bench_sac.py [--preset cheetah_vel] [--rounds 7] [--updates 100]
"""

from __future__ import annotations

import argparse
import math
import statistics
import sys
import time
from pathlib import Path

import torch
from torch import nn
from torch.nn import functional as F

from stable_metarl.algorithms.stable import StableExperiment
from stable_metarl.config import apply_overrides, load_preset
from stable_metarl.sac import SACBatch
from stable_metarl.utils.io import atomic_write_text, strict_dumps

RESULTS = Path(__file__).resolve().parent / "results" / "sac_update.json"
LOG_STD_MIN, LOG_STD_MAX = -20.0, 2.0


class PlainSAC:
    """The textbook update with nn.Linear networks: what a researcher would write in an afternoon."""

    def __init__(self, obs: int, act: int, enc: int, hidden: int, layers: int, cfg) -> None:
        def mlp(n_in: int, n_out: int) -> nn.Sequential:
            dims, mods = [n_in] + [hidden] * layers, []
            for a, b in zip(dims[:-1], dims[1:], strict=True):
                mods += [nn.Linear(a, b), nn.ReLU()]
            return nn.Sequential(*mods, nn.Linear(hidden, n_out))

        self.policy = mlp(obs + enc, 2 * act)
        self.critics = nn.ModuleList([mlp(obs + act + enc, 1) for _ in range(2)])
        self.targets = nn.ModuleList([mlp(obs + act + enc, 1) for _ in range(2)])
        self.targets.load_state_dict(self.critics.state_dict())
        for p in self.targets.parameters():
            p.requires_grad_(False)
        self.log_alpha = torch.zeros((), requires_grad=True)
        self.policy_opt = torch.optim.Adam(self.policy.parameters(), lr=cfg.lr)
        self.critic_opt = torch.optim.Adam(self.critics.parameters(), lr=cfg.lr)
        self.alpha_opt = torch.optim.Adam([self.log_alpha], lr=cfg.lr)
        self.gamma, self.tau, self.scale, self.target_entropy = cfg.gamma, cfg.tau, cfg.reward_scale, -float(act)

    def sample(self, x: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        mean, log_std = self.policy(x).chunk(2, dim=-1)
        log_std = log_std.clamp(LOG_STD_MIN, LOG_STD_MAX)
        u = mean + log_std.exp() * torch.randn_like(mean)
        logp = (-0.5 * ((u - mean) / log_std.exp()) ** 2 - log_std - 0.5 * math.log(2 * math.pi)).sum(-1)
        logp = logp - (2 * (math.log(2) - u - F.softplus(-2 * u))).sum(-1)
        return torch.tanh(u), logp

    def update(self, b: SACBatch) -> None:
        alpha = self.log_alpha.exp().detach()
        s, s2 = torch.cat([b.obs, b.enc], -1), torch.cat([b.next_obs, b.next_enc], -1)
        with torch.no_grad():
            a2, logp2 = self.sample(s2)
            x2 = torch.cat([b.next_obs, a2, b.next_enc], -1)
            q2 = torch.min(*(t(x2).squeeze(-1) for t in self.targets))
            y = self.scale * b.rew + self.gamma * (1 - b.done) * (q2 - alpha * logp2)
        x = torch.cat([b.obs, b.act, b.enc], -1)
        c_loss = sum(0.5 * ((c(x).squeeze(-1) - y) ** 2).mean() for c in self.critics)
        self.critic_opt.zero_grad()
        c_loss.backward()
        self.critic_opt.step()
        for p in self.critics.parameters():
            p.requires_grad_(False)
        a, logp = self.sample(s)
        xa = torch.cat([b.obs, a, b.enc], -1)
        q = torch.min(*(c(xa).squeeze(-1) for c in self.critics))
        p_loss = (alpha * logp - q).mean()
        a_loss = -(self.log_alpha * (logp.detach() + self.target_entropy)).mean()
        for p in self.critics.parameters():
            p.requires_grad_(True)
        self.policy_opt.zero_grad()
        self.alpha_opt.zero_grad()
        (p_loss + a_loss).backward()
        self.policy_opt.step()
        self.alpha_opt.step()
        with torch.no_grad():
            for p, tp in zip(self.critics.parameters(), self.targets.parameters(), strict=True):
                tp.lerp_(p, self.tau)


def per_update_ms(update, batch: SACBatch, n: int) -> float:
    t0 = time.perf_counter()
    for _ in range(n):
        update(batch)
    return (time.perf_counter() - t0) / n * 1e3


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--preset", default="cheetah_vel")
    parser.add_argument("--rounds", type=int, default=7)
    parser.add_argument("--updates", type=int, default=100)
    parser.add_argument("--threads", type=int, default=1)
    parser.add_argument("--out", type=Path, default=RESULTS)
    args = parser.parse_args(argv)
    torch.manual_seed(0)
    cfg = apply_overrides(load_preset(args.preset), {"train.threads": args.threads}).validate()
    exp = StableExperiment(cfg)
    ours = exp.agent.sac
    sp = exp.agent.spaces
    obs, act, enc, B = sp.state.dim, sp.action.dim, exp.agent.encoding_dim, cfg.sac.batch_size
    plain = PlainSAC(obs, act, enc, cfg.sac.hidden, cfg.sac.layers, cfg.sac)
    batch = SACBatch(
        torch.randn(B, obs), torch.rand(B, act) * 2 - 1, torch.randn(B), torch.randn(B, obs),
        torch.zeros(B), torch.randn(B, enc), torch.randn(B, enc),
    )  # fmt: skip
    for update in (ours.update, plain.update):  # warm-up: plans, allocator, optimiser states
        per_update_ms(update, batch, 20)
    rounds = [
        (per_update_ms(ours.update, batch, args.updates), per_update_ms(plain.update, batch, args.updates))
        for _ in range(args.rounds)
    ]
    ratios = [p / o for o, p in rounds]  # >1: ours is faster
    out = {
        "preset": args.preset,
        "group_order": sp.group.order,
        "sizes": {"obs": obs, "action": act, "encoding": enc, "hidden": cfg.sac.hidden, "layers": cfg.sac.layers},
        "batch": B,
        "threads": args.threads,
        "updates_per_round": args.updates,
        "ours_ms": [o for o, _ in rounds],
        "plain_ms": [p for _, p in rounds],
        "ours_updates_per_s": 1e3 / statistics.median(o for o, _ in rounds),
        "plain_updates_per_s": 1e3 / statistics.median(p for _, p in rounds),
        "speed_vs_plain": {"median": statistics.median(ratios), "min": min(ratios), "max": max(ratios)},
    }
    atomic_write_text(args.out, strict_dumps(out, indent=2))
    r = out["speed_vs_plain"]
    print(
        f"{args.preset} (|G| = {sp.group.order}): ours {out['ours_updates_per_s']:.0f} updates/s, plain "
        f"{out['plain_updates_per_s']:.0f}; ours / plain speed {r['median']:.2f} [{r['min']:.2f}, {r['max']:.2f}]"
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
