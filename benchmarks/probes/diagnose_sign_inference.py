"""Encoder-only diagnostic for Toy1D: does the ELBO-trained posterior learn the goal's sign?

Collects random-policy episodes (the untrained agent), trains only the encoder/decoders by the
ELBO, and measures, for every stored episode at step 150, (a) how often the sign of the goal
implied by the decoder (decoded reward at s=+3 vs s=-3 under the most likely component) is
right, and (b) the mean probability of the most likely component. An equivariant encoder can
only get the sign from the trajectory (never from the one-sided training distribution), so this
isolates the inference problem from RL. Writes benchmarks/results/diagnose_sign_inference.json.

``--supervised`` is the capacity check: it mirrors every other episode (so both signs occur),
trains the same encoder by cross-entropy on the goal's sign (cluster 0 <-> g > 0, an
equivariant labelling) with encoder.num_clusters=2, and reports held-out accuracy at steps
10/50/150. Writes benchmarks/results/diagnose_sign_supervised.json.

    python benchmarks/probes/diagnose_sign_inference.py [--steps 1000] [--supervised] [--scripted]
        [--out FILE] [key=value ...]
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np
import torch

from stable_metarl.algorithms.stable import StableExperiment
from stable_metarl.collection import rollout
from stable_metarl.config import apply_overrides, load_preset, parse_overrides
from stable_metarl.utils.io import atomic_write_text, strict_dumps

RESULTS = Path(__file__).parent.parent / "results" / "diagnose_sign_inference.json"


@torch.no_grad()
def implied_sign_accuracy(exp: StableExperiment, goals: torch.Tensor, t: int = 150) -> tuple[float, float]:
    n = exp.replay.size
    rows = torch.arange(n)
    post = exp.agent.posterior_at(exp.replay, rows, torch.full((n, 1), t))
    probs = post.probs.reshape(n, -1)
    best = probs.argmax(-1)
    z = post.means.reshape(n, probs.shape[1], -1)[torch.arange(n), best]
    c = torch.nn.functional.one_hot(best // exp.agent.spaces.num_clusters, exp.agent.spaces.num_channels).float()
    zeros = torch.zeros(n, exp.agent.spaces.action.dim)
    _, r_plus = exp.agent.decoder(torch.full((n, 1), 3.0), zeros, c, z)
    _, r_minus = exp.agent.decoder(torch.full((n, 1), -3.0), zeros, c, z)
    accuracy = (torch.sign(r_plus - r_minus) == torch.sign(goals)).float().mean().item()
    return accuracy, probs.max(-1).values.mean().item()


def scripted_episodes(exp: StableExperiment) -> None:
    """Episodes that move at full speed in a random direction for 5-60 steps, then stand: the
    information about the goal's side is there, and a wrong side costs reconstruction."""
    from stable_metarl.envs.toy import toy_step

    rep, n, H = exp.replay, exp.replay.size, exp.replay.horizon
    rng = torch.Generator().manual_seed(0)
    direction = torch.where(torch.rand(n, generator=rng) < 0.5, -1.0, 1.0)
    stop = torch.randint(5, 61, (n,), generator=rng)
    act = torch.where(torch.arange(H)[None] < stop[:, None], direction[:, None], torch.tensor(0.0))
    goals = np.array([[exp.train_tasks[i].target[0]] for i in rep.task_id[:n]])
    x = np.zeros((n, 1))
    for t in range(H):
        a = act[:, t, None].numpy().astype(np.float64)
        x_new, r = toy_step(x, a, np.zeros(n, dtype=np.int64), goals, exp.env.step_size)
        rep.obs[:n, t], rep.act[:n, t] = torch.as_tensor(x).float(), torch.as_tensor(a).float()
        rep.rew[:n, t], rep.next_obs[:n, t] = torch.as_tensor(r).float(), torch.as_tensor(x_new).float()
        x = x_new


@torch.no_grad()
def decoded_side(exp: StableExperiment, goals: torch.Tensor, times=(20, 100)) -> dict:
    """The robust measure: each component's goal as its decoder sees it (the argmax over x of the
    decoded reward), and the posterior probability that the goal lies on its true side. (The
    sign of z itself says nothing: the decoder may map z > 0 to goals on either side.)"""
    ag, rep, n = exp.agent, exp.replay, exp.replay.size
    post = ag.posterior_at(rep, torch.arange(n), torch.tensor([list(times)]).expand(n, len(times)))
    p = post.probs.reshape(n, len(times), -1)
    K = p.shape[-1]
    m = post.means.reshape(n, len(times), K, 1, -1)
    xs = torch.linspace(-30, 30, 121)
    s = xs.reshape(1, 1, 1, -1, 1).expand(n, len(times), K, len(xs), 1)
    _, r = ag.decoder(s, torch.zeros_like(s), torch.ones_like(s), m.expand(n, len(times), K, len(xs), m.shape[-1]))
    ghat = xs[r.argmax(-1)]  # (n, times, K)
    right_side = (p * (torch.sign(ghat) == torch.sign(goals)[:, None, None])).sum(-1)  # (n, times)
    moved = rep.obs[:n, times[-1], 0].abs() > 4
    return {
        "times": list(times),
        "p_true_side": right_side.mean(0).tolist(),
        "p_true_side_moved_gt4": right_side[moved].mean(0).tolist(),
        "share_moved_gt4": moved.float().mean().item(),
        "mean_abs_goal_error": (p * (ghat - goals[:, None, None]).abs()).sum(-1).mean(0).tolist(),
    }


