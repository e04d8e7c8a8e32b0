"""``stable-metarl report RUN_DIR [...]``: PNG figures and a Markdown summary of runs."""

from __future__ import annotations

import json
from pathlib import Path

from stable_metarl.utils.io import atomic_write_text
from stable_metarl.viz import plots


def _metrics(run_dir: Path) -> list[dict]:
    return [json.loads(x) for x in (run_dir / "metrics.jsonl").read_text().splitlines() if x.strip()]


def write_report(run_dirs: list[str | Path], out_dir: str | Path | None = None) -> Path:
    from stable_metarl.algorithms.stable import load_experiment

    run_dirs = [Path(r) for r in run_dirs]
    out = Path(out_dir) if out_dir else run_dirs[0] / "report"
    groups: dict[str, list[list[dict]]] = {}
    rows = []
    for rd in run_dirs:
        summary = json.loads((rd / "summary.json").read_text())
        label = f"{summary['env']} / {summary['group']}"
        groups.setdefault(label, []).append(_metrics(rd))
        rows.append((rd, summary))
    figs = [
        plots.learning_curves(groups, out / "score_vs_epoch.png", "epoch"),
        plots.learning_curves(groups, out / "score_vs_env_steps.png", "env_steps"),
    ]
    exp = load_experiment(run_dirs[0])
    _, rollouts = exp.evaluate()
    figs.append(plots.positions_vs_goals(rollouts, exp.eval_tasks, out / "positions_vs_goals.png"))
    figs.append(plots.encoding_over_episode(rollouts, exp.eval_tasks, out / "encoding.png"))
    lines = [
        "# Report",
        "",
        "| run | env | group | seed | test final | OOD final | test stability | wall clock s |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for rd, s in rows:
        t, o = s.get("test", {}), s.get("ood", {})
        nan = float("nan")
        cells = [t.get("final_score", nan), o.get("final_score", nan), t.get("stability", nan)]
        scores = " | ".join(f"{c:.3f}" for c in cells)
        lines.append(f"| {rd.name} | {s['env']} | {s['group']} | {s['seed']} | {scores} | {s['wall_clock_s']:.0f} |")
    lines += ["", f"Trajectories and encodings: first run ({run_dirs[0]}), deterministic policy, zero-shot.", ""]
    lines += [f"![{f.stem}]({f.name})" for f in figs]
    atomic_write_text(out / "report.md", "\n".join(lines) + "\n")
    return out
