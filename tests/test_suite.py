"""The benchmark suite's bookkeeping and measures: resumable jobs, aggregates, RESULTS.md,
re-adaptation after task changes, channel separation, and the ablation networks."""

import json
import shutil
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest
import torch

import tiny_config
from stable_metarl.algorithms.runner import train
from stable_metarl.algorithms.stable import StableExperiment
from stable_metarl.config import PearlConfig
from stable_metarl.envs.nonstationary import TaskSchedule
from stable_metarl.envs.task import Task
from stable_metarl.eval.channels import channel_probabilities
from stable_metarl.eval.metrics import iqm, stability, stratified_bootstrap_ci_ragged
from stable_metarl.eval.readaptation import compact_records, segment_readaptation, summarize_readaptation
from stable_metarl.nn.equivariance import equivariance_error
from stable_metarl.suite import coverage as coverage_module
from stable_metarl.suite.aggregate import (
    aggregate,
    declared_group_order,
    family_aggregate,
    is_suite_results,
    ood_comparison,
    result_staleness,
    split_aggregate,
    write_env_report,
)
from stable_metarl.suite.coverage import PLANNED_SEEDS, coverage
from stable_metarl.suite.jobs import (
    METHODS,
    PLANNED_METHODS,
    adopt_run,
    config_differences,
    job_config,
    run_suite,
    task_families,
)
from stable_metarl.suite.results_markdown import results_markdown
from stable_metarl.symmetry import direct_sum

TINY = {
    **tiny_config.TINY,
    "train.epochs": 2,
    "train.recon_steps": 2,
    "train.policy_steps": 3,
    "env.num_train_tasks": 6,
    "env.num_test_tasks": 4,
    "env.num_ood_tasks": 4,
}