@torch.no_grad()
def latent_sign_agreement(exp: StableExperiment, goals: torch.Tensor) -> list[float]:
    """Share of episodes whose most likely component's z has the majority sign, at t=20 and 100
    (all training goals lie on one side, so a sign-consistent encoder scores 1.0)."""
    n = exp.replay.size
    post = exp.agent.posterior_at(exp.replay, torch.arange(n), torch.tensor([[20, 100]]).expand(n, 2))
    best = post.probs.reshape(n, 2, -1).argmax(-1)
    z = torch.gather(post.means.reshape(n, 2, -1), 2, best[..., None]).squeeze(-1)
    frac = (z > 0).float().mean(0)
    return torch.maximum(frac, 1 - frac).tolist()


def supervised(exp: StableExperiment, steps: int) -> dict:
    """Cross-entropy on the sign: can the equivariant encoder represent it at all?"""
    replay, n = exp.replay, exp.replay.size
    flip = torch.arange(n) % 2 == 1
    for name in ("obs", "act", "next_obs"):  # the mirror image of an episode is an episode of -g
        getattr(replay, name)[:n][flip] *= -1
    goals = torch.tensor([exp.train_tasks[i].target[0] for i in replay.task_id[:n]]) * torch.where(flip, -1.0, 1.0)
    label = (goals < 0).long()
    train_rows, test_rows = torch.arange(0, int(0.8 * n)), torch.arange(int(0.8 * n), n)
    opt = torch.optim.Adam(exp.agent.encoder.parameters(), 1e-3)
    curve = []
    for step in range(1, steps + 1):
        rows = train_rows[torch.randint(0, len(train_rows), (16,))]
        times = torch.randint(5, replay.horizon, (16, 16))
        probs = exp.agent.posterior_at(replay, rows, times).probs.reshape(-1, 2)
        loss = torch.nn.functional.nll_loss(torch.log(probs + 1e-9), label[rows].repeat_interleave(16))
        opt.zero_grad(set_to_none=True)
        loss.backward()
        opt.step()
        if step % 100 == 0 or step == steps:
            with torch.no_grad():
                at = torch.tensor([[10, 50, 150]]).expand(len(test_rows), 3)
                p = exp.agent.posterior_at(replay, test_rows, at).probs.reshape(len(test_rows), 3, 2)
                acc = [(p[:, j].argmax(-1) == label[test_rows]).float().mean().item() for j in range(3)]
            curve.append({"step": step, "loss": loss.item(), "held_out_sign_accuracy_t10_50_150": acc})
            print(strict_dumps(curve[-1]), flush=True)
    return {"curve": curve}


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--steps", type=int, default=1000)
    parser.add_argument("--episodes", type=int, default=200)
    parser.add_argument("--supervised", action="store_true", help="the capacity check (see the docstring)")
    parser.add_argument(
        "--scripted", action="store_true", help="replace the data by scripted episodes that move, then stop"
    )
    parser.add_argument("--out", help="result file (default: benchmarks/results/diagnose_sign_inference.json)")
    parser.add_argument("overrides", nargs="*")
    args = parser.parse_args(argv)
    overrides = parse_overrides(args.overrides)
    if args.supervised:
        overrides = {"encoder.num_clusters": 2, **overrides}
    cfg = apply_overrides(load_preset("toy1d"), overrides)
    exp = StableExperiment(cfg.validate())
    tr = cfg.train
    for _ in range(args.episodes // tr.tasks_per_epoch):
        pick = exp.rng.choice(len(exp.train_tasks), tr.tasks_per_epoch)
        env = exp.collector_env
        ro = rollout(exp.agent, exp.agent.belief(env), env, [exp.train_tasks[i] for i in pick], deterministic=False)
        exp.replay.add(ro.obs, ro.act, ro.rew, ro.next_obs, torch.as_tensor(pick), ro.enc, ro.noise)
    if args.scripted:
        scripted_episodes(exp)
    if args.supervised:
        out = supervised(exp, args.steps) | {"overrides": overrides, "episodes": exp.replay.size}
        atomic_write_text(RESULTS.with_name("diagnose_sign_supervised.json"), strict_dumps(out, indent=2))
        return 0
    goals = torch.tensor([exp.train_tasks[i].target[0] for i in exp.replay.task_id[: exp.replay.size]])
    curve = []
    t0 = time.perf_counter()
    for step in range(1, args.steps + 1):
        stats = exp.elbo.step(exp.replay)
        if step % 200 == 0 or step == args.steps:
            acc, conf = implied_sign_accuracy(exp, goals)
            curve.append(
                {
                    "step": step,
                    "reconstruction": stats["elbo/reconstruction"],
                    "sign_accuracy": acc,
                    "max_component_prob": conf,
                    "latent_sign_agreement_t20_100": latent_sign_agreement(exp, goals),
                    "elapsed_s": time.perf_counter() - t0,
                }
            )
            print(strict_dumps(curve[-1]), flush=True)
    out = {
        "overrides": parse_overrides(args.overrides),
        "scripted": args.scripted,
        "decoded_side": decoded_side(exp, goals),
        "episodes": exp.replay.size,
        "mean_abs_x_at_150": exp.replay.obs[: exp.replay.size, 150, 0].abs().mean().item(),
        "curve": curve,
    }
    atomic_write_text(Path(args.out) if args.out else RESULTS, strict_dumps(out, indent=2))
    print(strict_dumps(out["decoded_side"]))
    return 0


if __name__ == "__main__":
    sys.exit(main())
