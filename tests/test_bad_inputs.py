"""Every bad input is refused before anything is built or written: exit code 2 (CLI) or a
ValueError/TypeError (API), with one line that names the key or file and no traceback."""

import os
import signal
import subprocess
import sys
import time

import numpy as np
import pytest
import torch

from stable_metarl.algorithms.checkpoint import load_checkpoint
from stable_metarl.algorithms.run_dir import RunDirError, RunLock
from stable_metarl.algorithms.runner import train
from stable_metarl.cli import main
from stable_metarl.config import ExperimentConfig, apply_overrides, load_preset
from stable_metarl.envs import BatchedToyEnv, Toy1D, make_env
from stable_metarl.nn import EquivariantLinear, EquivariantMLP
from stable_metarl.symmetry import Representation, cyclic
from stable_metarl.symmetry.group import FiniteGroup
from stable_metarl.utils.io import read_metrics
from tiny_config import tiny_config, tiny_overrides

# ---------------------------------------------------------------- config overrides on `train`
#: (override(s), a fragment the one-line message must contain)
BAD_OVERRIDES = [
    (["sac.hiddn=3"], "sac.hiddn"),
    (["sac.hidden=wide"], "sac.hidden='wide'"),
    (["sac.hidden=1e12"], "sac.hidden="),
    (["sac.hidden=0"], "sac.hidden=0"),
    (["sac.hidden=-1"], "sac.hidden=-1"),
    (["sac.hidden=[1,2]"], "sac.hidden"),
    (["sac.gamma=2"], "sac.gamma=2"),
    (["sac.gamma=1"], "sac.gamma=1"),
    (["sac.tau=0"], "sac.tau=0"),
    (["sac.lr=0"], "sac.lr=0"),
    (["sac.lr=nan"], "sac.lr=nan"),
    (["sac.lr=.inf"], "sac.lr=inf"),
    (["encoder.state_loss_weight=-0.5"], "encoder.state_loss_weight=-0.5"),
    (["encoder.lr_decay=0"], "encoder.lr_decay=0"),
    (["encoder.lr_decay=1.5"], "encoder.lr_decay=1.5"),
    (["sac.batch_size=0"], "sac.batch_size=0"),
    (["sac.target_entropy_factor=1e9"], "sac.target_entropy_factor"),
    (["encoder.lr=-1"], "encoder.lr=-1"),
    (["encoder.window=0"], "encoder.window=0"),
    (["encoder.num_clusters=0"], "encoder.num_clusters=0"),
    (["encoder.num_clusters=3"], "encoder.num_clusters=3"),
    (["encoder.latent_dim=2"], "encoder.latent_dim=2"),
    (["encoder.decode=future"], "encoder.decode='future'"),
    (["train.checkpoint_interval=0"], "train.checkpoint_interval=0"),
    (["train.checkpoint_interval=-2"], "train.checkpoint_interval=-2"),
    (["train.threads=-1"], "train.threads=-1"),
    (["train.seed=-1"], "train.seed=-1"),
    (["train.policy_steps=-5"], "train.policy_steps=-5"),
    (["train.recon_steps=-1"], "train.recon_steps=-1"),
    (["train.initial_epochs=-1"], "train.initial_epochs=-1"),
    (["train.buffer_episodes=5"], "train.buffer_episodes=5"),
    (["train.epochs=0"], "train.epochs=0"),
    (["train.epochs=1.5"], "train.epochs=1.5"),
    (["train.epochs=true"], "train.epochs=True"),
    (["train.eval_interval=0"], "train.eval_interval=0"),
    (["train.grid_smoothing=-1"], "train.grid_smoothing"),
    (["train.latent_noise=-0.5"], "train.latent_noise"),
    (["train.component_temperature=0"], "train.component_temperature"),
    (["train.oracle_scale=0"], "train.oracle_scale=0"),
    (["train.relabel=sometimes"], "train.relabel='sometimes'"),
    (["train.eval_actions=greedy"], "train.eval_actions='greedy'"),
    (["train.policy_input=belief"], "train.symmetry_breaking"),
    (["train.algorithm=ppo"], "train.algorithm='ppo'"),
    (["train.parallel_inference=true", "train.algorithm=pearl"], "train.parallel_inference=True"),
    (["train.parallel_inference=maybe"], "train.parallel_inference"),
    (["train.parallel_share=1.5"], "train.parallel_share=1.5"),
    (["train.device=tpu"], "train.device"),
    (["env.group=none"], "env.group='none'"),
    (["env.name=Toy1D"], "did you mean 'toy1d'"),
    (["env.name=toy3d"], "env.name='toy3d'"),
    (["env.name=42"], "env.name=42"),
    (["env.num_test_tasks=0"], "env.num_test_tasks=0"),
    (["env.horizon=-3"], "env.horizon=-3"),
    (["pearl.posterior_fraction=2"], "pearl.posterior_fraction=2"),
    (["pearl.meta_batch=0"], "pearl.meta_batch=0"),
    (["env.name=cheetah-vel", "train.start_range=1", "env.group=trivial", "encoder.num_clusters=2"], "start_range"),
    (["env.name=toy1d-nonstationary", "encoder.decode=trajectory"], "encoder.decode='trajectory'"),
    (["env.name=toy1d-multi", "train.policy_input=oracle", "train.symmetry_breaking=none"], "encoder.num_channels"),
    (["sac.critic_channel_power=-1"], "sac.critic_channel_power=-1"),
    (
        ["sac.critic_per_channel=true", "train.policy_input=belief", "train.symmetry_breaking=stochastic_first_action"],
        "sac.critic_per_channel=True",
    ),
    (
        ["sac.critic_channel_power=2", "train.policy_input=grid", "train.symmetry_breaking=stochastic_first_action"],
        "sac.critic_channel_power=2.0",
    ),
    (["sac.hidden"], "sac.hidden"),
    (["=3"], "unknown config key ''"),
    (["foo=1"], "unknown config key 'foo'"),
    (["a.b.c=1"], "unknown config key 'a.b.c'"),
    (["sac.hidden=[1"], "sac.hidden=[1"),
]


