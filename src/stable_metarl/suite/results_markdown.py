"""benchmarks/RESULTS.md, written from suite.json only (never by hand)."""

from __future__ import annotations

from stable_metarl.eval.metrics import MIN_PEAK_FOR_STABILITY


def _fmt(agg: dict, key: str = "iqm") -> str:
    if key not in agg:
        return f"{agg['final_median']:.3f} (median, no CI)" if "final_median" in agg else "—"
    if agg.get("measure") == "return":
        return f"{agg[key]:.1f} [{agg['ci_low']:.1f}, {agg['ci_high']:.1f}]"
    return f"{agg[key]:.3f} [{agg['ci_low']:.3f}, {agg['ci_high']:.3f}]"


def _stab(agg: dict) -> str:
    return f"{agg['stability_median']:.2f} ({agg['stability_min']:.2f})" if "stability_median" in agg else "—"


def results_markdown(suite: dict, command: str = "python benchmarks/suite.py") -> str:
    lines = [
        "# Benchmark results",
        "",
        f"Generated from `benchmarks/results/suite.json` by `{command}`; do not edit by hand.",
        "Scores are normalised (0 = standing still, 1 = the oracle that knows the task); a MuJoCo",
        "task's oracle is an agent told its task (cheetah-vel's v*, cheetah-dir's direction, ant-goal's goal), trained",
        "once and cached (`docs/benchmarks.md`). IQM and 95 %",
        "stratified-bootstrap CIs are over seeds and evaluation tasks of the final policy; stability",
        "is the mean of the last 20 % of evaluations over the peak, median over seeds (min), over the",
        f"seeds whose peak reached {MIN_PEAK_FOR_STABILITY} (— if none: over a split never solved the",
        "ratio means nothing).",
        "",
        f"Total wall clock of every run below: {suite['total_wall_clock_s'] / 3600:.2f} h on this machine.",
        "",
    ]
    if "coverage" in suite:
        lines += [_coverage_summary(suite["coverage"]), ""]
    if suite.get("stale"):
        lines += [
            f"**{len(suite['stale'])} stale results are left out of every table:** their config differs "
            "from the one their job runs with now (result's value, job's value). Move them away and "
            "rerun the jobs.",
            "",
            *(
                f"- `{s['result']}`: " + ", ".join(f"`{k}` {h!r} → {w!r}" for k, (h, w) in s["differences"].items())
                for s in suite["stale"]
            ),  # fmt: skip
            "",
        ]
    for env, block in suite["envs"].items():
        rows = block["methods"]
        measure = "return" if any(r["test"].get("measure") == "return" for r in rows.values()) else "score"
        what = "IQM" if measure == "score" else "return IQM"
        lines += [
            f"## {env}",
            "",
            f"| method | seeds | test {what} [95 % CI] | OOD {what} [95 % CI] | stability test | stability OOD "
            "| env steps | wall clock per seed |",
            "|---|---|---|---|---|---|---|---|",
        ]
        for row in rows.values():
            lines.append(
                f"| {row['label']} | {len(row['seeds'])} | {_fmt(row['test'])} | {_fmt(row['ood'])} | "
                f"{_stab(row['test'])} | {_stab(row['ood'])} | {row['env_steps']} | "
                f"{row['wall_clock_s_mean'] / 60:.1f} min |"
            )
        lines += _sample_efficiency_table(rows)
        if measure == "return":
            lines.append("")
            lines.append(
                f"{env}: undiscounted episode returns (no cached oracle to normalise by; higher is better); "
                "stability is not defined for returns."
            )
        for name, row in rows.items():
            if name.endswith("_protocol"):  # its method's runs, so its method's notes
                continue
            notes = []
            if row.get("same_training_as") in rows:
                same = rows[row["same_training_as"]]["label"]
                notes.append(
                    f"{row['label']} is the same computation as {same} up to float rounding: {row['why_same']}."
                )
            if row.get("caveat"):
                notes.append(f"{row['label']}: {row['caveat']}.")
            if notes and not row.get("in_plan", True):
                notes[-1] += " It is outside the plan; its runs on disk are tabled."
            for note in notes:
                lines += ["", note]
        # a method's protocol row shares its runs: count each method's runs once
        env_wall = sum(r["wall_clock_s_total"] for name, r in rows.items() if not name.endswith("_protocol"))
        n_runs = sum(len(r["seeds"]) for name, r in rows.items() if not name.endswith("_protocol"))
        lines.append("")
        runs = f"{n_runs} run" + ("s" if n_runs != 1 else "")
        lines.append(f"{runs}, {env_wall / 3600:.2f} h of wall clock in all (one run per core).")
        if block.get("declared_group_order") == 1:
            lines += [
                "",
                f"{env} declares no symmetry (its group is trivial), so every network is a plain one (the "
                "oracle's too) and STABLE here is the TIGR-style agent: the same computation, which on CPU "
                "gives the same numbers. The plain-policy ablation is the same method too, but its policy "
                "is built from torch layers, initialised from other random draws.",
            ]
        protocols = block.get("eval_actions", ["mean"])
        if protocols == ["sample"]:
            lines += [
                "",
                f"{env} is evaluated with actions sampled from each policy (`train.eval_actions=sample`, its "
                "preset's protocol), every method alike; an env without this line evaluates the policy's mean action.",
            ]
        elif len(protocols) > 1:
            lines += ["", f"{env}'s results mix evaluation protocols ({', '.join(protocols)} actions)."]
        lines += _older_preset_table(env, block.get("older_preset", []), suite.get("archive_dir"))
        comp = block["comparison"]
        lines.append("")
        if not comp["decided"]:
            lines.append(f"OOD comparison: undecided ({comp['reason']}).")
        else:
            beaten = ", ".join(comp["beaten"]) or "none"
            lines.append(f"OOD: STABLE's CI lies above those of: {beaten}.")
            if comp["not_beaten"]:
                lines.append(f"**Not beaten with non-overlapping CIs: {', '.join(comp['not_beaten'])}.**")
        with_families = {k: r for k, r in rows.items() if r.get("families", {}).get("test")}
        if with_families:
            lines += [
                "",
                "Per task family (IQM and 95 % CI over seeds and that family's tasks; the lowest task score "
                "in brackets after the task count). A velocity target near 0 leaves almost no room between "
                "standing still and the oracle, so one such task can score far below -1 and pull a mean "
                "down; an IQM is robust to that.",
                "",
                "| method | family | test IQM [95 % CI] | OOD IQM [95 % CI] | tasks test (lowest) "
                "| tasks OOD (lowest) |",
                "|---|---|---|---|---|---|",
            ]
            for row in with_families.values():
                fam_test, fam_ood = row["families"]["test"], row["families"].get("ood", {})
                for name, t in fam_test.items():
                    o = fam_ood.get(name)
                    lines.append(
                        f"| {row['label']} | {name} | {_fmt(t)} | {_fmt(o) if o else '—'} | "
                        f"{t['tasks']} ({t['min']:.1f}) | " + (f"{o['tasks']} ({o['min']:.1f}) |" if o else "— |")
                    )
        if any("readaptation" in row for row in rows.values()):
            lines += [
                "",
                "Re-adaptation after each task change, every seed's test or OOD episodes together. A "
                "segment's score is 0 for standing still where the change found the agent and 1 for a "
                "straight path at full speed from there (what an agent told of the change would do), so "
                "it differs from the episode scores above, whose 0 is standing still at the start. Extra "
                "steps: the median over all segments of the steps to within 1 of the new goal minus the "
                "straight path's, a segment never completed counting as infinitely late (so 'never' when "
                "half or more were not).",
            ]
        for row in rows.values():
            pooled = row.get("readaptation_pooled")
            if "readaptation" in row and pooled is None:
                lines += ["", f"Re-adaptation: {row['label']}: a result lacks its episodes (written before they "
                          "were kept); rerun its job's evaluation to pool them."]  # fmt: skip
            elif pooled is not None:
                lines += ["", f"Re-adaptation: {row['label']}", ""]
                lines += [
                    "| split | segment | score | median extra steps vs straight path | reached goal | segments |",
                    "|---|---|---|---|---|---|",
                ]
                for split in ("test", "ood"):
                    for k, seg in enumerate(pooled[split]):
                        ex = "never" if seg["median_extra_steps"] is None else f"{seg['median_extra_steps']:.0f}"
                        lines.append(
                            f"| {split} | {k} | {seg['score']:.3f} | {ex} | {seg['reached']:.2f} | {seg['episodes']} |"
                        )
            if "channels" in row:
                lines += ["", f"Task channel per family ({row['label']}; q(c) over the second half of episodes):", ""]
                lines += [
                    "| seed | split | goal family q(c) | velocity family q(c) | separation |",
                    "|---|---|---|---|---|",
                ]
                for seed, by_split in row["channels"].items():
                    for split, ch in by_split.items():
                        fam = ch["per_family"]
                        cells = [" / ".join(f"{p:.2f}" for p in fam.get(str(f), [])) or "—" for f in (0, 1)]
                        lines.append(f"| {seed} | {split} | {cells[0]} | {cells[1]} | {ch['separation']:.2f} |")
        lines.append("")
    if "coverage" in suite:
        lines += _coverage_table(suite["coverage"])
    return "\n".join(lines) + "\n"


