"""How much of the suite's plan is on disk, and what the rest would cost to run.

The plan is every method on every env with ``PLANNED_SEEDS[env]`` seeds. A missing run's cost is
estimated from measured wall clocks only, in this order: the method's own runs on that env; its
median ratio to STABLE on the envs where both ran, times STABLE's time on that env; STABLE's time
on that env; the median time of the methods that ran on that env. A cost with none of these is
left unknown rather than guessed.
"""

from __future__ import annotations

import numpy as np

#: seeds per (env, method) that the suite's plan asks for: 5 on the toy envs, 3 on MuJoCo
PLANNED_SEEDS: dict[str, int] = {
    "toy1d": 5,
    "toy2d": 5,
    "toy1d-multi": 5,
    "toy1d-nonstationary": 5,
    "cheetah-vel": 3,
    "cheetah-dir": 3,
    "ant-goal": 3,
}


def _ratio_to_stable(walls: dict[str, dict[str, list[float]]], method: str) -> float | None:
    ratios = [
        np.mean(by_method[method]) / np.mean(by_method["stable"])
        for by_method in walls.values()
        if by_method.get(method) and by_method.get("stable")
    ]
    return float(np.median(ratios)) if ratios else None


def coverage(walls: dict[str, dict[str, list[float]]], methods: list[str]) -> dict:
    """walls: env -> method -> the wall clock (s) of each finished seed.

    Returns per env the seeds planned, per method the seeds done and missing with the estimated
    seconds per missing seed and where the estimate comes from, and the env's and the plan's totals.
    """
    ratios = {m: _ratio_to_stable(walls, m) for m in methods}
    envs: dict[str, dict] = {}
    for env, planned in PLANNED_SEEDS.items():
        by_method = walls.get(env, {})
        stable_s = float(np.mean(by_method["stable"])) if by_method.get("stable") else None
        ran = [np.mean(w) for w in by_method.values() if w]
        env_median_s = float(np.median(ran)) if ran else None
        cells = {}
        for method in methods:
            done = len(by_method.get(method, []))
            cell: dict = {"done": done, "missing": max(0, planned - done)}
            if done:
                cell.update(per_seed_s=float(np.mean(by_method[method])), estimate="measured")
            elif stable_s is not None and ratios[method] is not None:
                cell.update(per_seed_s=ratios[method] * stable_s, estimate=f"{ratios[method]:.2f} x STABLE's time")
            elif stable_s is not None:
                cell.update(per_seed_s=stable_s, estimate="STABLE's time")
            elif env_median_s is not None:
                cell.update(per_seed_s=env_median_s, estimate="median of the env's methods")
            cells[method] = cell
        missing = [c for c in cells.values() if c["missing"]]
        envs[env] = {
            "planned": planned,
            "methods": cells,
            "missing_runs": sum(c["missing"] for c in missing),
            "missing_s": sum(c["missing"] * c["per_seed_s"] for c in missing if "per_seed_s" in c),
            "missing_unknown_cost": sum(c["missing"] for c in missing if "per_seed_s" not in c),
        }
    totals = {k: sum(e[k] for e in envs.values()) for k in ("missing_runs", "missing_s", "missing_unknown_cost")}
    return {"envs": envs, **totals}
