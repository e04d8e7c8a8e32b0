"""``stable-metarl report DIR [...]``: PNG figures and a Markdown summary of runs and sweeps.

A DIR holding ``summary.json`` is a run; one holding ``sweep.json`` is a sweep (its trials, the
objective against each parameter, importances and the best trial).
"""

from __future__ import annotations

import json
import re
from pathlib import Path
from typing import NamedTuple

import yaml

from stable_metarl.algorithms.runner import load_experiment
from stable_metarl.config import load_run_config
from stable_metarl.utils.io import atomic_write_text, read_metrics
from stable_metarl.viz import plots


def run_label(run_dir: Path, summary: dict) -> str:
    """What distinguishes methods: env, algorithm or group, a non-default policy input, and the
    evaluation protocol where it is not the mean action."""
    cfg = yaml.safe_load((run_dir / "config.yaml").read_text())
    train = cfg.get("train", {})
    if train.get("algorithm", "stable") == "pearl":
        method = "PEARL"
    else:
        method = "STABLE" if summary["group"] == "declared" else "trivial group"
        if train.get("policy_input", "sample") != "sample":
            method += f", {train['policy_input']} input"
        if not cfg.get("sac", {}).get("equivariant", True):
            method += ", plain policy"
        if train.get("relabel", "buffer") != "buffer":
            method += f", relabel per {train['relabel']}"
    if train.get("eval_actions", "mean") != "mean":  # scores of another evaluation protocol
        method += ", evaluated with sampled actions"
    return f"{summary['env']} / {method}"


def _acting(run_dirs: list[Path]) -> str:
    """How the drawn episodes act: they are the run's own evaluation (``train.eval_actions``)."""
    ways = {load_run_config(rd).train.eval_actions for rd in run_dirs}
    if ways == {"mean"}:
        return "deterministic policy"
    if ways == {"sample"}:
        return "actions sampled from the policy"
    return "each run's own evaluation actions (mean or sampled)"


def _velocity_dt(env) -> float:
    """Time per step in the env's own velocity (toy: step size; MuJoCo: dt), for the velocity plot."""
    env = getattr(env, "base", env)  # a non-stationary wrapper
    return float(getattr(env, "step_size", None) or getattr(env, "dt", 1.0))


def _episode_figures(run_dir: str | Path, out: Path, suffix: str = "") -> list[Path]:
    """Position against goal, and the encoding, over one zero-shot episode per task of a run."""
    exp = load_experiment(run_dir)
    _, rollouts = exp.evaluate()
    positions = out / f"positions_vs_goals{suffix}.png"
    return [
        plots.positions_vs_goals(rollouts, exp.eval_tasks, positions, dt=_velocity_dt(exp.env)),
        plots.encoding_over_episode(rollouts, exp.eval_tasks, out / f"encoding{suffix}.png"),
    ]


#: runs of one report whose episodes are drawn (each run's figures are two PNGs)
EPISODE_FIGURE_RUNS = 4