def test_suite_runs_skips_done_jobs_resumes_killed_ones_and_writes_results(tmp_path):
    results, runs = tmp_path / "results" / "suite", tmp_path / "runs"
    # a run killed after its first epoch: the suite must resume it, not restart it
    killed = runs / "toy1d" / "stable" / "seed1"
    train(job_config("toy1d", "stable", 1, TINY), killed, progress=False, stop_after_epochs=1)
    first_epoch = (killed / "metrics.jsonl").read_text().splitlines()[0]
    log = []
    kw = {"results_dir": results, "runs_dir": runs, "overrides": TINY, "log": log.append}
    run_suite(["toy1d"], ["stable", "pearl"], [0, 1], **kw)
    assert sum(x.startswith("done") for x in log) == 4
    assert not list(runs.rglob("*.claim*"))  # every claim released, no temporary file left
    assert (killed / "metrics.jsonl").read_text().splitlines()[0] == first_epoch
    r = json.loads((results / "toy1d" / "pearl" / "seed0.json").read_text())
    assert len(r["ood"]["task_scores"]) == 4 and len(r["ood_protocol"]["task_scores"]) == 4
    log.clear()
    run_suite(["toy1d"], ["stable", "pearl"], [0, 1], **kw)
    assert log and all(x.startswith("skip") for x in log)

    suite = aggregate(results)
    assert (tmp_path / "results" / "suite.json").exists()
    rows = suite["envs"]["toy1d"]["methods"]
    assert set(rows) == {"stable", "pearl", "pearl_protocol"}
    for row in rows.values():
        assert row["ood"]["ci_low"] <= row["ood"]["iqm"] <= row["ood"]["ci_high"]
        assert row["seeds"] == [0, 1]
    md = results_markdown(suite)
    assert "## toy1d" in md and "PEARL — own protocol" in md and "STABLE (equivariant)" in md
    assert suite["envs"]["toy1d"]["eval_actions"] == ["mean"]  # read from the results' configs
    # its caveat, once for both of its rows
    assert md.count(f"PEARL: its KL weight (pearl.kl_weight={PearlConfig().kl_weight} on the toy envs") == 1
    assert suite["coverage"]["envs"]["toy1d"]["methods"]["stable"]["done"] == 2 and "## Coverage of the plan" in md
    pilot = aggregate(results, plan=False)  # a pilot's few runs are no plan's part
    assert "coverage" not in pilot and "Plan:" not in results_markdown(pilot)
    assert suite["stale"] == []
    # a result whose config is no longer its job's (a preset or default changed since) is left out
    path = results / "toy1d" / "pearl" / "seed1.json"
    edited = json.loads(path.read_text())
    edited["config"]["sac"]["gamma"] = 0.5
    path.write_text(json.dumps(edited))
    suite = aggregate(results)
    gamma_now = job_config("toy1d", "pearl", 1, TINY).sac.gamma
    assert suite["stale"] == [{"result": "toy1d/pearl/seed1.json", "differences": {"sac.gamma": [0.5, gamma_now]}}]
    assert suite["envs"]["toy1d"]["methods"]["pearl"]["seeds"] == [0]
    assert "1 stale results are left out" in results_markdown(suite)
    assert aggregate(results, plan=False, drop_stale=False)["envs"]["toy1d"]["methods"]["pearl"]["seeds"] == [0, 1]
    report = (write_env_report(results, "toy1d", tmp_path / "figures") / "report.md").read_text()
    assert "| toy1d | STABLE (equivariant) | 0 |" in report and "| toy1d | PEARL | 1 |" in report
    assert "Trajectories and encodings: STABLE (equivariant), seed 0" in report
    # the curves come from the result files: a deleted run directory loses nothing but the trajectories
    for seed in (0, 1):
        shutil.rmtree(runs / "toy1d" / "stable" / f"seed{seed}")
    report = (write_env_report(results, "toy1d", tmp_path / "figures2") / "report.md").read_text()
    assert "| toy1d | STABLE (equivariant) | 1 |" in report and "Trajectories and encodings: PEARL, seed 0" in report
    assert (tmp_path / "figures2" / "score_vs_epoch.png").stat().st_size > 0
    # redrawn where STABLE's figures are, with its runs gone: STABLE's are kept, not PEARL's drawn over them
    encoding = (tmp_path / "figures" / "encoding.png").read_bytes()
    for _ in range(2):  # the note is not repeated on a second redraw
        report = (write_env_report(results, "toy1d", tmp_path / "figures") / "report.md").read_text()
        assert report.count("kept from an earlier report") == 1 and "PEARL, seed 0," not in report
        assert "Trajectories and encodings: STABLE (equivariant), seed 0" in report
    assert (tmp_path / "figures" / "encoding.png").read_bytes() == encoding
    # an ablation's run on disk ranks below STABLE's kept figures, above PEARL's drawn ones
    run_suite(["toy1d"], ["abl_belief"], [0], **kw)
    report = (write_env_report(results, "toy1d", tmp_path / "figures") / "report.md").read_text()
    assert "Trajectories and encodings: STABLE (equivariant), seed 0" in report and "kept from" in report
    assert (tmp_path / "figures" / "encoding.png").read_bytes() == encoding
    report = (write_env_report(results, "toy1d", tmp_path / "figures2") / "report.md").read_text()
    assert f"Trajectories and encodings: {METHODS['abl_belief'].label}, seed 0, " in report
    assert str(runs) not in report  # a run directory is a path on the machine that ran it
    # figures kept from a run whose result has left the results are not shown as theirs
    (results / "toy1d" / "stable" / "seed0.json").rename(tmp_path / "moved_away.json")
    report = (write_env_report(results, "toy1d", tmp_path / "figures") / "report.md").read_text()
    assert "STABLE (equivariant), seed 0" not in report and "kept from" not in report
    assert f"Trajectories and encodings: {METHODS['abl_belief'].label}, seed 0, " in report
    assert (tmp_path / "figures" / "encoding.png").read_bytes() != encoding


def test_toy1d_multi_tables_task_channels_only_for_a_mixture_belief(tmp_path):
    # the oracle is told the task and PEARL infers one Gaussian: neither has channels to table
    kw = {"results_dir": tmp_path / "results", "runs_dir": tmp_path / "runs", "overrides": TINY}
    run_suite(["toy1d-multi"], ["stable", "oracle", "pearl"], [0], log=lambda _: None, **kw)
    folder = tmp_path / "results" / "toy1d-multi"
    result = {m: json.loads((folder / m / "seed0.json").read_text()) for m in ("stable", "oracle", "pearl")}
    assert set(result["stable"]["channels"]) == {"test", "ood"}
    assert "channels" not in result["oracle"] and "channels" not in result["pearl"]


def test_the_suites_own_results_are_told_from_a_pilots_by_their_folder(tmp_path):
    assert is_suite_results(tmp_path / "main" / "benchmarks" / "results" / "suite")
    assert is_suite_results(tmp_path / "results" / "pilots" / ".." / "suite")
    assert not is_suite_results(tmp_path / "results" / "suite_pilots" / "multi_sac_symlog")
    assert not is_suite_results(tmp_path / "suite")


def test_without_seeds_the_suite_runs_each_envs_planned_seeds(tmp_path, monkeypatch):
    monkeypatch.setitem(PLANNED_SEEDS, "toy1d", 1)
    log = []
    kw = {"results_dir": tmp_path / "results" / "suite", "runs_dir": tmp_path / "runs", "overrides": TINY}
    run_suite(["toy1d"], ["stable"], None, **kw, log=log.append)
    assert [x.split(":")[0] for x in log] == ["run  toy1d/stable/seed0", "done toy1d/stable/seed0"]


