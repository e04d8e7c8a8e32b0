"""benchmarks/compare_presets.py: per-name summaries and seed-by-seed differences."""

import importlib.util
import json
from pathlib import Path

import pytest

SCRIPT = Path(__file__).parent.parent / "benchmarks" / "compare_presets.py"


@pytest.fixture
def compare(tmp_path, monkeypatch):
    spec = importlib.util.spec_from_file_location("compare_presets", SCRIPT)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    monkeypatch.setattr(module, "RESULTS_DIR", tmp_path)
    return module


def write(root: Path, name: str, seed: int, ood: float, test: float = 0.5) -> None:
    record = {"group": "declared", "seed": seed, "preset": name, "test_final": test, "ood_final": ood}
    record |= {"test_last_window": test, "ood_last_window": ood}
    (root / name).mkdir(exist_ok=True)
    (root / name / f"declared_seed{seed}.json").write_text(json.dumps(record))


def test_medians_and_differences_on_shared_seeds_only(compare, tmp_path, capsys):
    for seed, ood in [(0, 0.90), (1, 0.80), (2, 0.70)]:
        write(tmp_path, "default", seed, ood)
    for seed, ood in [(1, 0.85), (2, 0.60), (7, 0.99)]:
        write(tmp_path, "tuned", seed, ood)
    out_path = tmp_path / "cmp.json"
    assert compare.main(["default", "tuned", "--out", str(out_path)]) == 0
    out = json.loads(out_path.read_text())
    assert out["results"]["default"]["ood_final"]["median"] == pytest.approx(0.80)
    tuned = out["results"]["tuned"]["ood_final"]
    assert (tuned["median"], tuned["min"], tuned["max"]) == pytest.approx((0.85, 0.60, 0.99))
    d = out["paired"]["tuned - default"]["ood_final"]
    assert d["seeds"] == [1, 2]  # seed 7 has no partner
    assert d["difference_per_seed"] == pytest.approx([0.05, -0.10])
    assert d["second_higher_on"] == 1
    assert "| tuned | 1, 2, 7 |" in capsys.readouterr().out


def test_a_missing_result_name_is_named(compare, tmp_path):
    write(tmp_path, "default", 0, 0.9)
    with pytest.raises(SystemExit, match="'nope'"):
        compare.main(["default", "nope", "--out", str(tmp_path / "cmp.json")])
