"""The paired-settings probe (benchmarks/probes): pairing by seed across two folders, which
direction is better for each measure, "never"."""

import importlib.util
import json
import math
from pathlib import Path

import pytest

PROBE = Path(__file__).parents[1] / "benchmarks" / "probes" / "paired_settings.py"
spec = importlib.util.spec_from_file_location("paired_settings", PROBE)
probe = importlib.util.module_from_spec(spec)
spec.loader.exec_module(probe)


def write(folder: Path, seed: int, steps, final: float, stability: float):
    thresholds = {t: {"env_steps": steps, "wall_clock_s": None} for t in ("0.9", "0.95")}
    split = {"time_to_threshold": thresholds, "final": final, "stability": stability}
    path = folder / "toy1d" / "stable" / f"seed{seed}.json"
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps({"seed": seed, "test": split, "ood": split}))


def test_sooner_and_higher_count_as_better(tmp_path):
    a, b = tmp_path / "a", tmp_path / "b"
    write(a, 1, 28000, 0.95, 0.97)
    write(b, 1, 24000, 0.94, 0.99)  # sooner, lower final, steadier
    write(a, 2, None, 0.80, 0.90)
    write(b, 2, 96000, 0.80, 0.85)  # got there at all; same final; less steady
    write(a, 3, 32000, 0.96, 0.98)  # no partner in b: not counted
    out = probe.paired(a, b, "toy1d", "stable")
    assert [s["seed"] for s in out["seeds"]] == [1, 2]
    assert math.isinf(out["seeds"][1]["a"]["test_steps_to_0.9"])
    steps = out["summary"]["test_steps_to_0.9"]
    assert (steps["b_better"], steps["tied"], steps["b_worse"]) == (2, 0, 0)
    final = out["summary"]["ood_final"]
    assert (final["b_better"], final["tied"], final["b_worse"]) == (0, 1, 1)
    stability = out["summary"]["test_stability"]
    assert (stability["b_better"], stability["tied"], stability["b_worse"]) == (1, 0, 1)
    assert final["a_median"] == pytest.approx(0.875) and final["b_median"] == pytest.approx(0.87)


def test_no_common_seed_is_an_error(tmp_path):
    write(tmp_path / "a", 1, 20000, 0.9, 0.9)
    (tmp_path / "b").mkdir()
    with pytest.raises(SystemExit, match="no seed of toy1d/stable has a result in both"):
        probe.paired(tmp_path / "a", tmp_path / "b", "toy1d", "stable")
