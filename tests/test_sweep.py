"""Sweeps: space validation, resuming after a kill, parallel workers on PostgreSQL, Ray."""

from __future__ import annotations

import json
import os
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import pytest
import yaml

from stable_metarl.cli import main
from stable_metarl.config import ConfigError, apply_overrides, load_preset
from stable_metarl.sweep.space import load_space
from tiny_config import tiny_overrides

optuna = pytest.importorskip("optuna")

#: a per-trial budget of a few seconds
TINY = tiny_overrides(**{"train.epochs": 3, "train.policy_steps": 8, "train.recon_steps": 2})
SPACE = {
    "sac.hidden": {"type": "categorical", "choices": [16, 32]},
    "encoder.lr": {"type": "logfloat", "low": "1e-4", "high": 1.0e-3},
    "train.eval_interval": {"type": "int", "low": 1, "high": 2},
}


def write_space(tmp_path: Path, space: dict) -> Path:
    path = tmp_path / "space.yaml"
    path.write_text(yaml.safe_dump(space))
    return path


def sweep_cmd(space: Path, sweep_dir: Path, trials: int, *options: str, overrides: tuple = ()) -> list[str]:
    return [
        "sweep", "--space", str(space), "--sweep-dir", str(sweep_dir), "--trials", str(trials),
        "--seeds", "1", "--sampler", "random", "--pruner", "none", *options, *TINY, *overrides,
    ]  # fmt: skip


def trials_of(sweep_dir: Path) -> list[dict]:
    return json.loads((sweep_dir / "sweep.json").read_text())["trials"]


@pytest.mark.parametrize(
    "space, message",
    [
        ({"sac.hiden": {"type": "categorical", "choices": [1, 2]}}, "unknown config key 'sac.hiden'"),
        ({"encoder.lr": {"type": "float", "low": 0.01, "high": 0.001}}, "empty range"),
        ({"encoder.lr": {"type": "float", "low": "small", "high": 0.001}}, "encoder.lr.low='small': expected a number"),
        ({"sac.hidden": {"type": "int", "low": 1.5, "high": 4}}, "expected an integer"),
        ({"sac.hidden": {"type": "categorical", "choices": []}}, "non-empty list"),
        ({"sac.hidden": {"type": "categorical", "choices": [64, "wide"]}}, "sac.hidden='wide': expected an integer"),
        ({"env.group": {"type": "categorical", "choices": ["declared", "mirror"]}}, "expected one of"),
        ({"encoder.lr": {"type": "normal", "low": 0, "high": 1}}, "encoder.lr.type='normal'"),
    ],
)
def test_bad_search_space_is_rejected_before_any_trial(tmp_path, capsys, space, message):
    path = write_space(tmp_path, space)
    with pytest.raises(ConfigError, match=message.replace("(", r"\(").replace(")", r"\)")):
        load_space(path, load_preset("toy1d"))
    sweep_dir = tmp_path / "sweep"
    assert main(sweep_cmd(path, sweep_dir, 2)) == 2
    assert message.split("'")[0].split("=")[0] in capsys.readouterr().err
    assert not sweep_dir.exists()  # nothing ran, nothing written


def test_shipped_report_space_is_valid():
    from stable_metarl.sweep.space import resolve_space_path

    params = load_space(resolve_space_path("toy1d_report"), load_preset("toy1d"))
    assert [p.key for p in params] == [
        "sac.hidden", "encoder.lr", "sac.target_entropy_factor", "train.eval_interval", "encoder.prior_sigma",
    ]  # fmt: skip
    assert all(len(p.grid_values()) == 3 for p in params)


def test_shipped_pearl_kl_space_grids_the_default_and_the_reference_kl_weight():
    from stable_metarl.sweep.space import resolve_space_path

    cfg = apply_overrides(load_preset("toy1d"), {"train.algorithm": "pearl"})
    (param,) = load_space(resolve_space_path("pearl_kl"), cfg)
    assert param.key == "pearl.kl_weight"
    assert {cfg.pearl.kl_weight, 0.1} <= set(param.grid_values())