def test_relabel_per_batch_is_tabled_beside_stable_with_the_same_scores_but_outside_the_plan(tmp_path):
    results = tmp_path / "results" / "suite"
    kw = {"results_dir": results, "runs_dir": tmp_path / "runs", "overrides": TINY, "log": lambda _: None}
    run_suite(["toy1d"], ["stable", "abl_relabel_batch"], [0], **kw)
    same, batch = (
        json.loads((results / "toy1d" / m / "seed0.json").read_text()) for m in ("stable", "abl_relabel_batch")
    )
    assert batch["test"]["task_scores"] == same["test"]["task_scores"] and batch["ood"] == same["ood"]
    assert "abl_relabel_batch" not in PLANNED_METHODS and "abl_relabel_none" in PLANNED_METHODS
    suite = aggregate(results)
    assert "abl_relabel_batch" not in suite["coverage"]["envs"]["toy1d"]["methods"]
    assert suite["envs"]["toy1d"]["methods"]["abl_relabel_batch"]["same_training_as"] == "stable"
    md = results_markdown(suite)
    assert "ablation: relabel per SAC batch is the same computation as STABLE (equivariant)" in md
    assert md.count("It is outside the plan; its runs on disk are tabled.") == 1  # not said of STABLE


def test_pearl_with_the_reference_kl_weight_is_a_method_outside_the_plan():
    assert "pearl_reference_kl" not in PLANNED_METHODS and "pearl" in PLANNED_METHODS
    assert job_config("toy1d", "pearl_reference_kl", 0, {}).pearl.kl_weight == 0.1  # the reference's
    assert job_config("toy1d", "pearl", 0, {}).pearl.kl_weight == PearlConfig().kl_weight != 0.1
    # the cheetah presets keep the reference's balance at their smaller rewards, and the caveat says so
    for env in ("cheetah-vel", "cheetah-dir"):
        assert job_config(env, "pearl", 0, {}).pearl.kl_weight == 4e-5
    assert "4e-05 in the cheetah presets" in METHODS["pearl"].caveat


def test_adopted_run_is_used_as_is_and_a_different_config_is_refused(tmp_path):
    runs, results = tmp_path / "runs", tmp_path / "results"
    elsewhere = tmp_path / "bench" / "seed0"
    train(job_config("toy1d", "stable", 0, TINY), elsewhere, progress=False)
    adopt_run("toy1d", "stable", 0, elsewhere, runs_dir=runs, overrides=TINY)
    log = []
    run_suite(["toy1d"], ["stable"], [0], results_dir=results, runs_dir=runs, overrides=TINY, log=log.append)
    adopted = runs / "toy1d" / "stable" / "seed0"
    # no epoch was trained again: the metrics are the source run's
    assert (adopted / "metrics.jsonl").read_text() == (elsewhere / "metrics.jsonl").read_text()
    assert (
        json.loads((results / "toy1d" / "stable" / "seed0.json").read_text())["test"]["final"]
        == json.loads((elsewhere / "summary.json").read_text())["test"]["final_score"]
    )
    with pytest.raises(ValueError, match="config differs.*sac.hidden"):
        adopt_run("toy1d", "stable", 1, elsewhere, runs_dir=runs, overrides={**TINY, "sac.hidden": 32})
    with pytest.raises(ValueError, match="config differs.*env.group"):
        adopt_run("toy1d", "tigr", 0, elsewhere, runs_dir=runs, overrides=TINY)


def test_a_result_or_run_made_with_another_config_is_refused(tmp_path):
    results, runs = tmp_path / "results", tmp_path / "runs"
    tiny = {**TINY, "train.epochs": 1}
    kw = {"results_dir": results, "runs_dir": runs, "log": lambda _: None}
    run_suite(["toy1d"], ["stable"], [0], overrides=tiny, **kw)
    log = []
    # thread count does not change results: the result is reused
    run_suite(["toy1d"], ["stable"], [0], overrides={**tiny, "train.threads": 2}, **{**kw, "log": log.append})
    assert log == ["skip toy1d/stable/seed0: result on disk"]
    with pytest.raises(ValueError, match="result .*seed0.json was made with another config.*sac.gamma"):
        run_suite(["toy1d"], ["stable"], [0], overrides={**tiny, "sac.gamma": 0.5}, **kw)
    # a key added to the config after the result was written takes its default: still the same job
    path = results / "toy1d" / "stable" / "seed0.json"
    result = json.loads(path.read_text())
    del result["config"]["sac"]["tau"]
    path.write_text(json.dumps(result))
    log.clear()
    run_suite(["toy1d"], ["stable"], [0], overrides=tiny, **{**kw, "log": log.append})
    assert log == ["skip toy1d/stable/seed0: result on disk"]
    # a killed run (checkpoint, no result) with another config is not resumed either
    train(job_config("toy1d", "stable", 1, tiny), runs / "toy1d" / "stable" / "seed1", progress=False)
    with pytest.raises(ValueError, match="run .*seed1 was made with another config.*sac.hidden"):
        run_suite(["toy1d"], ["stable"], [1], overrides={**tiny, "sac.hidden": 32}, **kw)


