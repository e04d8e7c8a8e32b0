"""What a finished run on a multi-family toy env (Toy1D-multi) does in each family's tasks.

For every evaluation task (test and OOD), over the second half of the final policy's episode:
the mean of the most likely posterior component (the encoder's estimate of the task parameter,
in its own units), the std of the component the policy read (where its input carries it: the
"sample" input's confidence), the mean probability of each task channel q(c) (for a mixture
belief), the mean action, the std of the policy's Gaussian before its tanh (``policy_std``: how
wide the actions are that training samples, where the protocol acts with the mean), the mean
velocity reached, and the task's score. Per family it summarises how often the agent stands
still (|mean velocity| < 0.1; in a goal task: it arrived) and the correlation of estimate and
target (the latent's sign and scale are the encoder's own, and may differ between
families). For the velocity family it also checks whether each episode ends where the goal
family's estimate-to-goal map would put a goal (``goal_reading``), and how the velocity reached
follows v* (``aim``: slope and median error). Writes --out (JSON) if given.

    python benchmarks/probes/family_probe.py RUN_DIR [RUN_DIR ...] [--actions mean|sample]
        [--eval-tasks N] [--latent-noise X] [--sampled-steps START:STOP] [--out FILE] [--tasks]

``--actions`` evaluates with the policy's mean or with sampled actions (default: the run's
``train.eval_actions``), as ``stable-metarl evaluate --actions`` does. ``--eval-tasks N`` draws
N test and N OOD tasks from the run's seed instead of its own 20 and 20: with 7-13 tasks of a
family per split, two evaluations of one checkpoint differ by up to 0.15 in a family's IQM.
``--latent-noise 0`` lets the policy read the component's mean (``train.eval_latent_noise``).
``--sampled-steps 0:50`` acts with the mean protocol except in the first 50 steps of each
episode, where actions are sampled: exploration first, then the mean.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np
import torch

from stable_metarl.algorithms.runner import load_experiment
from stable_metarl.eval.metrics import iqm
from stable_metarl.eval.probe_options import add_evaluation_options, check_evaluation_options, evaluation_keys
from stable_metarl.eval.sampled_stretch import evaluate_sampled_in
from stable_metarl.utils.io import atomic_write_text, strict_dumps

STILL = 0.1  # |mean velocity| below this (of at most 1) counts as standing still
AIM_MIN_TARGET = 0.2  # velocity targets the aim is measured on: |v*| above this


def probe_run(
    run_dir: Path,
    actions: str | None = None,
    eval_tasks: int | None = None,
    latent_noise: float | None = None,
    sampled_steps: tuple[int, int] | None = None,
) -> dict:
    """``sampled_steps`` (start, stop): act with the mean except in that stretch of each episode."""
    torch.manual_seed(0)  # the episodes' latent-sampling noise: the same episodes every time
    exp = load_experiment(run_dir, evaluation=evaluation_keys(actions, eval_tasks, latent_noise, sampled_steps))
    final, rollouts = evaluate_sampled_in(exp, sampled_steps)
    step = exp.env.step_size
    out = {
        "run_dir": str(run_dir),
        "eval_actions": exp.cfg.train.eval_actions,
        "eval_latent_noise": exp.cfg.eval_latent_noise(),
        "sampled_steps": list(sampled_steps) if sampled_steps is not None else None,
        "eval_tasks": {split: len(tasks) for split, tasks in exp.eval_tasks.items()},
        "splits": {},
    }
    for split, ro in rollouts.items():
        H = ro.act.shape[1]
        half = slice(H // 2, H)
        x = torch.cat([ro.obs[:, :1, 0], ro.next_obs[:, :, 0]], dim=1).numpy()
        vel = np.diff(x, axis=1) / step
        C = exp.cfg.encoder.num_channels
        probs = ro.posterior_probs[:, 1:][:, half]  # after each step of the second half
        # q(c) reads the mixture's components: the oracle's and PEARL's beliefs have one
        mixture = probs.shape[-1] > 1
        q_c = probs.reshape(*probs.shape[:2], C, -1).sum(-1).mean(1).numpy() if mixture else None  # (B, C)
        std = read_std(exp, ro.enc[:, 1:][:, half])  # (B,) or None
        spread = policy_std(exp, ro.obs[:, half], ro.enc[:, :-1][:, half])  # (B,) or None
        tasks = []
        for b, task in enumerate(exp.eval_tasks[split]):
            tasks.append(
                {
                    "family": task.family_name,
                    "target": float(np.asarray(task.target)[0]),
                    "estimate": float(ro.posterior_means[b, 1:, 0][half].mean()),
                    "action": float(ro.act[b, half, 0].mean()),
                    "velocity": float(vel[b, half].mean()),
                    "final_x": float(x[b, -1]),
                    "score": float(final[split]["scores"][b]),
                    "channel_probs": q_c[b].tolist() if mixture else None,
                }
                | ({} if std is None else {"read_std": float(std[b])})
                | ({} if spread is None else {"policy_std": float(spread[b])})
            )
        families = {}
        for name in sorted({t["family"] for t in tasks}):
            fam = [t for t in tasks if t["family"] == name]
            target = np.array([t["target"] for t in fam])
            est = np.array([t["estimate"] for t in fam])
            families[name] = {
                "tasks": len(fam),
                "median_score": float(np.median([t["score"] for t in fam])),
                "iqm_score": iqm([t["score"] for t in fam]),
                "stands_still": float(np.mean([abs(t["velocity"]) < STILL for t in fam])),
                "estimate_target_corr": float(np.corrcoef(est, target)[0, 1]) if len(fam) > 2 else float("nan"),
                "channel_probs": np.mean([t["channel_probs"] for t in fam], axis=0).tolist() if mixture else None,
            }
            for key in ("read_std", "policy_std"):
                if key in fam[0]:
                    families[name][f"median_{key}"] = float(np.median([t[key] for t in fam]))
        if "velocity" in families:
            families["velocity"]["aim"] = velocity_aim([t for t in tasks if t["family"] == "velocity"])
        goal_like = goal_reading(tasks)
        if goal_like is not None:
            families["velocity"]["read_as_goal"] = goal_like
        out["splits"][split] = {"families": families, "tasks": tasks}
    return out


def read_std(exp, enc) -> np.ndarray | None:
    """(B,) the mean std of the component the policy read, over the steps of ``enc`` (B, T, E),
    where the encoding carries it: the "sample" input with its confidence ends with the log-std."""
    rep = getattr(exp.agent, "task_rep", None)  # PEARL's agent reads its own z
    if rep is None or rep.mode != "sample" or not rep.confidence:
        return None
    n = exp.cfg.encoder.latent_dim
    return enc[..., -n:].exp().mean(dim=(1, 2)).numpy()


@torch.no_grad()
def policy_std(exp, obs, enc) -> np.ndarray | None:
    """(B,) the mean std of the policy's Gaussian before its tanh at the steps of ``obs`` (B, T, L),
    read with the encodings it acted on, ``enc`` (B, T, E); None for an agent without a SAC policy."""
    policy = getattr(getattr(exp.agent, "sac", None), "policy", None)  # STABLE's and PEARL's SAC
    if policy is None or not hasattr(policy, "distribution"):
        return None
    _, log_std = policy.distribution(obs.reshape(-1, obs.shape[-1]), enc.reshape(-1, enc.shape[-1]))
    return log_std.exp().reshape(obs.shape[0], -1).mean(1).numpy()


def velocity_aim(tasks: list[dict], min_target: float = AIM_MIN_TARGET) -> dict | None:
    """How the velocity reached follows v* where |v*| > min_target (the slowest targets leave a
    score's denominator tiny): the least-squares slope of velocity on target (1: on aim; below 1:
    too slow for fast targets and too fast for slow ones) and the median |velocity - v*|."""
    kept = [t for t in tasks if abs(t["target"]) > min_target]
    if len(kept) < 3:
        return None
    target, vel = np.array([t["target"] for t in kept]), np.array([t["velocity"] for t in kept])
    return {
        "min_target": min_target,
        "tasks": len(kept),
        "slope": float(np.polyfit(target, vel, 1)[0]),
        "median_abs_error": float(np.median(np.abs(vel - target))),
    }


def goal_reading(tasks: list[dict]) -> dict | None:
    """Does the policy read a velocity task's estimate as a goal? Fits goal = a * estimate + b over
    the goal tasks, and compares where each velocity episode ended with the goal its estimate
    would mean: an agent that ignores the task channel stops there instead of moving on."""
    goals = [t for t in tasks if t["family"] == "goal"]
    vels = [t for t in tasks if t["family"] == "velocity"]
    if len(goals) < 3 or len(vels) < 3:
        return None
    a, b = np.polyfit([t["estimate"] for t in goals], [t["target"] for t in goals], 1)
    reading = np.array([a * t["estimate"] + b for t in vels])
    final = np.array([t["final_x"] for t in vels])
    return {
        "fit": [float(a), float(b)],
        "corr_final_x_goal_reading": float(np.corrcoef(final, reading)[0, 1]),
        "median_abs_gap": float(np.median(np.abs(final - reading))),
        "median_abs_final_x": float(np.median(np.abs(final))),
    }


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("run_dirs", type=Path, nargs="+")
    parser.add_argument("--out", type=Path, default=None)
    parser.add_argument("--tasks", action="store_true", help="also print every task")
    add_evaluation_options(parser)
    args = parser.parse_args(argv)
    check_evaluation_options(parser, args)
    results = []
    print(
        "| run | split | family | tasks | IQM score | median score | stands still | corr(estimate, target) | q(c) "
        "| policy std |"
    )
    print("|---|---|---|---|---|---|---|---|---|---|")
    for run_dir in args.run_dirs:
        res = probe_run(run_dir, args.actions, args.eval_tasks, args.latent_noise, args.sampled_steps)
        results.append(res)
        for split, block in res["splits"].items():
            for name, f in block["families"].items():
                print(
                    f"| {run_dir} | {split} | {name} | {f['tasks']} | {f['iqm_score']:.3f} | {f['median_score']:.2f} | "
                    f"{f['stands_still']:.2f} | {f['estimate_target_corr']:.2f} | "
                    f"{' / '.join(f'{q:.2f}' for q in f['channel_probs'] or ())} | "
                    f"{f.get('median_policy_std', float('nan')):.3f} |"
                )
            g = block["families"].get("velocity", {}).get("read_as_goal")
            if g is not None:
                print(
                    f"    {split} velocity: corr(final x, goal its estimate would mean) "
                    f"{g['corr_final_x_goal_reading']:.2f}, median |gap| {g['median_abs_gap']:.1f} "
                    f"(median |final x| {g['median_abs_final_x']:.1f})"
                )
            if args.tasks:
                for t in sorted(block["tasks"], key=lambda t: (t["family"], t["target"])):
                    print(
                        f"    {split} {t['family']:8s} target {t['target']:+7.2f} estimate {t['estimate']:+6.2f} "
                        f"action {t['action']:+.2f} velocity {t['velocity']:+.2f} score {t['score']:+.2f}"
                    )
    if args.out is not None:
        args.out.parent.mkdir(parents=True, exist_ok=True)
        atomic_write_text(args.out, strict_dumps(results, indent=2))
        print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