def test_sweep_writes_best_preset_that_train_accepts(tmp_path):
    sweep_dir = tmp_path / "sweep"
    assert main(sweep_cmd(write_space(tmp_path, SPACE), sweep_dir, 2)) == 0
    rows = trials_of(sweep_dir)
    assert [r["state"] for r in rows] == ["COMPLETE", "COMPLETE"]
    summary = json.loads((sweep_dir / "sweep.json").read_text())
    best = max(rows, key=lambda r: r["objective"])
    assert summary["best"]["number"] == best["number"]
    cfg = load_preset(str(sweep_dir / "best_preset.yaml"))
    assert cfg.sac.hidden == best["params"]["sac.hidden"]
    assert cfg.encoder.lr == pytest.approx(best["params"]["encoder.lr"])
    for r in rows:  # one run directory per trial and seed, each a complete train run
        run = Path(r["trial_dir"]) / "seed_0"
        assert json.loads((run / "summary.json").read_text())["epochs"] == 3
    assert "| trial | state | objective |" in (sweep_dir / "trials.md").read_text()
    # the report command plots a sweep next to the runs of its best trial
    best_run = Path(best["trial_dir"]) / "seed_0"
    assert main(["report", str(sweep_dir), str(best_run), "--out", str(tmp_path / "report")]) == 0
    md = (tmp_path / "report" / "report.md").read_text()
    assert f"Best: trial {best['number']}" in md and "(sweep_sweep.png)" in md and "(score_vs_epoch.png)" in md
    png = tmp_path / "report" / "sweep_sweep.png"
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and png.stat().st_size > 5000


def test_first_trial_is_the_base_config_when_it_lies_in_the_space(tmp_path):
    from stable_metarl.config import apply_overrides, parse_overrides
    from stable_metarl.sweep.space import base_values

    base_in_space = ("sac.hidden=32", "encoder.lr=5e-4")
    sweep_dir = tmp_path / "sweep"
    assert main(sweep_cmd(write_space(tmp_path, SPACE), sweep_dir, 2, overrides=base_in_space)) == 0
    rows = trials_of(sweep_dir)
    assert rows[0]["baseline"] and rows[0]["params"] == {
        "sac.hidden": 32, "encoder.lr": 5e-4, "train.eval_interval": 1,
    }  # fmt: skip
    assert not rows[1]["baseline"]
    summary = json.loads((sweep_dir / "sweep.json").read_text())
    assert summary["baseline"] == {"number": 0, "objective": rows[0]["objective"]}
    assert "(base config)" in (sweep_dir / "trials.md").read_text()
    # --no-baseline, or a base value outside the space (sac.hidden 128 against choices 16, 32): no base trial
    off = tmp_path / "off"
    assert main(sweep_cmd(write_space(tmp_path, SPACE), off, 1, "--no-baseline", overrides=base_in_space)) == 0
    assert not trials_of(off)[0]["baseline"]
    base = apply_overrides(load_preset("toy1d"), parse_overrides(TINY)).validate()
    assert base_values(load_space(write_space(tmp_path, SPACE), base), base) is None


@pytest.mark.parametrize("sampler", ["random", "tpe"])
def test_parallel_workers_do_not_draw_the_same_trials(tmp_path, sampler):
    from stable_metarl.config import apply_overrides, parse_overrides
    from stable_metarl.sweep.space import suggest
    from stable_metarl.sweep.study import SweepSpec, open_study

    base = apply_overrides(load_preset("toy1d"), parse_overrides(TINY)).validate()
    params = load_space(write_space(tmp_path, SPACE), base)
    spec = SweepSpec(base, params, tmp_path / "sweep", sampler=sampler, baseline=False)
    # both workers open the study before either has a trial: the situation of `--workers 2`
    studies = [open_study(spec, worker=k) for k in (0, 1)]
    drawn = [[suggest(study.ask(), params) for _ in range(3)] for study in studies]
    assert all(a != b for a, b in zip(*drawn, strict=True))


def test_wilcoxon_pruner_stops_a_consistently_worse_trial(tmp_path):
    from stable_metarl.config import apply_overrides, parse_overrides
    from stable_metarl.sweep.study import SweepSpec, make_pruner

    base = apply_overrides(load_preset("toy1d"), parse_overrides(["train.epochs=20", "train.eval_interval=1"]))
    spec = SweepSpec(base, [], tmp_path, pruner="wilcoxon")
    study = optuna.create_study(direction="maximize", pruner=make_pruner(spec))
    rng = np.random.default_rng(0)
    best = study.ask()
    for epoch in range(1, 21):
        best.report(0.8 + 0.05 * rng.standard_normal(), epoch)
    study.tell(best, 0.8)

    def pruned_after(offset: float) -> int | None:
        trial = study.ask()
        for epoch in range(1, 21):
            trial.report(0.8 + offset + 0.05 * rng.standard_normal(), epoch)
            if trial.should_prune():
                study.tell(trial, state=optuna.trial.TrialState.PRUNED)
                return epoch
        study.tell(trial, 0.8 + offset)
        return None

    epoch = pruned_after(-0.5)
    assert epoch == 12  # worse throughout: pruned at its first judged evaluation (60 % of the epochs)
    assert pruned_after(0.0) is None  # as good as the best: runs to the end