def test_a_key_counts_only_for_the_runs_that_read_it():
    """Old results lack train.grid_smoothing (read back as 0.0, CHANGED_DEFAULTS); that makes a
    grid run stale and leaves every other policy input's results valid. PEARL reads none of the
    STABLE encoder's keys but its input scales, and no other method reads PEARL's."""
    old = {**TINY, "train.grid_smoothing": 0.0}
    for method, differs in (("stable", False), ("abl_belief", False), ("abl_grid", True)):
        have, want = job_config("toy1d", method, 0, old), job_config("toy1d", method, 0, TINY)
        assert ("train.grid_smoothing" in config_differences(have, want)) is differs, method
    # PEARL has its own encoder: a change to STABLE's leaves its results valid, its input scales do not
    for key, value, differs in (("encoder.input_layers", 2, False), ("encoder.state_input_scale", 0.5, True)):
        have, want = job_config("toy1d", "pearl", 0, TINY), job_config("toy1d", "pearl", 0, {**TINY, key: value})
        assert (key in config_differences(have, want)) is differs, key
        assert key in config_differences(
            job_config("toy1d", "stable", 0, TINY), job_config("toy1d", "stable", 0, {**TINY, key: value})
        )
    # and no other method reads PEARL's keys: a changed PEARL default leaves their results valid
    for method, differs in (("stable", False), ("oracle", False), ("pearl", True)):
        have, want = (job_config("toy1d", method, 0, {**TINY, "pearl.kl_weight": w}) for w in (0.1, 0.004))
        assert ("pearl.kl_weight" in config_differences(have, want)) is differs, method
    # the latent noise of the policy's z counts only where the policy reads a sampled z
    for method, differs in (
        ("stable", True),
        ("tigr", True),
        ("abl_belief", False),
        ("oracle", False),
        ("pearl", False),
    ):
        have, want = (job_config("toy1d", method, 0, {**TINY, "train.eval_latent_noise": v}) for v in (-1, 0))
        assert ("train.eval_latent_noise" in config_differences(have, want)) is differs, method
    # how a parallel run splits its SAC updates counts only where the ELBO runs in parallel
    for parallel, differs in ((False, False), (True, True)):
        have, want = (
            job_config("toy1d", "stable", 0, {**TINY, "train.parallel_inference": parallel, "train.parallel_share": v})
            for v in (1.0, 0.5)
        )
        assert ("train.parallel_share" in config_differences(have, want)) is differs, parallel
    # a change of the policy input itself is always a difference, with the grid's keys
    differ = config_differences(job_config("toy1d", "stable", 0, old), job_config("toy1d", "abl_grid", 0, TINY))
    assert {"train.policy_input", "train.grid_smoothing"} <= set(differ)


def test_bad_suite_names_fail_before_training(tmp_path):
    with pytest.raises(ValueError, match="method='nope'"):
        run_suite(["toy1d"], ["stable", "nope"], [0], results_dir=tmp_path, runs_dir=tmp_path, overrides=TINY)
    assert not any(tmp_path.iterdir())


def test_stability_leaves_out_seeds_that_never_solved_the_split():
    solved_curve, unsolved_curve = [0.2, 0.9, 0.8, 0.9, 0.9], [0.01, -1.0, -1.1, -1.0, -1.2]
    assert np.isnan(stability(unsolved_curve)["stability"])  # a ratio over a peak of 0.01 means nothing
    assert np.isnan(stability([0.09, 0.05])["stability"]) and stability([0.1, 0.05])["stability"] == 0.5

    def seed(curve, stored):  # ``stored``: what a result written before the rule keeps
        return {"curve": curve, "final": curve[-1], "stability": stored, "task_scores": [curve[-1]] * 3}

    solved = seed(solved_curve, stability(solved_curve)["stability"])
    unsolved = seed(unsolved_curve, -111.0)
    agg = split_aggregate([{"ood": solved}, {"ood": unsolved}], "ood")
    assert agg["stability_median"] == agg["stability_min"] == solved["stability"]
    assert "stability_median" not in split_aggregate([{"ood": unsolved}], "ood")