def _run_section(run_dirs: list[Path], out: Path) -> tuple[list[str], list[Path]]:
    groups: dict[str, list[list[dict]]] = {}
    rows = []
    for rd in run_dirs:
        summary = json.loads((rd / "summary.json").read_text())
        groups.setdefault(run_label(rd, summary), []).append(read_metrics(rd / "metrics.jsonl"))
        rows.append((rd, summary))
    figs = [
        plots.learning_curves(groups, out / "score_vs_epoch.png", "epoch"),
        plots.learning_curves(groups, out / "score_vs_env_steps.png", "env_steps"),
    ]
    drawn_dirs = run_dirs[:EPISODE_FIGURE_RUNS]
    unique = len({rd.name for rd in drawn_dirs}) == len(drawn_dirs)
    for i, rd in enumerate(drawn_dirs):  # the first run's figures keep the plain names
        figs += _episode_figures(rd, out, "" if i == 0 else f"_{rd.name}" if unique else f"_{i}")
    lines = [
        "| run | env | method | seed | test final | OOD final | test stability | test return | OOD return "
        "| wall clock s |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    for rd, s in rows:
        t, o = s.get("test", {}), s.get("ood", {})
        nan = float("nan")
        cells = [t.get("final_score"), o.get("final_score"), t.get("stability")]
        scores = " | ".join(_cell(c) for c in cells)
        # runs summarised before returns were kept have none
        scores += "".join(f" | {(x.get('returns') or [nan])[-1]:.1f}" for x in (t, o))
        method = run_label(rd, s).split(" / ", 1)[1]
        lines.append(f"| {rd.name} | {s['env']} | {method} | {s['seed']} | {scores} | {s['wall_clock_s']:.0f} |")
    lines += _threshold_lines(rows)
    drawn = ", ".join(str(rd) for rd in drawn_dirs)
    acting = _acting(drawn_dirs)
    lines += ["", f"Trajectories and encodings of {drawn} (in that order), {acting}, zero-shot.", ""]
    return lines, figs


def _threshold_lines(rows: list[tuple[Path, dict]]) -> list[str]:
    """Env steps and wall clock to each run's first evaluation at each score threshold."""
    timed = [(rd, s) for rd, s in rows if "time_to_threshold" in s.get("test", {})]
    if not timed:
        return []
    thresholds = list(timed[0][1]["test"]["time_to_threshold"])
    header = " | ".join(f"{split} ≥ {t}" for split in ("test", "OOD") for t in thresholds)
    lines = ["", "Time to threshold (first evaluation at the score; env steps, wall clock):", ""]
    lines += [f"| run | {header} |", "|---|" + "---|" * (2 * len(thresholds))]
    for rd, s in timed:
        cells = []
        for split in ("test", "ood"):
            for t in thresholds:
                hit = s.get(split, {}).get("time_to_threshold", {}).get(t, {})
                if hit.get("env_steps") is None:
                    cells.append("never")
                else:
                    wall = hit.get("wall_clock_s")
                    cells.append(f"{hit['env_steps'] / 1000:.0f} k" + ("" if wall is None else f", {wall:.0f} s"))
        lines.append(f"| {rd.name} | " + " | ".join(cells) + " |")
    return lines


def _cell(value) -> str:
    """A number to 3 decimals; an undefined one (null in strict JSON) as a dash."""
    return "—" if value is None or value != value else f"{value:.3f}"


def result_records(result: dict) -> list[dict]:
    """A suite result's evaluation curves as the metric records learning curves are drawn from."""
    epochs = result["eval_epochs"]
    per_epoch = result["env_steps"] / max(epochs[-1], 1) if epochs else 0.0
    records = [{"epoch": e, "env_steps": e * per_epoch} for e in epochs]
    for split in ("test", "ood"):
        for metric, key in (("score", "curve"), ("return", "return_curve")):
            for rec, value in zip(records, result[split].get(key) or [], strict=False):
                rec[f"eval/{split}_{metric}"] = value
    return records


def write_results_report(
    results: list[dict], labels: dict[str, str], out_dir: str | Path, episode_methods: list[str] | None = None
) -> Path:
    """The suite's per-env report from its result files: learning curves per method with seed bands
    (the curves are kept in the results, so a deleted run directory loses nothing there), a table of
    every seed, and the trajectories and encodings of one run.

    That run's method is ranked by ``episode_methods`` (most wanted first; a method not in it ranks
    last; None: every method alike). The first result of the best-ranked method whose run directory
    is on disk is drawn, unless an earlier report in ``out_dir`` drew a better-ranked method's run
    (its directory gone, as on a fresh checkout): then its figures are kept, with the line that
    names their run, so that a redraw never replaces STABLE's figures with an ablation's. Figures
    of a run that is no longer among ``results`` (its preset changed, its result moved away) are
    deleted, not kept.
    """
    out = Path(out_dir)
    groups: dict[str, list[list[dict]]] = {}
    for r in results:
        groups.setdefault(labels.get(r["method"], r["method"]), []).append(result_records(r))
    figs = [
        plots.learning_curves(groups, out / "score_vs_epoch.png", "epoch"),
        plots.learning_curves(groups, out / "score_vs_env_steps.png", "env_steps"),
    ]
    lines = [
        "# Report",
        "",
        "| env | method | seed | test final | OOD final | test stability | wall clock s |",
        "|---|---|---|---|---|---|---|",
    ]
    for r in results:
        cells = " | ".join(_cell(r[k].get(m)) for k, m in (("test", "final"), ("ood", "final"), ("test", "stability")))
        lines.append(
            f"| {r['env']} | {labels.get(r['method'], r['method'])} | {r['seed']} | {cells} | {r['wall_clock_s']:.0f} |"
        )
    wanted = episode_methods or []

    def rank(method: str | None) -> int:
        return wanted.index(method) if method in wanted else len(wanted)

    on_disk = [r for r in results if (Path(r["run_dir"]) / "summary.json").exists()]
    on_disk.sort(key=lambda r: rank(r["method"]))  # stable sort: results' own order within a rank
    earlier = _earlier_episode_figures(out, labels)
    if earlier is not None and (earlier.method, earlier.seed) not in {(r["method"], r["seed"]) for r in results}:
        for f in earlier.figs:  # drawn from a run these results no longer hold: not theirs to show
            f.unlink()
        earlier = None
    if on_disk and (earlier is None or rank(on_disk[0]["method"]) <= rank(earlier.method)):
        first = on_disk[0]
        figs += _episode_figures(first["run_dir"], out)
        # env, method and seed name the run; its directory is a path on the machine that ran it
        who = f"{labels.get(first['method'], first['method'])}, seed {first['seed']}"
        lines += ["", f"Trajectories and encodings: {who}, {_acting([first['run_dir']])}, zero-shot.", ""]
    elif earlier is not None:
        figs += earlier.figs
        lines += ["", earlier.line.removesuffix(_KEPT) + _KEPT, ""]
    else:
        lines += ["", _NO_RUN, ""]
    lines += [f"![{f.stem}]({f.name})" for f in figs]
    atomic_write_text(out / "report.md", "\n".join(lines) + "\n")
    return out


_KEPT = " (kept from an earlier report: its run directory is gone)"
_NO_RUN = "Trajectories and encodings: no result's run directory is on disk any more."


class _EarlierFigures(NamedTuple):
    line: str  # the caption naming their run
    figs: list[Path]
    method: str | None  # None where no label matches the caption
    seed: int | None


def _earlier_episode_figures(out: Path, labels: dict[str, str]) -> _EarlierFigures | None:
    """The trajectory figures an earlier report in ``out`` drew, if it drew them."""
    figs = [out / "positions_vs_goals.png", out / "encoding.png"]
    report = out / "report.md"
    if not report.exists() or not all(f.exists() for f in figs):
        return None
    prefix = "Trajectories and encodings: "
    for line in report.read_text().splitlines():
        if line.startswith(prefix) and line != _NO_RUN:
            named = line[len(prefix) :]
            for method, label in labels.items():
                if m := re.match(rf"{re.escape(label)}, seed (\d+)", named):
                    return _EarlierFigures(line, figs, method, int(m.group(1)))
            return _EarlierFigures(line, figs, None, None)
    return None


def _sweep_section(sweep_dir: Path, out: Path) -> tuple[list[str], list[Path]]:
    summary = json.loads((sweep_dir / "sweep.json").read_text())
    fig = plots.sweep_results(summary, out / f"sweep_{sweep_dir.name}.png")
    lines = [f"## Sweep {summary['study']} ({summary['sampler']}, seeds {summary['seeds']})", ""]
    lines.append(f"Objective: {summary['objective']}. Trials by state: {summary['counts']}.")
    if "best" in summary:
        b = summary["best"]
        lines.append(f"Best: trial {b['number']}, objective {b['objective']:.3f}, params `{b['params']}`.")
    done = sorted(
        (t for t in summary["trials"] if t["objective"] is not None), key=lambda t: t["objective"], reverse=True
    )
    lines += ["", "| trial | objective | peak | " + " | ".join(summary["params"]) + " |"]
    lines.append("|---|---|---|" + "---|" * len(summary["params"]))
    for t in done[:10]:
        vals = " | ".join(f"{t['params'].get(k)}" for k in summary["params"])
        peak = "—" if t["peak"] is None else f"{t['peak']:.3f}"
        lines.append(f"| {t['number']} | {t['objective']:.3f} | {peak} | {vals} |")
    lines.append("")
    return lines, [fig]


def write_report(dirs: list[str | Path], out_dir: str | Path | None = None) -> Path:
    dirs = [Path(d) for d in dirs]
    for d in dirs:
        if not (d / "summary.json").exists() and not (d / "sweep.json").exists():
            raise FileNotFoundError(f"{d}: neither a finished run (summary.json) nor a sweep (sweep.json)")
    out = Path(out_dir) if out_dir else dirs[0] / "report"
    runs = [d for d in dirs if (d / "summary.json").exists()]
    sweeps = [d for d in dirs if (d / "sweep.json").exists()]
    lines, figs = ["# Report", ""], []
    if runs:
        run_lines, run_figs = _run_section(runs, out)
        lines += run_lines
        figs += run_figs
    for sd in sweeps:
        sweep_lines, sweep_figs = _sweep_section(sd, out)
        lines += sweep_lines
        figs += sweep_figs
    lines += [f"![{f.stem}]({f.name})" for f in figs]
    atomic_write_text(out / "report.md", "\n".join(lines) + "\n")
    return out