def test_diverging_trial_is_failed_not_fatal(tmp_path, monkeypatch):
    from stable_metarl.algorithms import stable
    from stable_metarl.sweep.study import SweepSpec, run_sweep

    calls = {"n": 0}
    real = stable.StableExperiment.run_epoch

    def flaky(self):
        calls["n"] += 1
        if calls["n"] == 2:  # the first trial's second epoch
            from stable_metarl.sac.trainer import NonFiniteLossError

            raise NonFiniteLossError("sac/critic_loss", float("nan"))
        return real(self)

    monkeypatch.setattr(stable.StableExperiment, "run_epoch", flaky)
    from stable_metarl.config import apply_overrides, parse_overrides

    base = apply_overrides(load_preset("toy1d"), parse_overrides(TINY)).validate()
    spec = SweepSpec(base, load_space(write_space(tmp_path, SPACE), base), tmp_path / "sweep", sampler="random",
                     trials=2, seeds=[0], pruner="none")  # fmt: skip
    summary = run_sweep(spec)
    states = [r["state"] for r in summary["trials"]]
    assert states == ["FAIL", "COMPLETE"]  # a diverged trial is a result: it counts toward --trials
    assert "'sac/critic_loss' is not finite (nan) in epoch 2" in summary["trials"][0]["diverged"]


def _run_cli(args: list[str]) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, "-m", "stable_metarl.cli", *args], start_new_session=True)


def test_killed_sweep_resumes_without_losing_or_repeating_trials(tmp_path):
    space = write_space(tmp_path, SPACE)
    sweep_dir = tmp_path / "sweep"
    args = sweep_cmd(space, sweep_dir, 3, overrides=("train.epochs=8",))
    proc = _run_cli(args)
    mid = sweep_dir / "trials" / "trial_0001" / "seed_0" / "checkpoints" / "last.pt"
    deadline = time.time() + 240
    while not mid.exists() and time.time() < deadline and proc.poll() is None:
        time.sleep(0.05)
    assert mid.exists(), "the second trial never started"
    os.killpg(proc.pid, signal.SIGKILL)  # mid-trial: trial 0 done, trial 1 has a checkpoint
    proc.wait()
    first = sweep_dir / "trials" / "trial_0000" / "seed_0" / "metrics.jsonl"
    before = first.read_bytes()
    mtime = first.stat().st_mtime_ns
    assert subprocess.run([sys.executable, "-m", "stable_metarl.cli", *args], timeout=600).returncode == 0
    rows = trials_of(sweep_dir)
    states = [(r["number"], r["state"], r["interrupted"], r["retry_of"]) for r in rows]
    assert states == [(0, "COMPLETE", False, None), (1, "FAIL", True, None), (2, "COMPLETE", False, 1),
                      (3, "COMPLETE", False, None)]  # fmt: skip
    assert rows[2]["params"] == rows[1]["params"]  # the interrupted trial is retried as it was
    assert rows[2]["trial_dir"] == rows[1]["trial_dir"]  # ... in its own directory, resuming its seeds
    assert first.read_bytes() == before and first.stat().st_mtime_ns == mtime  # trial 0 not rerun
    resumed = [json.loads(line) for line in (Path(rows[2]["trial_dir"]) / "seed_0" / "metrics.jsonl").open()]
    assert [m["epoch"] for m in resumed] == list(range(1, 9))


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.fixture
def postgres_url():
    """A real PostgreSQL server in a temporary directory, for the length of the test."""
    found = sorted(Path("/usr/lib/postgresql").glob("*/bin/initdb")) or [shutil.which("initdb")]
    initdb = found[-1]
    if initdb is None:
        pytest.fail("PostgreSQL is not installed: run `make postgres` (the project's make target installs it)")
    bindir = Path(initdb).parent
    # not under pytest's tmp_path: that is private to root, and the server must run as postgres
    data = Path(tempfile.mkdtemp(prefix="stable-metarl-pg-")) / "data"
    port = _free_port()
    as_user = ["runuser", "-u", "postgres", "--"] if os.geteuid() == 0 else []  # postgres refuses root
    if as_user:
        shutil.chown(data.parent, "postgres")
    subprocess.run([*as_user, str(bindir / "initdb"), "-D", str(data), "-A", "trust", "-U", "sweeper"],
                   check=True, capture_output=True)  # fmt: skip
    subprocess.run([*as_user, str(bindir / "pg_ctl"), "-D", str(data), "-w", "-l", str(data.parent / "log"),
                    "-o", f"-p {port} -k {data.parent} -c listen_addresses=127.0.0.1", "start"],
                   check=True, capture_output=True)  # fmt: skip
    try:
        import psycopg

        with psycopg.connect(f"host=127.0.0.1 port={port} user=sweeper dbname=postgres", autocommit=True) as conn:
            conn.execute("CREATE DATABASE sweeps")
        yield f"postgresql+psycopg://sweeper@127.0.0.1:{port}/sweeps"
    finally:
        subprocess.run([*as_user, str(bindir / "pg_ctl"), "-D", str(data), "-m", "immediate", "stop"],
                       capture_output=True)  # fmt: skip
        shutil.rmtree(data.parent, ignore_errors=True)