def test_envs_without_an_oracle_aggregate_their_returns():
    """Scores that are NaN (a MuJoCo task without a cached oracle): the IQM and CI are of the
    per-task returns."""
    nan = float("nan")
    rng = np.random.default_rng(0)

    def seed(level):
        returns = (level + rng.normal(0, 5, size=20)).tolist()
        return {"ood": {"curve": [nan] * 3, "final": nan, "task_scores": [nan] * 20, "task_returns": returns}}

    agg = split_aggregate([seed(-100.0), seed(-120.0)], "ood")
    assert agg["measure"] == "return" and -125 < agg["ci_low"] < agg["iqm"] < agg["ci_high"] < -95
    assert "stability_median" not in agg  # a ratio to the peak means nothing for negative returns
    # a result that kept only the mean return cannot be aggregated this way: no CI, not a fake one
    old = {"ood": {"curve": [nan], "final": nan, "task_scores": [nan] * 20, "task_returns_mean": -100.0}}
    assert "ci_low" not in split_aggregate([old], "ood")
    row = {"label": "STABLE", "seeds": [0, 1], "test": agg, "ood": agg, "env_steps": 52000,
           "wall_clock_s_mean": 200.0, "wall_clock_s_total": 400.0}  # fmt: skip
    # a method's protocol row is a second row of the same runs: they are not counted twice
    methods = {"stable": row, "stable_protocol": dict(row, label="STABLE — own protocol")}
    comparison = {"decided": False, "reason": "no baseline"}
    env = {"methods": methods, "comparison": comparison, "declared_group_order": declared_group_order("cheetah-vel")}
    suite = {"total_wall_clock_s": 60.0, "envs": {"cheetah-vel": env}}
    md = results_markdown(suite)
    assert "2 runs, 0.11 h of wall clock in all" in md
    assert env["declared_group_order"] == 1 and "STABLE here is the TIGR-style agent: the same computation" in md
    assert declared_group_order("toy1d") == 2 and declared_group_order("toy2d-c4") == 4
    assert "test return IQM" in md and f"{agg['iqm']:.1f} [{agg['ci_low']:.1f}, {agg['ci_high']:.1f}]" in md
    assert "cheetah-vel: undiscounted episode returns" in md
    assert "evaluated with actions sampled" not in md and "mix evaluation protocols" not in md
    # an env whose preset samples its evaluation actions says so, and a mix of protocols is named
    env["eval_actions"] = ["sample"]
    assert "cheetah-vel is evaluated with actions sampled from each policy" in results_markdown(suite)
    env["eval_actions"] = ["mean", "sample"]
    assert "cheetah-vel's results mix evaluation protocols (mean, sample actions)" in results_markdown(suite)


def test_planned_methods_covered_only_by_an_older_preset_are_tabled_apart_and_marked(tmp_path):
    """An ablation whose results were archived when its env's preset changed is shown under the
    env, marked with its folder; a method with a current result, or one outside the plan, is not."""
    rng = np.random.default_rng(1)

    def result(env, method, seed, level):
        scores = np.clip(level + rng.normal(0, 0.02, size=6), -1, 1).tolist()
        curve = [0.2, 0.6, level]
        split = {"curve": curve, "final": level, "task_scores": scores}
        return {"env": env, "method": method, "seed": seed, "env_steps": 24000, "eval_env_steps": [8000, 16000, 24000],
                "wall_clock_s": 60.0, "test": dict(split), "ood": dict(split)}  # fmt: skip

    results = tmp_path / "benchmarks" / "results" / "suite"
    archive = tmp_path / "benchmarks" / "archive" / "superseded"
    for seed in (0, 1):
        for where, env, method, level in [
            (results / "toy1d", "toy1d", "stable", 0.95),
            (archive / "toy1d_before" / "toy1d", "toy1d", "stable", 0.5),  # superseded: a current one exists
            (archive / "toy1d_before" / "toy1d", "toy1d", "abl_grid", 0.7),
            (archive / "toy1d_before" / "toy1d", "toy1d", "pearl_reference_kl", 0.4),  # outside the plan
            (archive / "toy2d_before", "toy2d", "abl_grid", 0.7),  # an env with no current result
        ]:
            path = where / method / f"seed{seed}.json"
            path.parent.mkdir(parents=True, exist_ok=True)
            path.write_text(json.dumps(result(env, method, seed, level)))
    suite = aggregate(results, archive_dir=archive)
    assert suite["archive_dir"] == "benchmarks/archive/superseded"  # no machine's folders
    older = suite["envs"]["toy1d"]["older_preset"]
    assert [(r["method"], r["folder"], r["seeds"]) for r in older] == [("abl_grid", "toy1d_before", [0, 1])]
    assert older[0]["test"]["iqm"] == pytest.approx(0.7, abs=0.05)
    assert "toy2d" not in suite["envs"]
    md = results_markdown(suite)
    assert "Made with an older preset of toy1d" in md and "`benchmarks/archive/superseded/<folder>/`" in md
    assert "| ablation: grid policy input | toy1d_before | 2 |" in md
    assert md.count("| ablation: grid policy input |") == 1  # not among the current rows
    # without an archive, no such table
    assert "older preset" not in results_markdown(aggregate(results))