def run_cli(argv: list[str]) -> int:
    """main()'s exit code; argparse's usage errors exit through SystemExit."""
    try:
        return main(argv)
    except SystemExit as exit_:
        return exit_.code


def one_line_error(capsys) -> str:
    err = capsys.readouterr().err
    assert "Traceback" not in err
    lines = [line for line in err.splitlines() if line.strip()]
    assert len(lines) == 1, err
    return lines[0]


@pytest.mark.parametrize("overrides, fragment", BAD_OVERRIDES, ids=[" ".join(o) for o, _ in BAD_OVERRIDES])
def test_bad_override_is_refused_in_one_line(tmp_path, capsys, overrides, fragment):
    run_dir = tmp_path / "run"
    assert run_cli(["train", "--run-dir", str(run_dir), "--quiet", *overrides]) == 2
    assert fragment in one_line_error(capsys)
    assert not (run_dir / "config.yaml").exists()  # nothing written


# ---------------------------------------------------------------- files, run directories, resume
@pytest.fixture(scope="module")
def finished_run(tmp_path_factory):
    run = tmp_path_factory.mktemp("finished") / "run"
    train(tiny_config(**{"train.epochs": 2}), run, progress=False)
    return run


def copy_run(src, dst):
    subprocess.run(["cp", "-r", str(src), str(dst)], check=True)
    return dst


def damaged(tmp_path, finished_run, what: str):
    run = copy_run(finished_run, tmp_path / "run")
    ckpt = run / "checkpoints" / "last.pt"
    if what == "truncated checkpoint":
        ckpt.write_bytes(ckpt.read_bytes()[:1000])
    elif what == "empty checkpoint":
        ckpt.write_bytes(b"")
    elif what == "random checkpoint":
        ckpt.write_bytes(np.random.default_rng(0).bytes(5000))
    elif what == "malformed config":
        (run / "config.yaml").write_text("env: {name: toy1d\nsac: [")
    elif what == "config not a mapping":
        (run / "config.yaml").write_text("- 1\n- 2\n")
    elif what == "corrupt metrics line":
        lines = (run / "metrics.jsonl").read_text().splitlines()
        (run / "metrics.jsonl").write_text("\n".join(["{not json", *lines]) + "\n")
    return run


FILE_CASES = [
    ("eval", "truncated checkpoint", "unreadable"),
    ("eval", "empty checkpoint", "unreadable"),
    ("eval", "random checkpoint", "unreadable"),
    ("eval", "malformed config", "line"),
    ("eval", "config not a mapping", "expected a mapping"),
    ("resume", "truncated checkpoint", "last.pt"),
    ("resume", "random checkpoint", "last.pt"),
    ("resume", "malformed config", "config.yaml"),
    ("resume", "corrupt metrics line", "metrics.jsonl, line 1"),
]