def _older_preset_table(env: str, rows: list[dict], archive: str | None) -> list[str]:
    """The planned methods whose only results on this env were made with an older preset: shown
    apart and marked, with where they are kept, rather than only counted as missing."""
    if not rows:
        return []

    def first(agg: dict) -> str:
        hit = agg.get("time_to_threshold", {}).get("0.9")
        return _time_cell(hit["env_steps"], "steps") if hit else "—"

    lines = [
        "",
        f"Made with an older preset of {env}, before it changed, and kept in `{archive}/<folder>/`: the "
        "planned methods that have no result with the current preset. Not comparable with the rows above.",
        "",
        "| method (older preset) | folder | seeds | test IQM [95 % CI] | OOD IQM [95 % CI] | test ≥ 0.9 | OOD ≥ 0.9 "
        "| env steps |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for row in rows:
        lines.append(
            f"| {row['label']} | {row['folder']} | {len(row['seeds'])} | {_fmt(row['test'])} | {_fmt(row['ood'])} | "
            f"{first(row['test'])} | {first(row['ood'])} | {row['env_steps']} |"
        )
    return lines


def _time_cell(hit: dict, unit: str) -> str:
    """'median (reached/seeds)', the median in thousands of env steps or in seconds."""
    if hit["median"] is None:
        return f"never ({hit['reached']}/{hit['seeds']})"
    value = f"{hit['median'] / 1000:.0f} k" if unit == "steps" else f"{hit['median']:.0f} s"
    return f"{value} ({hit['reached']}/{hit['seeds']})"


def _sample_efficiency_table(rows: dict) -> list[str]:
    """Env steps (and wall clock, where runs logged it) to the first evaluation at each
    threshold, median over seeds with how many got there; the oracle is the reference row."""
    scored = {k: r for k, r in rows.items() if r["test"].get("time_to_threshold") and not k.endswith("_protocol")}
    if not scored:
        return []
    thresholds = list(next(iter(scored.values()))["test"]["time_to_threshold"])
    header = " | ".join(f"{split} ≥ {t}" for split in ("test", "OOD") for t in thresholds)
    lines = [
        "",
        "Sample efficiency: env steps to the first evaluation at each score, median over seeds "
        "(seeds that got there / seeds; a seed that never did counts as infinitely late), and below "
        "them the wall clock per run where the runs logged it.",
        "",
        f"| method | {header} |",
        "|---|" + "---|" * (2 * len(thresholds)),
    ]
    for name, row in scored.items():
        cells, walls = [], []
        for split in ("test", "ood"):
            for t in thresholds:
                hit = row[split]["time_to_threshold"][t]
                cells.append(_time_cell(hit["env_steps"], "steps"))
                walls.append(_time_cell(hit["wall_clock_s"], "s") if "wall_clock_s" in hit else "—")
        label = row["label"] + (" (reference)" if name == "oracle" else "")
        lines.append(f"| {label} | " + " | ".join(cells) + " |")
        if any(w != "—" for w in walls):
            lines.append("| ↳ wall clock | " + " | ".join(walls) + " |")
    return lines


def _coverage_summary(cov: dict) -> str:
    planned = sum(e["planned"] * len(e["methods"]) for e in cov["envs"].values())
    unknown = f" ({cov['missing_unknown_cost']} of them at an unknown cost)" if cov["missing_unknown_cost"] else ""
    by_count: dict[int, list[str]] = {}
    for env, e in cov["envs"].items():
        by_count.setdefault(e["planned"], []).append(env)
    seeds = "; ".join(f"{n} on {', '.join(envs)}" for n, envs in by_count.items())
    if not cov["missing_runs"]:
        return f"Plan: all {planned} runs done (seeds of every method: {seeds})."
    return (
        f"Plan: {planned - cov['missing_runs']} of {planned} runs done (seeds of every method: {seeds}). "
        f"The other {cov['missing_runs']}{unknown} would take about "
        f"{cov['missing_s'] / 3600:.1f} h of one core, {cov['missing_s'] / 7200:.1f} h with one run on each of "
        "2 cores (the coverage table at the end)."
    )


def _coverage_table(cov: dict) -> list[str]:
    methods = list(next(iter(cov["envs"].values()))["methods"])
    lines = [
        "## Coverage of the plan",
        "",
        "Seeds done / planned per env and method, and what the missing ones would cost on one core. "
        "A missing run's time is its method's measured time on that env, else its median ratio to "
        "STABLE elsewhere times STABLE's time there, else STABLE's time there, else the median over "
        "the env's methods.",
        "",
        "| env | " + " | ".join(methods) + " | missing runs | about (one core) |",
        "|---" * (len(methods) + 3) + "|",
    ]
    for env, e in cov["envs"].items():
        cost = f"{e['missing_s'] / 3600:.1f} h" + (" + unknown" if e["missing_unknown_cost"] else "")
        row = " | ".join(f"{c['done']}/{e['planned']}" for c in e["methods"].values())
        lines.append(f"| {env} | {row} | {e['missing_runs']} | {cost} |")
    lines.append("")
    return lines