def test_ood_comparison_needs_non_overlapping_intervals():
    row = lambda eq, lo, hi: {"equivariant": eq, "ood": {"ci_low": lo, "ci_high": hi, "iqm": (lo + hi) / 2}}  # noqa: E731
    rows = {"stable": row(True, 0.6, 0.9), "tigr": row(False, -1.0, 0.5), "pearl": row(False, 0.2, 0.65)}
    assert ood_comparison(rows) == {"decided": True, "beaten": ["tigr"], "not_beaten": ["pearl"]}
    # STABLE alone (or with the oracle, which is equivariant): nothing was compared, so no verdict
    alone = ood_comparison({"stable": rows["stable"], "oracle": row(True, 0.9, 1.0)})
    assert alone["decided"] is False and "baseline" in alone["reason"]


def test_readaptation_scores_and_extra_steps_on_a_known_trajectory():
    """Segment 0: goal 2 reached at full speed (score 1, no extra steps); segment 1: goal -1 after
    the change at step 20, the agent waits 5 steps before moving (5 extra steps)."""
    step, H = 0.2, 60
    xs = [min(step * (t + 1), 2.0) for t in range(20)]
    x = xs[-1]
    for t in range(40):
        x = x if t < 5 else max(x - step, -1.0)
        xs.append(x)
    next_obs = torch.tensor(xs, dtype=torch.float32)[None, :, None]
    obs = torch.cat([torch.zeros(1, 1, 1), next_obs[:, :-1]], dim=1)
    task_index = np.array([[0] * 20 + [1] * 40])
    ro = SimpleNamespace(obs=obs, next_obs=next_obs, task_index=task_index)
    sched = TaskSchedule((Task(0, np.array([2.0]), "goal"), Task(0, np.array([-1.0]), "goal")))
    seg0, seg1 = segment_readaptation(ro, [sched], step, tol=0.1)[0]
    assert seg0["score"] == pytest.approx(1.0, abs=1e-5) and seg0["extra_steps"] == 0
    assert seg1["start"] == 20 and seg1["extra_steps"] == 5
    assert 0.0 < seg1["score"] < 1.0
    assert H == next_obs.shape[1]


def test_readaptation_median_counts_a_segment_never_completed_as_late():
    """An agent that completes 2 of 5 segments on time is not as quick as the oracle; 3 of 5
    completed makes the median the third-fastest completion."""
    seg = lambda agent: {"score": 0.0, "steps_to_goal": agent, "oracle_steps_to_goal": 4}  # noqa: E731
    two = [[seg(4)], [seg(4)], [seg(None)], [seg(None)], [seg(None)]]
    (row,) = summarize_readaptation(two)
    assert row["median_extra_steps"] is None and row["reached"] == pytest.approx(0.4)
    assert row["episodes"] == 5
    three = [[seg(4)], [seg(6)], [seg(14)], [seg(None)], [seg(None)]]
    assert summarize_readaptation(three)[0]["median_extra_steps"] == 10.0
    # what a result file keeps is enough to summarise again
    assert summarize_readaptation(compact_records(three)) == summarize_readaptation(three)


def test_nonstationary_results_keep_episodes_and_pool_them_over_seeds(tmp_path):
    results, runs = tmp_path / "results" / "suite", tmp_path / "runs"
    run_suite(["toy1d-nonstationary"], ["stable"], [0, 1], results_dir=results, runs_dir=runs, overrides=TINY)
    r = json.loads((results / "toy1d-nonstationary" / "stable" / "seed0.json").read_text())
    eps = r["readaptation_episodes"]["test"]
    assert len(eps) == TINY["env.num_test_tasks"] and r["readaptation"]["test"] == summarize_readaptation(eps)
    suite = aggregate(results, plan=False)
    pooled = suite["envs"]["toy1d-nonstationary"]["methods"]["stable"]["readaptation_pooled"]["test"]
    assert pooled[0]["episodes"] == 2 * TINY["env.num_test_tasks"]
    md = results_markdown(suite)
    assert "| median extra steps vs straight path | reached goal | segments |" in md
    assert f"| test | 0 | {pooled[0]['score']:.3f} |" in md