@pytest.mark.parametrize("command, what, fragment", FILE_CASES, ids=[f"{c}: {w}" for c, w, _ in FILE_CASES])
def test_corrupt_run_files_are_named_in_one_line(tmp_path, capsys, finished_run, command, what, fragment):
    run = damaged(tmp_path, finished_run, what)
    argv = ["eval", str(run)] if command == "eval" else ["train", "--run-dir", str(run), "--resume", "--quiet"]
    assert run_cli(argv) == 2
    line = one_line_error(capsys)
    assert fragment in line and str(run) in line


def write(path, text):
    path.write_text(text)
    return str(path)


def cli_cases(tmp_path, finished_run):
    """(argv, fragment) for mistakes with files, run directories and the sweep's inputs."""
    a_file = write(tmp_path / "a_file", "x")
    empty_dir = tmp_path / "empty"
    empty_dir.mkdir()
    bad_yaml = write(tmp_path / "bad.yaml", "sac:\n  hidden: [1,\n")
    list_yaml = write(tmp_path / "list.yaml", "- 1\n")
    unknown_key = write(tmp_path / "unknown.yaml", "sac:\n  widht: 3\n")
    binary = tmp_path / "binary.yaml"
    binary.write_bytes(b"\xff\xfe\x00\x81")
    space_env = write(tmp_path / "space_env.yaml", "env.name: {type: categorical, choices: [toy1d, Toy2D]}\n")
    space_range = write(tmp_path / "space_range.yaml", "sac.lr: {type: logfloat, low: 1.0e-2, high: 1.0e-4}\n")
    space_bad = write(tmp_path / "space_bad.yaml", "sac.lr: {type: logfloat, low: [\n")
    space_ok = write(tmp_path / "space_ok.yaml", "sac.hidden: {type: categorical, choices: [16, 32]}\n")
    run = str(finished_run)
    sweep = ["sweep", "--sweep-dir", str(tmp_path / "sweep"), "--trials", "1", "--seeds", "1", *tiny_overrides()]
    return [
        (["train", "--run-dir", run, "--quiet"], "already holds a run"),
        (["train", "--resume", "--quiet"], "--resume needs --run-dir"),
        (["train", "--run-dir", str(empty_dir), "--resume", "--quiet"], "no checkpoint"),
        (["train", "--run-dir", run, "--resume", "sac.hidden=8"], "sac.hidden cannot change"),
        (["train", "--run-dir", run, "--resume", "--preset", "toy1d"], "drop --preset"),
        (["train", "--run-dir", run, "--resume", "--restart"], "exclude each other"),
        (["train", "--run-dir", run, "--resume", "train.epochs=0"], "train.epochs=0"),
        (["train", "--run-dir", a_file, "--quiet"], "is a file"),
        (["train", "--preset", "nonexistent", "--quiet"], "preset 'nonexistent' not found"),
        (["train", "--preset", bad_yaml, "--quiet"], "bad.yaml, line"),
        (["train", "--preset", list_yaml, "--quiet"], "expected a mapping"),
        (["train", "--preset", unknown_key, "--quiet"], "sac.widht"),
        (["train", "--preset", str(binary), "--quiet"], "binary.yaml"),
        (["train", "--bogus-flag"], "--bogus-flag"),
        (["eval", str(empty_dir)], "config.yaml"),
        (["eval", str(tmp_path / "missing")], "missing"),
        (["report", str(tmp_path / "missing")], "missing"),
        (["report", str(empty_dir)], "neither a finished run"),
        (["demo", "sac.hidden=x"], "sac.hidden='x'"),
        ([*sweep, "--space", str(tmp_path / "nope.yaml")], "nope.yaml"),
        ([*sweep, "--space", space_bad], "space_bad.yaml, line"),
        ([*sweep, "--space", space_env], "did you mean"),
        ([*sweep, "--space", space_range], "sac.lr"),
        ([*sweep, "--space", space_ok, "--storage", "not a url"], "--storage 'not a url'"),
        ([*sweep, "--space", space_ok, "--storage", "nosuchdb://u@h/x"], "--storage 'nosuchdb://u@h/x'"),
        ([*sweep, "--space", space_ok, "--sampler", "annealing"], "--sampler"),
    ]


