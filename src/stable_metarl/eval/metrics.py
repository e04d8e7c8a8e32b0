"""Scores and aggregates (SPEC §6): normalised score, stability, IQM, bootstrap CIs."""

from __future__ import annotations

import numpy as np


def normalized_score(ret: float, oracle: float, still: float) -> float:
    """(R - R_still) / (R_oracle - R_still): 0 = standing still, 1 = oracle."""
    denom = oracle - still
    return float((ret - still) / denom) if abs(denom) > 1e-12 else 0.0


#: the stability ratio divides by the peak: over a peak near 0 (a split never solved, e.g. one early
#: score of 0.01 before a fall to -1) it means nothing, so it is NaN below this peak
MIN_PEAK_FOR_STABILITY = 0.1


def stability(scores) -> dict[str, float]:
    """Mean of the last 20 % of evaluations / peak (NaN if the peak is below
    MIN_PEAK_FOR_STABILITY), and the largest drop after the peak."""
    s = np.asarray(scores, dtype=np.float64)
    if s.size == 0:
        return {"stability": float("nan"), "max_drop_after_peak": float("nan"), "peak": float("nan")}
    peak_i = int(np.argmax(s))
    last = s[-max(1, int(np.ceil(0.2 * s.size))) :]
    after = s[peak_i:]
    drop = float(np.max(np.maximum.accumulate(after) - after)) if after.size else 0.0
    ratio = float(last.mean() / s[peak_i]) if s[peak_i] >= MIN_PEAK_FOR_STABILITY else float("nan")
    return {
        "stability": ratio,
        "max_drop_after_peak": drop,
        "peak": float(s[peak_i]),
        "last_window": float(last.mean()),
    }


def iqm(values) -> float:
    """Interquartile mean: the mean of the middle 50 %."""
    v = np.sort(np.asarray(values, dtype=np.float64).ravel())
    n = v.size
    lo, hi = int(np.floor(0.25 * n)), int(np.ceil(0.75 * n))
    return float(v[lo:hi].mean()) if hi > lo else float(v.mean())


def stratified_bootstrap_ci(scores: np.ndarray, stat=iqm, reps: int = 2000, alpha: float = 0.05, seed: int = 0):
    """95 % CI of ``stat`` over a (seeds, tasks) matrix, resampling seeds and tasks within each seed."""
    scores = np.asarray(scores, dtype=np.float64)
    rng = np.random.default_rng(seed)
    n_seeds, n_tasks = scores.shape
    stats = np.empty(reps)
    for i in range(reps):
        s_idx = rng.integers(0, n_seeds, n_seeds)
        t_idx = rng.integers(0, n_tasks, (n_seeds, n_tasks))
        stats[i] = stat(scores[s_idx[:, None], t_idx])
    return float(np.quantile(stats, alpha / 2)), float(np.quantile(stats, 1 - alpha / 2))


def stratified_bootstrap_ci_ragged(per_seed, stat=iqm, reps: int = 2000, alpha: float = 0.05, seed: int = 0):
    """``stratified_bootstrap_ci`` for seeds with different numbers of tasks (a family's share of
    each seed's task pool, say): seeds resampled, then each drawn seed's own tasks."""
    per_seed = [np.asarray(s, dtype=np.float64).ravel() for s in per_seed]
    if not per_seed or any(s.size == 0 for s in per_seed):
        raise ValueError("stratified_bootstrap_ci_ragged: expected at least one seed, each with at least one task")
    rng = np.random.default_rng(seed)
    stats = np.empty(reps)
    for i in range(reps):
        drawn = [per_seed[j] for j in rng.integers(0, len(per_seed), len(per_seed))]
        stats[i] = stat(np.concatenate([s[rng.integers(0, s.size, s.size)] for s in drawn]))
    return float(np.quantile(stats, alpha / 2)), float(np.quantile(stats, 1 - alpha / 2))


#: the score levels whose first crossing measures sample efficiency (SPEC §6)
THRESHOLDS = (0.9, 0.95)


def time_to_threshold(scores, env_steps, wall_clock_s=None, thresholds=THRESHOLDS) -> dict[str, dict]:
    """{"0.9": {"env_steps": n, "wall_clock_s": t}, ...} at the first evaluation whose score is at
    least each threshold; None for both where the run never gets there (a "never").
    ``scores``, ``env_steps`` and ``wall_clock_s`` are per evaluation, in order."""
    s = np.asarray(scores, dtype=np.float64)
    if len(env_steps) != s.size or (wall_clock_s is not None and len(wall_clock_s) != s.size):
        raise ValueError(
            f"time_to_threshold: {s.size} scores but {len(env_steps)} env-step counts"
            + ("" if wall_clock_s is None else f" and {len(wall_clock_s)} wall clocks")
        )
    out = {}
    for thr in thresholds:
        hit = np.flatnonzero(s >= thr)
        i = int(hit[0]) if hit.size else None
        out[f"{thr:g}"] = {
            "env_steps": None if i is None else int(env_steps[i]),
            "wall_clock_s": None if i is None or wall_clock_s is None else float(wall_clock_s[i]),
        }
    return out


def median_time_to_threshold(per_seed: list[dict], key: str = "env_steps") -> dict:
    """Median over the seeds of one threshold's ``key``, a never counting as infinitely late (so
    the median itself is None when half the seeds or more never got there), and how many did."""
    values = [r[key] for r in per_seed]
    reached = sorted(v for v in values if v is not None)
    n = len(values)
    padded = reached + [float("inf")] * (n - len(reached))
    med = float(np.median(padded)) if n else float("inf")
    return {"median": None if not np.isfinite(med) else med, "reached": len(reached), "seeds": n}