def test_ragged_bootstrap_ci_covers_the_iqm_and_narrows_with_more_tasks():
    rng = np.random.default_rng(0)
    few = [rng.normal(0.5, 0.3, n) for n in (2, 5, 3)]
    many = [rng.normal(0.5, 0.3, n) for n in (40, 50, 30)]
    lo_f, hi_f = stratified_bootstrap_ci_ragged(few)
    lo_m, hi_m = stratified_bootstrap_ci_ragged(many)
    assert lo_f <= iqm(np.concatenate(few)) <= hi_f and lo_m <= iqm(np.concatenate(many)) <= hi_m
    assert hi_m - lo_m < hi_f - lo_f
    assert stratified_bootstrap_ci_ragged([np.ones(3), np.ones(1)]) == (1.0, 1.0)
    with pytest.raises(ValueError, match="at least one task"):
        stratified_bootstrap_ci_ragged([np.ones(2), []])


def test_family_aggregate_splits_scores_by_each_seeds_families():
    def result(scores, fams):
        return {"test": {"task_scores": scores, "task_families": fams}}

    results = [result([1.0, 0.0, 1.0], ["goal", "velocity", "goal"]), result([0.2, 1.0], ["velocity", "goal"])]
    fam = family_aggregate(results, "test")
    assert list(fam) == ["goal", "velocity"]
    assert fam["goal"]["iqm"] == 1.0 and fam["goal"]["tasks"] == 3
    assert fam["velocity"]["tasks"] == 2 and fam["velocity"]["min"] == 0.0
    # the per-family table of RESULTS.md: one line per method and family, lowest task score kept
    row = {"label": "STABLE", "equivariant": True, "seeds": [0, 1], "test": {}, "ood": {}, "env_steps": 10}
    row |= {"families": {"test": fam, "ood": fam}, "wall_clock_s_total": 2.0, "wall_clock_s_mean": 1.0}
    block = {"methods": {"stable": row}, "comparison": {"decided": False, "reason": "-"}, "declared_group_order": 2}
    md = results_markdown({"total_wall_clock_s": 2.0, "envs": {"toy1d-multi": block}})
    assert "| STABLE | goal | 1.000 [1.000, 1.000] | 1.000 [1.000, 1.000] | 3 (1.0) | 3 (1.0) |" in md
    assert f"| STABLE | velocity | {fam['velocity']['iqm']:.3f} [" in md and "| 2 (0.0) | 2 (0.0) |" in md
    # one result without families (written before they were kept): no family table at all
    assert family_aggregate([*results, {"test": {"task_scores": [0.5]}}], "test") == {}
    block["methods"]["stable"] = {**row, "families": {"test": {}, "ood": {}}}
    assert "Per task family" in md and "Per task family" not in results_markdown(
        {"total_wall_clock_s": 2.0, "envs": {"toy1d": block}}
    )
    # a schedule of tasks (non-stationary) has no single family
    sched = TaskSchedule((Task(0, np.array([2.0]), "goal"), Task(1, np.array([0.5]), "velocity")))
    assert task_families([sched]) is None
    assert task_families([Task(1, np.array([0.5]), "velocity")]) == ["velocity"]


def test_channel_probabilities_measure_separation():
    probs = np.zeros((4, 3, 4))  # 2 channels x 2 clusters
    probs[:2, :, 0] = 1.0  # goal family -> channel 0
    probs[2:, :, 3] = 1.0  # velocity family -> channel 1
    table, sep = channel_probabilities(probs, np.array([0, 0, 1, 1]), 2)
    assert table == {0: [1.0, 0.0], 1: [0.0, 1.0]} and sep == 1.0
    _, mixed = channel_probabilities(np.full((4, 3, 4), 0.25), np.array([0, 0, 1, 1]), 2)
    assert mixed == 0.5


@pytest.mark.parametrize("method", sorted(METHODS))
def test_every_method_builds_on_toy1d(method):
    cfg = job_config("toy1d", method, 0, TINY)
    assert cfg.train.seed == 0
    if cfg.train.algorithm == "stable":
        StableExperiment(cfg)