CLI_CASE_COUNT = 26


@pytest.mark.parametrize("index", range(CLI_CASE_COUNT))
def test_bad_cli_input_is_refused_in_one_line(tmp_path, capsys, finished_run, index):
    cases = cli_cases(tmp_path, finished_run)
    assert len(cases) == CLI_CASE_COUNT
    argv, fragment = cases[index]
    before = sorted(p.name for p in finished_run.rglob("*"))
    assert run_cli(argv) == 2
    assert fragment in one_line_error(capsys)
    assert sorted(p.name for p in finished_run.rglob("*")) == before  # the run was not touched


# ---------------------------------------------------------------- the Python API
def c2():
    return cyclic(2)


def near_rotation():
    a = 2 * np.pi / 5 + 1e-9  # close enough to close, too far for the products to agree
    return [np.array([[np.cos(a), -np.sin(a)], [np.sin(a), np.cos(a)]])]


API_CASES = [
    (
        "EquivariantLinear, wrong input width",
        lambda: EquivariantLinear(Representation.regular(c2()), Representation.regular(c2()))(torch.zeros(3, 5)),
        "expected (..., 2)",
    ),
    (
        "EquivariantLinear, ensemble=0",
        lambda: EquivariantLinear(Representation.regular(c2()), Representation.regular(c2()), ensemble=0),
        "ensemble=0",
    ),
    (
        "EquivariantLinear, ensemble axis wrong",
        lambda: EquivariantLinear(Representation.regular(c2()), Representation.regular(c2()), ensemble=3)(
            torch.zeros(2, 4, 2)
        ),
        "ensemble of 3",
    ),
    (
        "EquivariantMLP, ensemble=-1",
        lambda: EquivariantMLP(
            Representation.regular(c2()), [Representation.regular(c2())], Representation.regular(c2()), ensemble=-1
        ),
        "ensemble=-1",
    ),
    (
        "Representation, NaN generator",
        lambda: Representation.from_generators(c2(), [np.full((1, 1), np.nan)]),
        "non-finite",
    ),
    (
        "Representation, wrong generator count",
        lambda: Representation.from_generators(c2(), [np.eye(1), np.eye(1)]),
        "generator matrices",
    ),
    (
        "Representation, not a homomorphism",
        lambda: Representation.from_generators(c2(), [np.array([[0.0, 1.0], [-1.0, 0.0]])]),
        "rho",
    ),
    ("group, NaN generator", lambda: FiniteGroup.from_generators([np.full((2, 2), np.nan)]), "non-finite"),
    ("group, 2 I", lambda: FiniteGroup.from_generators([2 * np.eye(2)]), "|det|"),
    ("group, singular", lambda: FiniteGroup.from_generators([np.zeros((2, 2))]), "singular"),
    ("group, near rotation", lambda: FiniteGroup.from_generators(near_rotation()), "2*pi/n"),
    ("group, ragged generators", lambda: FiniteGroup.from_generators([np.eye(2), np.eye(3)]), "shape"),
    ("config, unknown key", lambda: apply_overrides(ExperimentConfig(), {"sac.widht": 3}), "sac.widht"),
    ("config, huge width", lambda: apply_overrides(ExperimentConfig(), {"sac.hidden": 1e12}).validate(), "sac.hidden"),
    ("config, bool for int", lambda: apply_overrides(ExperimentConfig(), {"sac.hidden": True}), "sac.hidden"),
    ("make_env, unknown", lambda: make_env("toy3d"), "toy3d"),
    ("load_preset, unknown", lambda: load_preset("nope"), "nope"),
    ("batched env, no envs", lambda: BatchedToyEnv(Toy1D(), 0), "num_envs=0"),
]


@pytest.mark.parametrize("name, call, fragment", API_CASES, ids=[c[0] for c in API_CASES])
def test_bad_api_input_raises_a_clear_error(name, call, fragment):
    with pytest.raises((ValueError, TypeError)) as err:
        call()
    message = str(err.value)
    assert fragment in message and "\n" not in message


def test_every_numeric_field_has_a_range_and_every_range_a_field():
    from stable_metarl.config import RANGES, flatten

    numeric = {
        k
        for k, v in flatten(ExperimentConfig().to_dict()).items()
        if isinstance(v, int | float) and not isinstance(v, bool)
    }
    assert numeric == set(RANGES)


