"""Which action does a finished run's critic prefer, and how much does it prefer it?

For every evaluation episode of the last checkpoint (test and OOD, the run's own evaluation
protocol, or ``--actions mean|sample``) and every ``--every``-th state of the episode's second
half: the action on a grid of the first action axis that maximises min_i Q_i(s, a, enc), the
policy's mean action there, and the critic's margin between its best action and the task's
ideal one, where the task names one (a target velocity: the action that moves at v*). A policy
that follows its critic's argmax to the wrong action has a critic that cannot tell the actions
apart; one that strays from a right argmax has a policy step that lags. Where the policy reads
a component's sample (the "sample" input: channel one-hot, then z), it also gives the action
the run's reward decoder predicts the most reward for at that (s, c, z): what the encoding means
to the inference. A decoder's argmax far from the task's ideal action is the inference's error;
a policy far from a right decoder argmax is the policy's. Per family it gives the median gaps and
margins.

    python benchmarks/probes/critic_action_choice.py RUN_DIR [RUN_DIR ...] [--every 10]
        [--actions mean|sample | --sampled-steps START:STOP] [--eval-tasks N] [--latent-noise X]
        [--out FILE]
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np
import torch

from stable_metarl.algorithms.runner import load_experiment
from stable_metarl.envs.toy_dynamics import VELOCITY
from stable_metarl.eval.probe_options import add_evaluation_options, check_evaluation_options, evaluation_keys
from stable_metarl.eval.sampled_stretch import evaluate_sampled_in
from stable_metarl.utils.io import atomic_write_text, strict_dumps

GRID = torch.linspace(-1.0, 1.0, 81)  # the first action axis; the other axes at the policy's action


@torch.no_grad()
def critic_values(critic, obs: torch.Tensor, act: torch.Tensor, enc: torch.Tensor, grid: torch.Tensor) -> torch.Tensor:
    """(T, G): min over the ensemble of Q(s_t, a_t with its first axis set to grid[g], enc_t)."""
    T, G = obs.shape[0], grid.shape[0]
    q = critic(obs.repeat_interleave(G, 0), actions_on_grid(act, grid), enc.repeat_interleave(G, 0))
    return q.min(0).values.reshape(T, G)


def actions_on_grid(act: torch.Tensor, grid: torch.Tensor) -> torch.Tensor:
    """(T G, A): each step's action repeated G times, its first axis set to grid[g] in turn."""
    acts = act.repeat_interleave(grid.shape[0], 0).clone()
    acts[:, 0] = grid.repeat(act.shape[0])
    return acts


@torch.no_grad()
def decoder_argmax(exp, obs: torch.Tensor, enc: torch.Tensor, act: torch.Tensor, grid: torch.Tensor):
    """(T,) the first-axis action on ``grid`` with the most decoded reward at (s_t, c_t, z_t), or
    None where the policy's encoding is not a component's sample (it names no z to decode)."""
    rep = getattr(exp.agent, "task_rep", None)
    if getattr(rep, "mode", None) != "sample" or getattr(rep, "channel_slots", False):
        return None
    C, n = exp.cfg.encoder.num_channels, exp.agent.spaces.latent.dim
    c, z = enc[:, :C], enc[:, C : C + n]
    T, G = obs.shape[0], grid.shape[0]
    _, r = exp.agent.decoder(
        obs.repeat_interleave(G, 0), actions_on_grid(act, grid), c.repeat_interleave(G, 0), z.repeat_interleave(G, 0)
    )
    return grid[r.reshape(T, G).argmax(1)]


def ideal_action(task) -> float | None:
    """The action a task asks for along the first axis, where it names one: the target velocity
    (the toy dynamics move at the clipped action). Goal tasks ask for a path, not one action."""
    if task.family == VELOCITY:
        return float(np.clip(np.asarray(task.target)[0], -1.0, 1.0))
    return None