def test_plain_policy_ablation_keeps_the_encoder_equivariant_and_the_policy_plain():
    agent = StableExperiment(job_config("toy1d", "abl_plain_policy", 0, TINY)).agent.double()
    sp = agent.spaces
    seq = torch.randn(3, 5, sp.transition.dim, dtype=torch.float64)
    means = lambda s: agent.encoder(s).means.flatten(1)  # noqa: E731
    orbit_means = sp.orbit_latent.copies(sp.num_channels * sp.num_orbits)
    assert equivariance_error(means, [sp.transition], [orbit_means], [seq]) < 1e-10
    state_enc = direct_sum(sp.state, agent.task_rep.rep)
    x = torch.randn(16, state_enc.dim, dtype=torch.float64)
    d = sp.state.dim
    policy_mean = lambda x: agent.policy.distribution(x[:, :d], x[:, d:])[0]  # noqa: E731
    assert equivariance_error(policy_mean, [state_enc], [sp.action], [x]) > 1e-3


def test_coverage_counts_missing_seeds_and_estimates_their_cost_from_measured_times(monkeypatch):
    # a fixed plan, so that the arithmetic below does not follow the suite's current one
    plan = {"toy1d": 5, "toy2d": 5, "toy1d-multi": 5, "toy1d-nonstationary": 5, "cheetah-vel": 2}
    monkeypatch.setattr(coverage_module, "PLANNED_SEEDS", plan)
    walls = {
        "toy1d": {"stable": [100.0, 110.0], "abl_relabel_batch": [525.0]},  # 5x STABLE's 105
        "toy2d": {"stable": [200.0] * 5, "tigr": [150.0] * 5},
        "toy1d-multi": {"tigr": [80.0, 120.0]},
    }
    cov = coverage(walls, ["stable", "tigr", "abl_relabel_batch"])
    toy1d, toy2d, multi = (cov["envs"][e]["methods"] for e in ("toy1d", "toy2d", "toy1d-multi"))
    assert cov["envs"]["toy1d"]["planned"] == 5
    assert toy1d["stable"] == {"done": 2, "missing": 3, "per_seed_s": 105.0, "estimate": "measured"}
    assert toy2d["abl_relabel_batch"]["per_seed_s"] == pytest.approx(1000.0)  # its ratio on toy1d
    assert toy1d["tigr"]["per_seed_s"] == pytest.approx(105 * 0.75)  # ratio 150/200 measured on toy2d
    assert multi["stable"]["estimate"] == "median of the env's methods" and multi["stable"]["per_seed_s"] == 100.0
    assert toy2d["stable"]["missing"] == toy2d["tigr"]["missing"] == 0
    nonstationary = cov["envs"]["toy1d-nonstationary"]["methods"]
    assert all("per_seed_s" not in c for c in nonstationary.values())  # nothing ran there: unknown
    assert cov["envs"]["cheetah-vel"]["planned"] == 2
    assert cov["missing_unknown_cost"] == 15 + 3 * 2
    # toy1d: 3 stable, 5 tigr, 4 relabel; toy2d: 5 relabel; toy1d-multi: 5 stable, 3 tigr, 5 relabel
    expected = 3 * 105 + 5 * 78.75 + 4 * 525 + 5 * 1000 + (5 + 3 + 5) * 100
    assert cov["missing_s"] == pytest.approx(expected)
    assert cov["missing_runs"] == 12 + 5 + 13 + 15 + 6
    assert cov["envs"]["toy1d"]["missing_runs"] == 12 and cov["envs"]["toy1d"]["missing_s"] == pytest.approx(2808.75)
    md = results_markdown({"total_wall_clock_s": 1.0, "envs": {}, "coverage": cov})
    assert "| toy1d | 2/5 | 0/5 | 1/5 | 12 | " in md and "| cheetah-vel | 0/2 | 0/2 | 0/2 | 6 | 0.0 h + unknown |" in md
    assert f"{cov['missing_s'] / 3600:.1f} h of one core" in md
    # a complete plan says so, with no cost of nothing left to run
    full = {e: {m: [100.0] * cov["envs"][e]["planned"] for m in ("stable", "tigr")} for e in cov["envs"]}
    done = results_markdown({"total_wall_clock_s": 1.0, "envs": {}, "coverage": coverage(full, ["stable", "tigr"])})
    assert "Plan: all " in done and "would take" not in done


def test_committed_suite_results_are_what_todays_configs_would_run():
    """A changed default or preset must move the results it invalidates out of
    benchmarks/results/suite (test_suite_runs_skips_done_jobs_... shows that such a result is
    caught)."""
    root = Path(__file__).parents[1] / "benchmarks" / "results" / "suite"
    paths = sorted(root.glob("*/*/seed*.json"))
    assert len(paths) > 100
    stale = {str(p.relative_to(root)): result_staleness(json.loads(p.read_text())) for p in paths}
    assert {k: v for k, v in stale.items() if v} == {}
