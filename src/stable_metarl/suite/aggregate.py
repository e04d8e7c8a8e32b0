"""Suite results -> suite.json: IQM and 95 % stratified-bootstrap CIs over seeds and tasks,
stability, time to threshold, wall clock, and the OOD comparison (SPEC §6)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from stable_metarl.config import (
    config_from_dict,
    load_preset,
    parse_overrides,
)
from stable_metarl.envs.registry import env_facts
from stable_metarl.eval.metrics import (
    THRESHOLDS,
    iqm,
    median_time_to_threshold,
    stability,
    stratified_bootstrap_ci,
    stratified_bootstrap_ci_ragged,
    time_to_threshold,
)
from stable_metarl.eval.readaptation import summarize_readaptation
from stable_metarl.suite.coverage import coverage
from stable_metarl.suite.jobs import (
    ENVS,
    INFERRING_METHODS,
    METHODS,
    PLANNED_METHODS,
    _stable_first,
    config_differences,
    job_config,
)
from stable_metarl.utils.io import atomic_write_text, strict_dumps
from stable_metarl.viz.report import write_results_report


def _task_matrix(rows: list[dict], field: str) -> np.ndarray:
    """(seeds, tasks) of one per-task field, cut to the fewest tasks any seed has."""
    n_tasks = min(len(r[field]) for r in rows)
    return np.array([r[field][:n_tasks] for r in rows], dtype=np.float64)


def result_eval_env_steps(result: dict) -> list[int] | None:
    """The env steps at each of a result's evaluations; for results written before they kept
    them, from the eval epochs (every epoch collects alike); None for a result with neither."""
    if "eval_env_steps" in result:
        return result["eval_env_steps"]
    if "eval_epochs" not in result or "env_steps" not in result:
        return None
    per_epoch = result["env_steps"] / result["eval_epochs"][-1] if result["eval_epochs"] else 0
    return [int(round(e * per_epoch)) for e in result["eval_epochs"]]


def result_time_to_threshold(result: dict, key: str) -> dict | None:
    """A result's time to each threshold on split ``key``; for results written before they
    kept it, from the curve and ``result_eval_env_steps``, with no wall clock; None for a result
    that keeps neither."""
    split = result[key]
    if "time_to_threshold" in split:
        return split["time_to_threshold"]
    steps = result_eval_env_steps(result)
    return None if steps is None else time_to_threshold(split["curve"], steps)


def threshold_aggregate(results: list[dict], key: str) -> dict:
    """{threshold: {"env_steps": median and seeds reached, "wall_clock_s": the same}}; a seed
    that never got there counts as infinitely late, so a median over a minority is None."""
    hits = [h for h in (result_time_to_threshold(r, key) for r in results if key in r) if h is not None]
    if not hits:
        return {}
    out = {}
    for thr in (f"{t:g}" for t in THRESHOLDS):
        per_seed = [h[thr] for h in hits]
        out[thr] = {"env_steps": median_time_to_threshold(per_seed, "env_steps")}
        # results written before runs logged their wall clock have none: no wall-clock median then
        if per_seed and all(h["wall_clock_s"] is not None or h["env_steps"] is None for h in per_seed):
            out[thr]["wall_clock_s"] = median_time_to_threshold(per_seed, "wall_clock_s")
    return out


def split_aggregate(results: list[dict], key: str) -> dict:
    rows = [r[key] for r in results if key in r]
    if not rows:
        return {}
    matrix = _task_matrix(rows, "task_scores")
    finals = np.asarray([r["final"] for r in rows], dtype=np.float64)  # null (no score) reads as NaN
    agg = {"seeds": len(rows), "final_median": float(np.median(finals)), "measure": "score"}
    if not np.isfinite(matrix).all() and all("task_returns" in r for r in rows):
        # no oracle to normalise by (MuJoCo): aggregate the returns themselves. Their curves are
        # NaN scores, so no stability follows below (a ratio to the peak means nothing for them).
        matrix = _task_matrix(rows, "task_returns")
        agg.update(measure="return", final_median=float(np.median(matrix.mean(axis=1))))
    if np.isfinite(matrix).all():
        lo, hi = stratified_bootstrap_ci(matrix)
        agg.update(iqm=iqm(matrix), ci_low=lo, ci_high=hi)
    # from the curve, not the stored value: results written before a change of the rule agree
    stab = [x for x in (stability(r["curve"])["stability"] for r in rows) if np.isfinite(x)]
    if stab:
        agg.update(stability_median=float(np.median(stab)), stability_min=float(np.min(stab)))
    times = threshold_aggregate(results, key) if agg["measure"] == "score" else {}
    if times:
        agg["time_to_threshold"] = times
    return agg


def family_aggregate(results: list[dict], key: str) -> dict:
    """{family: IQM and 95 % CI of its tasks' scores over seeds} for results whose tasks come in
    several families; {} when a result lacks the families (written before they were kept)."""
    rows = [r[key] for r in results if key in r]
    if not rows or not all("task_families" in r for r in rows):
        return {}
    names = sorted({n for r in rows for n in r["task_families"]})
    out = {}
    for name in names:
        per_seed = [[s for s, n in zip(r["task_scores"], r["task_families"], strict=True) if n == name] for r in rows]
        per_seed = [s for s in per_seed if s]
        lo, hi = stratified_bootstrap_ci_ragged(per_seed)
        out[name] = {
            "iqm": iqm(np.concatenate(per_seed)),
            "ci_low": lo,
            "ci_high": hi,
            "tasks": int(sum(len(s) for s in per_seed)),
            "min": float(min(min(s) for s in per_seed)),
        }
    return out


def older_preset_rows(archive_dir: Path, current: dict[str, set[str]]) -> dict[str, list[dict]]:
    """Per env, the planned methods it has no current result for but an archive folder has
    (results moved away when their preset changed): one row per archive folder and method, so
    that a table can show them marked as made with an older preset, not as missing."""
    found: dict[tuple[str, str, str], list[dict]] = {}
    for path in sorted(Path(archive_dir).rglob("seed*.json")):
        r = json.loads(path.read_text())
        env, method = r.get("env"), r.get("method")
        if env not in current or method not in PLANNED_METHODS or method in current[env]:
            continue
        folder = path.relative_to(archive_dir).parts[0]
        found.setdefault((env, folder, method), []).append(r)
    out: dict[str, list[dict]] = {}
    for (env, folder, method), results in sorted(
        found.items(), key=lambda kv: (kv[0][0], kv[0][1], *_stable_first(kv[0][2]), kv[0][2])
    ):
        out.setdefault(env, []).append(
            {
                "method": method,
                "label": METHODS[method].label,
                "folder": folder,
                "seeds": sorted(r["seed"] for r in results),
                "test": split_aggregate(results, "test"),
                "ood": split_aggregate(results, "ood"),
                "env_steps": int(np.median([r["env_steps"] for r in results])),
            }
        )
    return out


def aggregate(
    results_dir: Path, *, plan: bool = True, drop_stale: bool = True, archive_dir: Path | None = None
) -> dict:
    """suite.json: per env and method (PEARL's own protocol as its own row), and with ``plan``
    the coverage of the suite's plan (off for pilots, a few runs that are no plan's part).
    ``drop_stale`` leaves out (and lists) results whose config is not their job's today; off
    for pilots' folders, which keep runs of older configs on purpose. With ``archive_dir``, each
    env also lists the planned methods that only have results made with an older preset there
    (``older_preset_rows``)."""
    results_dir = Path(results_dir)
    per: dict[str, dict[str, list[dict]]] = {}
    stale = []
    for path in sorted(results_dir.glob("*/*/seed*.json")):
        r = json.loads(path.read_text())
        differ = result_staleness(r) if drop_stale else {}
        if differ:  # left out of every table: a changed preset or default never mixes in
            stale.append({"result": str(path.relative_to(results_dir)), "differences": differ})
            continue
        per.setdefault(r["env"], {}).setdefault(r["method"], []).append(r)
    out: dict = {"envs": {}, "total_wall_clock_s": 0.0, "stale": stale}
    if plan:
        walls = {e: {m: [r["wall_clock_s"] for r in rs] for m, rs in ms.items()} for e, ms in per.items()}
        out["coverage"] = coverage(walls, PLANNED_METHODS)
    for env, methods in per.items():
        rows = {}
        for method, results in methods.items():
            variants = {method: ("test", "ood")}
            if any("test_protocol" in r for r in results):
                variants[f"{method}_protocol"] = ("test_protocol", "ood_protocol")
            wall = float(sum(r["wall_clock_s"] for r in results))
            for name, (t_key, o_key) in variants.items():
                m = METHODS[method]
                rows[name] = {
                    "label": m.label + (" — own protocol (exploration episodes)" if name.endswith("_protocol") else ""),
                    "equivariant": m.equivariant,
                    "same_training_as": m.same_training_as,
                    "why_same": m.why_same,
                    "caveat": m.caveat,
                    "in_plan": m.in_plan,
                    "seeds": sorted(r["seed"] for r in results),
                    "test": split_aggregate(results, t_key),
                    "ood": split_aggregate(results, o_key),
                    "families": {"test": family_aggregate(results, t_key), "ood": family_aggregate(results, o_key)},
                    "wall_clock_s_total": wall,
                    "wall_clock_s_mean": wall / len(results),
                    "env_steps": int(np.median([r["env_steps"] for r in results])),
                }
            for extra in ("readaptation", "channels"):
                if any(extra in r for r in results):
                    rows[method][extra] = {str(r["seed"]): r[extra] for r in results if extra in r}
            if all("readaptation_episodes" in r for r in results):  # the seeds' episodes together
                rows[method]["readaptation_pooled"] = {
                    split: summarize_readaptation([e for r in results for e in r["readaptation_episodes"][split]])
                    for split in ("test", "ood")
                }
            out["total_wall_clock_s"] += wall
        out["envs"][env] = {
            "methods": rows,
            "comparison": ood_comparison(rows),
            "declared_group_order": declared_group_order(load_preset(ENVS[env]).env.name),
            # how the env's policies act when evaluated (a preset may sample); older configs kept no
            # key, and the oldest results no config
            "eval_actions": sorted(
                {
                    r.get("config", {}).get("train", {}).get("eval_actions", "mean")
                    for rs in methods.values()
                    for r in rs
                }
            ),
        }
    if archive_dir is not None:
        older = older_preset_rows(archive_dir, {env: set(methods) for env, methods in per.items()})
        out["archive_dir"] = _shown_path(Path(archive_dir), results_dir)
        for env, rows in older.items():
            out["envs"][env]["older_preset"] = rows
    atomic_write_text(results_dir.parent / "suite.json", strict_dumps(out, indent=2))
    return out


def _shown_path(path: Path, results_dir: Path) -> str:
    """``path`` relative to the checkout that holds ``results_dir`` (its benchmarks/results/suite),
    so that suite.json names no machine's folders; as given when it lies elsewhere."""
    parents = results_dir.resolve().parents
    if len(parents) < 3:
        return str(path)
    try:
        return str(path.resolve().relative_to(parents[2]))
    except ValueError:
        return str(path)


def is_suite_results(results_dir: Path) -> bool:
    """The plan's coverage and the staleness check belong to the suite's own results, a folder
    results/suite (also when another checkout's benchmarks/suite.py writes into it); a
    pilot's folder is a record of runs, some made with configs the suite no longer runs."""
    return Path(results_dir).resolve().parts[-2:] == ("results", "suite")


def stored_overrides(result: dict) -> dict:
    """The suite overrides a result was made with (stored as strings), parsed as on the command line."""
    return parse_overrides([f"{k}={v}" for k, v in result.get("overrides", {}).items()])


def result_staleness(result: dict) -> dict:
    """{key: [result's value, job's value now]} where a result's config differs from the config
    its job would run with today (its preset, method and overrides); {} for a result that
    predates results keeping their config (unchecked, as run_suite does)."""
    if "config" not in result:
        return {}
    want = job_config(result["env"], result["method"], result["seed"], stored_overrides(result))
    return {k: [h, w] for k, (h, w) in config_differences(config_from_dict(result["config"]), want).items()}


def declared_group_order(env_name: str) -> int:
    """|G| of the symmetry the env declares; 1 means equivariant STABLE is TIGR-style there."""
    return env_facts(env_name).group_order


def ood_comparison(rows: dict) -> dict:
    """Does equivariant STABLE's OOD CI lie above every non-equivariant baseline's?"""
    stable = rows.get("stable", {}).get("ood", {})
    if "ci_low" not in stable:
        return {"decided": False, "reason": "no STABLE OOD result with a CI"}
    beaten, not_beaten = [], []
    for name, row in rows.items():
        if row["equivariant"] or "ci_high" not in row["ood"]:
            continue
        (beaten if stable["ci_low"] > row["ood"]["ci_high"] else not_beaten).append(name)
    if not beaten and not not_beaten:
        return {"decided": False, "reason": "no non-equivariant baseline has an OOD result yet"}
    return {"decided": True, "beaten": beaten, "not_beaten": not_beaten}


def write_env_report(results_dir: Path, env: str, out_dir: Path) -> Path:
    """The report of one env's results: learning curves per method with seed bands, and the
    trajectories and encodings of STABLE's first seed on disk. Without one: an earlier report's
    figures if they show a method ranked higher in INFERRING_METHODS than any run on disk, else the
    first run on disk of the best-ranked method (any method's, last)."""
    results = [json.loads(p.read_text()) for p in sorted((Path(results_dir) / env).glob("*/seed*.json"))]
    results.sort(key=lambda r: (*_stable_first(r["method"]), r["method"], r["seed"]))  # the table's order
    labels = {name: m.label for name, m in METHODS.items()}
    return write_results_report(results, labels, out_dir, episode_methods=INFERRING_METHODS)
