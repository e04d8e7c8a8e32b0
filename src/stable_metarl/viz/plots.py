"""Headless figures (SPEC §6): learning curves, positions vs goals, the encoding over an episode."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")  # never a GUI backend (SPEC §9)
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402


def _save(fig, path: Path) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def learning_curves(runs: dict[str, list[list[dict]]], path: Path, x_key: str = "epoch") -> Path:
    """runs: label -> list over seeds of metric records. Mean with min-max band over seeds.

    Normalised scores where the env has them; returns where it has no oracle (MuJoCo)."""
    records = [m for seeds in runs.values() for s in seeds for m in s]
    scores = (m.get(f"eval/{sp}_score") for m in records for sp in ("test", "ood"))
    has_scores = any(v is not None and np.isfinite(v) for v in scores)  # a NaN is logged as null
    metric = "score" if has_scores else "return"
    fig, axes = plt.subplots(1, 2, figsize=(10, 3.8), sharey=True)
    for ax, split in zip(axes, ("test", "ood"), strict=True):
        key = f"eval/{split}_{metric}"
        for label, seeds in runs.items():
            curves = [[(m[x_key], m[key]) for m in s if key in m] for s in seeds]
            curves = [c for c in curves if c]
            if not curves:
                continue
            n = min(len(c) for c in curves)
            x = np.array([p[0] for p in curves[0][:n]])
            y = np.array([[p[1] for p in c[:n]] for c in curves])
            ax.plot(x, y.mean(0), label=f"{label} ({len(curves)} seed{'' if len(curves) == 1 else 's'})")
            ax.fill_between(x, y.min(0), y.max(0), alpha=0.2)
        if metric == "score":
            ax.axhline(1.0, color="k", lw=0.5, ls="--")
            ax.axhline(0.0, color="k", lw=0.5)
        ax.set_title(f"{'in-distribution test' if split == 'test' else 'OOD'} tasks")
        ax.set_xlabel(x_key.replace("_", " "))
    axes[0].set_ylabel("normalised score (0 = still, 1 = oracle)" if metric == "score" else "episode return")
    axes[0].legend(fontsize=8)
    return _save(fig, path)


def positions_vs_goals(rollouts: dict, tasks_by_split: dict, path: Path, max_tasks: int = 8, dt: float = 1.0) -> Path:
    """Agent position over an episode (solid) against its goal (dashed), per split.

    Velocity tasks (Toy1D-multi's second family, cheetah-vel) get their own row: the velocity
    (change of x per step over ``dt``) against the target velocity, since a target velocity drawn
    as a position would claim a goal the agent never had. A planar env (2-D positions and goals:
    Toy2D) gets its paths in the plane instead, each ending at a cross and its goal a star of the
    same colour, so a mirrored or rotated goal reached zero-shot is visible at a glance.
    """
    split, ro = next(iter(rollouts.items()))
    if ro.next_obs.shape[-1] == 2 and _goals_over_time(tasks_by_split[split][0], ro, 0).shape[-1] == 2:
        return _paths_in_plane(rollouts, tasks_by_split, path, max_tasks)
    families = [f for f in ("goal", "velocity") if any(_family(t) == f for ts in tasks_by_split.values() for t in ts)]
    fig, axes = plt.subplots(
        len(families), len(rollouts), figsize=(5 * len(rollouts), 3.8 * len(families)), squeeze=False
    )
    for col, (split, ro) in enumerate(rollouts.items()):
        tasks = tasks_by_split[split]
        x = ro.next_obs[:, :, 0].cpu().numpy()
        start = ro.obs[:, :1, 0].cpu().numpy()
        v = np.diff(np.concatenate([start, x], axis=1), axis=1) / dt
        for row, fam in enumerate(families):
            ax = axes[row, col]
            picked = [i for i in range(len(tasks)) if _family(tasks[i]) == fam][:max_tasks]
            for i in picked:
                y = x[i] if fam == "goal" else v[i]
                (line,) = ax.plot(np.arange(1, y.size + 1), y, lw=1.2)
                target = _goals_over_time(tasks[i], ro, i)[:, 0]  # a step line when the task changes mid-episode
                ax.plot(np.arange(1, target.size + 1), target, color=line.get_color(), ls="--", lw=0.8)
            what = "position (solid) vs goal" if fam == "goal" else "velocity (solid) vs target velocity"
            ax.set_title(f"{split}: {what} (dashed)")
            ax.set_xlabel("step")
            if col == 0:
                ax.set_ylabel("x" if fam == "goal" else "velocity")
    return _save(fig, path)


def _family(task) -> str:
    """A task's family name; a non-stationary schedule's is that of its first task."""
    return getattr(getattr(task, "tasks", [task])[0], "family_name", "goal")


def _goals_over_time(task, ro, i: int) -> np.ndarray:
    """(H, goal dim): the goal at every step; a non-stationary TaskSchedule follows ro.task_index."""
    horizon = ro.next_obs.shape[1]
    if hasattr(task, "tasks"):  # TaskSchedule
        index = np.asarray(ro.task_index[i])
        return np.stack([np.atleast_1d(np.asarray(task.tasks[int(k)].target, dtype=float)) for k in index])
    return np.tile(np.atleast_1d(np.asarray(task.target, dtype=float)), (horizon, 1))


def _paths_in_plane(rollouts: dict, tasks_by_split: dict, path: Path, max_tasks: int) -> Path:
    fig, axes = plt.subplots(1, len(rollouts), figsize=(4.6 * len(rollouts), 4.6), sharex=True, sharey=True)
    axes = np.atleast_1d(axes)
    for ax, (split, ro) in zip(axes, rollouts.items(), strict=True):
        tasks = tasks_by_split[split]
        ends = ro.next_obs.cpu().numpy()
        xy = np.concatenate([np.zeros((ends.shape[0], 1, 2)), ends], axis=1)  # every episode starts at 0
        for i in range(min(max_tasks, len(tasks))):
            (line,) = ax.plot(xy[i, :, 0], xy[i, :, 1], lw=1.0)
            ax.plot(*xy[i, -1], marker="x", color=line.get_color())
            ax.plot(*_goals_over_time(tasks[i], ro, i)[-1, :2], marker="*", ms=11, color=line.get_color(), ls="none")
        ax.axhline(0.0, color="0.8", lw=0.6)
        ax.axvline(0.0, color="0.8", lw=0.6)
        ax.set_aspect("equal")
        ax.set_title(f"{split}: paths from the origin (x = end, * = goal)")
        ax.set_xlabel("x")
    axes[0].set_ylabel("y")
    return _save(fig, path)


_LATENT_STYLES = ("-", "--", ":")


def encoding_over_episode(rollouts: dict, tasks_by_split: dict, path: Path, max_tasks: int = 8) -> Path:
    """Mean of the most likely mixture component (top) and the component probabilities (bottom)."""
    fig, axes = plt.subplots(2, len(rollouts), figsize=(5 * len(rollouts), 6), sharex=True)
    axes = np.array(axes).reshape(2, -1)
    for j, (split, ro) in enumerate(rollouts.items()):
        tasks = tasks_by_split[split]
        for i in range(min(max_tasks, len(tasks))):
            goal = np.round(_goals_over_time(tasks[i], ro, i)[-1], 1)  # the final goal of a schedule
            means = ro.posterior_means[i].cpu().numpy()  # (T, latent dim)
            (line,) = axes[0, j].plot(means[:, 0], lw=1.0, label=f"g={goal.tolist()}")
            for d in range(1, min(means.shape[1], len(_LATENT_STYLES))):  # a 2-D latent: z_1 dashed
                axes[0, j].plot(means[:, d], lw=1.0, ls=_LATENT_STYLES[d], color=line.get_color())
        probs = ro.posterior_probs[0].cpu().numpy()
        for k in range(probs.shape[1]):
            axes[1, j].plot(probs[:, k], lw=1.0, label=f"component {k}")
        axes[0, j].set_title(
            f"{split}: mean of the most likely component"
            + (" (z_0 solid, z_1 dashed)" if ro.posterior_means.shape[-1] > 1 else "")
        )
        axes[1, j].set_title(f"{split}: component probabilities (first task)")
        axes[1, j].set_xlabel("step")
    axes[0, 0].legend(fontsize=7, ncol=2)
    axes[1, 0].legend(fontsize=7)
    return _save(fig, path)


def sweep_results(summary: dict, path: Path) -> Path:
    """Objective per trial (running best), objective against each parameter, and importances."""
    trials = summary["trials"]
    params = summary["params"]
    n_panels = 1 + len(params) + (1 if summary.get("importances") else 0)
    cols = min(3, n_panels)
    rows = -(-n_panels // cols)
    fig, axes = plt.subplots(rows, cols, figsize=(4.2 * cols, 3.4 * rows), squeeze=False)
    axes = axes.ravel()
    done = [t for t in trials if t["state"] == "COMPLETE" and t["objective"] is not None]
    pruned = [t for t in trials if t["state"] == "PRUNED"]
    failed = [t for t in trials if t["state"] == "FAIL"]
    ax = axes[0]
    if done:
        nums = [t["number"] for t in done]
        vals = [t["objective"] for t in done]
        ax.plot(nums, vals, "o", label="complete")
        order = np.argsort(nums)
        ax.step(np.array(nums)[order], np.maximum.accumulate(np.array(vals)[order]), where="post", label="best so far")
    for group, marker, name in ((pruned, "x", "pruned"), (failed, "v", "failed")):
        if group:
            ax.plot([t["number"] for t in group], [0.0] * len(group), marker, label=f"{name} (drawn at 0)")
    ax.set_xlabel("trial")
    ax.set_ylabel("objective (last-20 % score)")
    ax.legend(fontsize=7)
    for ax, key in zip(axes[1:], params, strict=False):
        xs = [t["params"].get(key) for t in done]
        ax.plot(xs, [t["objective"] for t in done], "o")
        numeric = all(isinstance(x, int | float) for x in xs)
        if numeric and xs and min(xs) > 0 and max(xs) / min(xs) > 20:
            ax.set_xscale("log")
        ax.set_xlabel(key)
        ax.set_ylabel("objective")
    used = 1 + len(params)
    if summary.get("importances"):
        ax = axes[used]
        imp = summary["importances"]
        ax.barh(list(imp), list(imp.values()))
        ax.set_title("parameter importances (PED-ANOVA)", fontsize=9)
        used += 1
    for ax in axes[used:]:
        ax.axis("off")
    return _save(fig, path)
