"""The paired time-to-threshold probe (benchmarks/probes): pairing by seed, "never", sign test."""

import importlib.util
import json
import math
from pathlib import Path

import pytest

PROBE = Path(__file__).parents[1] / "benchmarks" / "probes" / "paired_time_to_threshold.py"
spec = importlib.util.spec_from_file_location("paired_time_to_threshold", PROBE)
probe = importlib.util.module_from_spec(spec)
spec.loader.exec_module(probe)


def write(folder: Path, method: str, seed: int, steps):
    split = {"time_to_threshold": {"0.9": {"env_steps": steps, "wall_clock_s": None}}}
    path = folder / "toy1d" / method / f"seed{seed}.json"
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps({"seed": seed, "test": split, "ood": split}))


def test_sign_test_is_the_exact_binomial():
    assert probe.sign_test(5, 0) == pytest.approx(2 / 32)
    assert probe.sign_test(4, 6) == pytest.approx(2 * (1 + 10 + 45 + 120 + 210) / 1024)
    assert probe.sign_test(3, 3) == 1.0 and probe.sign_test(0, 0) == 1.0


def test_pairs_only_seeds_both_methods_have_and_never_is_latest(tmp_path):
    write(tmp_path, "a", 1, 20000)
    write(tmp_path, "b", 1, 28000)
    write(tmp_path, "a", 2, None)  # never
    write(tmp_path, "b", 2, 96000)
    write(tmp_path, "a", 3, 24000)
    write(tmp_path, "b", 3, 24000)
    write(tmp_path, "a", 4, 8000)  # no partner: not counted
    out = probe.paired([tmp_path], "toy1d", "a", "b", "test", "0.9")
    assert [p["seed"] for p in out["pairs"]] == [1, 2, 3]
    assert math.isinf(out["pairs"][1]["a"])
    assert (out["a_sooner"], out["tied"], out["a_later"]) == (1, 1, 1)
    assert out["median_difference"] is None  # a "never" has no finite difference
    assert out["a_median"] == 24000 and out["b_median"] == 28000


def test_no_common_seed_is_an_error(tmp_path):
    write(tmp_path, "a", 1, 20000)
    with pytest.raises(SystemExit, match="no seed has results of both a and b"):
        probe.paired([tmp_path], "toy1d", "a", "b", "test", "0.9")