def test_two_workers_share_a_postgresql_study(tmp_path, postgres_url):
    sweep_dir = tmp_path / "sweep"
    args = sweep_cmd(write_space(tmp_path, SPACE), sweep_dir, 4, "--storage", postgres_url, "--workers", "2")
    assert main(args) == 0
    rows = trials_of(sweep_dir)
    assert [r["state"] for r in rows] == ["COMPLETE"] * 4
    study = optuna.load_study(study_name="sweep", storage=postgres_url)
    pids = {t.user_attrs["pid"] for t in study.trials}
    assert len(pids) == 2, "both workers ran trials"
    assert len({r["trial_dir"] for r in rows}) == 4


def test_ray_backend_on_a_local_two_cpu_ray(tmp_path):
    pytest.importorskip("ray.tune")
    sweep_dir = tmp_path / "sweep"
    args = sweep_cmd(write_space(tmp_path, SPACE), sweep_dir, 2, "--backend", "ray", "--workers", "2")
    code = subprocess.run([sys.executable, "-m", "stable_metarl.cli", *args], timeout=600).returncode
    assert code == 0
    summary = json.loads((sweep_dir / "sweep.json").read_text())
    assert summary["backend"] == "ray" and len(summary["trials"]) == 2
    assert all(r["error"] is None for r in summary["trials"])
    # every trial either finished with its objective or was stopped by ASHA after reporting a score
    assert all((r["objective"] is not None) != r["stopped_early"] for r in summary["trials"])
    assert all(r["last_score"] is not None for r in summary["trials"])
    assert summary["best"]["objective"] is not None
    for r in summary["trials"]:  # one run directory per trial; a finished one has its summary
        run = sweep_dir / "trials" / r["trial_id"] / "seed_0"
        assert (run / "metrics.jsonl").exists() and (run / "checkpoints" / "last.pt").exists()
        assert (run / "summary.json").exists() == (r["objective"] is not None)


def test_grid_sampler_visits_every_point_once(tmp_path):
    space = write_space(tmp_path, {"sac.hidden": {"type": "categorical", "choices": [16, 32]},
                                   "train.eval_interval": {"type": "int", "low": 1, "high": 2}})  # fmt: skip
    sweep_dir = tmp_path / "sweep"
    args = sweep_cmd(space, sweep_dir, 10, overrides=("train.epochs=2",))
    args[args.index("random")] = "grid"
    assert main(args) == 0
    rows = trials_of(sweep_dir)
    points = sorted((r["params"]["sac.hidden"], r["params"]["train.eval_interval"]) for r in rows)
    assert points == [(16, 1), (16, 2), (32, 1), (32, 2)]  # the grid, not --trials, bounds the sweep
    assert main(args) == 0 and len(trials_of(sweep_dir)) == 4  # rerunning adds nothing


def test_a_trial_seed_killed_before_its_first_checkpoint_starts_over(tmp_path):
    from stable_metarl.sweep.trial import run_trial
    from tiny_config import tiny_config

    seed_dir = tmp_path / "trial" / "seed_0"
    seed_dir.mkdir(parents=True)
    (seed_dir / "config.yaml").write_text("env: {name: toy1d}\n")  # what a kill in epoch 1 leaves
    (seed_dir / "metrics.jsonl").write_text("")
    result = run_trial(tiny_config(**{"train.epochs": 2}), {}, [0], tmp_path / "trial")
    assert result is not None and len((seed_dir / "metrics.jsonl").read_text().splitlines()) == 2