def probe_run(
    run_dir: Path,
    every: int,
    actions: str | None = None,
    eval_tasks: int | None = None,
    latent_noise: float | None = None,
    sampled_steps: tuple[int, int] | None = None,
) -> dict:
    """``sampled_steps`` (start, stop): act with the mean except in that stretch of each episode."""
    torch.manual_seed(0)  # the same evaluation episodes every time
    exp = load_experiment(run_dir, evaluation=evaluation_keys(actions, eval_tasks, latent_noise, sampled_steps))
    _, rollouts = evaluate_sampled_in(exp, sampled_steps)
    sac = exp.agent.sac
    out = {
        "run_dir": str(run_dir),
        "alpha": float(sac.alpha),
        "eval_actions": exp.cfg.train.eval_actions,
        "eval_latent_noise": exp.cfg.eval_latent_noise(),
        "sampled_steps": list(sampled_steps) if sampled_steps is not None else None,
        "eval_tasks": {split: len(tasks) for split, tasks in exp.eval_tasks.items()},
        "splits": {},
    }
    for split, ro in rollouts.items():
        H = ro.act.shape[1]
        steps = list(range(H // 2, H, every))
        tasks = []
        for b, task in enumerate(exp.eval_tasks[split]):
            obs, enc = ro.obs[b, steps], ro.enc[b, steps]
            with torch.no_grad():
                act, _ = sac.policy(obs, enc, deterministic=True)
            q = critic_values(sac.critic, obs, act, enc, GRID)
            decoded = decoder_argmax(exp, obs, enc, act, GRID)
            row = {
                "family": task.family_name,
                "target": np.asarray(task.target).tolist(),
                "policy_action": float(act[:, 0].mean()),
                "critic_argmax": float(GRID[q.argmax(1)].mean()),
                "q_range_over_actions": float((q.max(1).values - q.min(1).values).median()),
            }
            if decoded is not None:
                row["decoder_argmax"] = float(decoded.mean())
            ideal = ideal_action(task)
            if ideal is not None:
                i = int(torch.argmin((GRID - ideal).abs()))
                row["ideal_action"] = ideal
                row["margin_best_over_ideal"] = float((q.max(1).values - q[:, i]).median())
            tasks.append(row)
        families = {}
        for name in sorted({t["family"] for t in tasks}):
            fam = [t for t in tasks if t["family"] == name]
            summary = {
                "tasks": len(fam),
                "median_policy_to_argmax": float(
                    np.median([abs(t["policy_action"] - t["critic_argmax"]) for t in fam])
                ),
                "median_q_range_over_actions": float(np.median([t["q_range_over_actions"] for t in fam])),
            }
            if all("ideal_action" in t for t in fam):
                summary["median_argmax_to_ideal"] = float(
                    np.median([abs(t["critic_argmax"] - t["ideal_action"]) for t in fam])
                )
                summary["median_policy_to_ideal"] = float(
                    np.median([abs(t["policy_action"] - t["ideal_action"]) for t in fam])
                )
                summary["median_margin_best_over_ideal"] = float(np.median([t["margin_best_over_ideal"] for t in fam]))
                if all("decoder_argmax" in t for t in fam):
                    summary["median_decoder_to_ideal"] = float(
                        np.median([abs(t["decoder_argmax"] - t["ideal_action"]) for t in fam])
                    )
                    summary["median_policy_to_decoder"] = float(
                        np.median([abs(t["policy_action"] - t["decoder_argmax"]) for t in fam])
                    )
            families[name] = summary
        out["splits"][split] = {"families": families, "tasks": tasks}
    return out


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("run_dirs", type=Path, nargs="+")
    parser.add_argument("--every", type=int, default=10, help="every k-th state of the second half")
    parser.add_argument("--out", type=Path, default=None)
    add_evaluation_options(parser)
    args = parser.parse_args(argv)
    check_evaluation_options(parser, args)
    if args.every < 1:
        parser.error(f"--every {args.every}: expected at least 1")
    torch.set_num_threads(1)
    results = []
    print(
        "| run | split | family | tasks | policy to argmax | argmax to ideal | policy to ideal | margin "
        "| decoder to ideal | policy to decoder | Q range |"
    )
    print("|---|---|---|---|---|---|---|---|---|---|---|")
    for run_dir in args.run_dirs:
        res = probe_run(run_dir, args.every, args.actions, args.eval_tasks, args.latent_noise, args.sampled_steps)
        results.append(res)
        for split, block in res["splits"].items():
            for name, f in block["families"].items():
                ideal = [
                    f.get(k)
                    for k in (
                        "median_argmax_to_ideal",
                        "median_policy_to_ideal",
                        "median_margin_best_over_ideal",
                        "median_decoder_to_ideal",
                        "median_policy_to_decoder",
                    )
                ]
                cells = " | ".join("-" if v is None else f"{v:.3f}" for v in ideal)
                print(
                    f"| {run_dir} | {split} | {name} | {f['tasks']} | {f['median_policy_to_argmax']:.3f} | {cells} | "
                    f"{f['median_q_range_over_actions']:.3f} |"
                )
    if args.out:
        atomic_write_text(args.out, strict_dumps(results, indent=2))
        print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