def test_the_table_covers_at_least_80_bad_inputs():
    assert len(BAD_OVERRIDES) + len(FILE_CASES) + CLI_CASE_COUNT + len(API_CASES) >= 80


# ---------------------------------------------------------------- ownership, kills and resume
def test_api_refuses_an_existing_run_and_a_locked_one(tmp_path, finished_run):
    with pytest.raises(RunDirError, match="already holds a run"):
        train(tiny_config(), finished_run, progress=False)
    run = copy_run(finished_run, tmp_path / "locked")
    lock = RunLock(run).acquire()
    try:
        with pytest.raises(RunDirError, match=rf"another process \(PID {os.getpid()}\)"):
            train(None, run, resume=True, progress=False)
    finally:
        lock.release()


def test_a_second_writer_is_refused_and_resume_works_after_kill_9(tmp_path):
    run = tmp_path / "run"
    cmd = [sys.executable, "-m", "stable_metarl.cli", "train", "--run-dir", str(run), "--quiet",
           *tiny_overrides(**{"train.epochs": 400})]  # fmt: skip
    first = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, start_new_session=True)
    deadline = time.time() + 120
    while not (run / "checkpoints" / "last.pt").exists():
        assert first.poll() is None and time.time() < deadline, "the first run did not start"
        time.sleep(0.2)
    second = subprocess.run([*cmd[:6], "--resume", "--quiet"], capture_output=True, text=True)
    assert second.returncode == 2
    assert f"PID {first.pid}" in second.stderr and second.stderr.count("\n") == 1
    os.killpg(first.pid, signal.SIGKILL)
    first.wait()
    (run / "checkpoints" / ".last.pt.deadbeef.tmp").write_bytes(b"half a checkpoint")  # as a kill mid-write leaves
    with open(run / "metrics.jsonl", "a") as f:
        f.write('{"epoch": 99, "env_st')  # a torn last line
    saved = load_checkpoint(run / "checkpoints" / "last.pt")["counters"]["epoch"]
    result = train(None, run, resume=True, resume_overrides={"train.epochs": saved + 2}, progress=False)
    assert result.summary["epochs"] == saved + 2
    assert [r["epoch"] for r in read_metrics(run / "metrics.jsonl")] == list(range(1, saved + 3))
    assert not list(run.rglob("*.tmp"))


def test_restart_starts_over_and_resume_overrides_are_applied_visibly(tmp_path, capsys, finished_run):
    run = copy_run(finished_run, tmp_path / "run")
    assert main(["train", "--run-dir", str(run), "--resume", "--quiet", "train.epochs=3"]) == 0
    assert "resume: train.epochs 2 -> 3" in capsys.readouterr().out
    assert [r["epoch"] for r in read_metrics(run / "metrics.jsonl")] == [1, 2, 3]
    cfg = tiny_config(**{"train.epochs": 1})
    train(cfg, run, restart=True, progress=False)
    assert [r["epoch"] for r in read_metrics(run / "metrics.jsonl")] == [1]


def test_divergence_guard_checks_the_weights_and_names_a_checkpoint_that_exists(tmp_path, monkeypatch):
    from stable_metarl.algorithms import runner

    real = runner.StableExperiment.run_epoch

    def poison_weights(self):
        record = real(self)
        with torch.no_grad():
            next(self.agent.policy.parameters()).fill_(float("nan"))
        return record

    monkeypatch.setattr(runner.StableExperiment, "run_epoch", poison_weights)
    with pytest.raises(runner.TrainingDiverged, match="no checkpoint was written yet") as err:
        train(tiny_config(), tmp_path / "fresh", progress=False)
    assert "non-finite values" in str(err.value)
    assert not (tmp_path / "fresh" / "checkpoints" / "last.pt").exists()
    monkeypatch.setattr(runner.StableExperiment, "run_epoch", real)
    train(tiny_config(**{"train.epochs": 1}), tmp_path / "good", progress=False)
    monkeypatch.setattr(runner.StableExperiment, "run_epoch", poison_weights)
    with pytest.raises(runner.TrainingDiverged, match=r"the last good checkpoint \(epoch 1\) is kept"):
        train(None, tmp_path / "good", resume=True, resume_overrides={"train.epochs": 2}, progress=False)
    assert load_checkpoint(tmp_path / "good" / "checkpoints" / "last.pt")["counters"]["epoch"] == 1
