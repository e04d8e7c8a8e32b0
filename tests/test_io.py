"""Strict JSON results: an undefined value is written as null, never as a bare NaN token."""

import json
import math
import os
import stat

import pytest

from stable_metarl.utils.io import atomic_write_json, finite_or_none


def _strict_loads(text: str):
    def refuse(token):
        raise ValueError(f"non-standard JSON token {token}")

    return json.loads(text, parse_constant=refuse)


def test_non_finite_floats_become_null_at_every_depth(tmp_path):
    record = {"ood_stability": math.nan, "peak": -math.inf, "scores": [1.0, math.inf, (2.0, math.nan)], "n": 3}
    path = tmp_path / "run.json"
    atomic_write_json(path, record)
    assert _strict_loads(path.read_text()) == {
        "ood_stability": None,
        "peak": None,
        "scores": [1.0, None, [2.0, None]],
        "n": 3,
    }
    assert list(tmp_path.iterdir()) == [path]  # no temporary file left behind


def test_plain_json_dumps_is_not_strict_negative_control():
    with pytest.raises(ValueError, match="NaN"):
        _strict_loads(json.dumps({"x": math.nan}))
    assert finite_or_none({"x": math.nan}) == {"x": None}


def test_atomic_writes_get_the_mode_a_plain_open_would(tmp_path):
    old = os.umask(0o022)
    try:
        atomic_write_json(tmp_path / "atomic.json", {"x": 1})
    finally:
        os.umask(old)
    # mkstemp alone would leave 0o600: results unreadable to anyone else on a shared machine
    assert stat.S_IMODE((tmp_path / "atomic.json").stat().st_mode) == 0o644


def test_every_json_file_of_a_fresh_run_and_of_the_committed_results_is_strict(tmp_path, capsys):
    """A MuJoCo run without a cached oracle has no normalised score (NaN in memory): its files
    must still parse strictly, and so must its eval output and every committed result."""
    from pathlib import Path

    from stable_metarl.algorithms.runner import train
    from stable_metarl.cli import main
    from tiny_config import tiny_config

    cfg = tiny_config(**{"env.name": "cheetah-multi", "env.group": "trivial", "encoder.num_clusters": 2})
    run = tmp_path / "run"
    train(cfg.validate(), run, progress=False)
    summary = _strict_loads((run / "summary.json").read_text())
    assert summary["test"]["final_score"] is None  # no oracle to normalise by: undefined, so null
    for line in (run / "metrics.jsonl").read_text().splitlines():
        _strict_loads(line)
    assert main(["eval", str(run)]) == 0
    _strict_loads(capsys.readouterr().out)
    root = Path(__file__).parent.parent / "benchmarks"
    files = [*root.glob("results/**/*.json"), *root.glob("archive/**/*.json")]
    assert len(files) > 100
    for path in files:
        _strict_loads(path.read_text())
    for path in [*root.glob("results/**/*.jsonl"), *root.glob("archive/**/*.jsonl")]:
        for line in path.read_text().splitlines():
            _strict_loads(line)
