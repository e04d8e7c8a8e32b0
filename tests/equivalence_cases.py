"""Fixed-seed short runs whose metrics are pinned in tests/data/equivalence (test_equivalence.py).

Regenerate the pins only when a change is meant to alter training:
``python tests/equivalence_cases.py`` (it rewrites every file in tests/data/equivalence).
"""

from __future__ import annotations

import json
import sys
import tempfile
from pathlib import Path

PIN_DIR = Path(__file__).parent / "data" / "equivalence"

#: small networks and budgets on top of a shipped preset: every stage of the iteration runs
SMALL = {
    "encoder.hidden": 8,
    "encoder.decoder_hidden": 8,
    "encoder.batch_size": 32,
    "sac.hidden": 16,
    "sac.batch_size": 32,
    "train.epochs": 6,
    "train.tasks_per_epoch": 4,
    "train.initial_epochs": 2,
    "train.initial_recon_steps": 7,
    "train.recon_steps": 5,
    "train.policy_steps": 6,
    "train.eval_interval": 2,
    "train.threads": 1,
    "train.seed": 3,
    "env.num_train_tasks": 8,
    "env.num_test_tasks": 3,
    "env.num_ood_tasks": 3,
}

CASES = {
    "toy1d_stable": ("toy1d", {}),
    "toy1d_tigr_batch_relabel": ("toy1d", {"env.group": "trivial", "train.relabel": "batch"}),
    "toy1d_oracle": ("toy1d", {"train.policy_input": "oracle"}),
    "toy1d_window_context": ("toy1d", {"encoder.context": "window", "encoder.decode": "window"}),
    "toy1d_pearl": ("toy1d", {"train.algorithm": "pearl", "pearl.hidden": 16, "pearl.meta_batch": 4}),
    "toy1d_nonstationary": ("toy1d_nonstationary", {"train.tasks_per_epoch": 2}),
    "toy2d_stable": ("toy2d_c4", {}),
}


#: the shipped presets at full size, 6 epochs: too slow for the test suite (about a minute each),
#: checked by ``python tests/equivalence_cases.py --check full_toy1d full_toy1d_pearl``
FULL_CASES = {
    "full_toy1d": ("toy1d", {}),
    "full_toy1d_pearl": ("toy1d", {"train.algorithm": "pearl"}),
}
FULL = {"train.epochs": 6, "train.threads": 1, "train.seed": 3}


def case_config(name: str):
    from stable_metarl.config import apply_overrides, load_preset

    if name in FULL_CASES:
        preset, extra = FULL_CASES[name]
        return apply_overrides(load_preset(preset), {**FULL, **extra})
    preset, extra = CASES[name]
    return apply_overrides(load_preset(preset), {**SMALL, **extra})


def without_timings(record: dict) -> dict:
    return {k: v for k, v in record.items() if not (k.endswith("_s") or k == "wall_clock_s")}


def run_case(name: str, run_dir: Path) -> list[dict]:
    from stable_metarl.algorithms.runner import train

    train(case_config(name), run_dir, progress=False)
    rows = [json.loads(line) for line in (run_dir / "metrics.jsonl").read_text().splitlines() if line]
    return [without_timings(r) for r in rows]


if __name__ == "__main__":
    check = "--check" in sys.argv
    names = [a for a in sys.argv[1:] if a != "--check"] or list(CASES)
    PIN_DIR.mkdir(parents=True, exist_ok=True)
    failed = []
    with tempfile.TemporaryDirectory() as tmp:
        for name in names:
            metrics = run_case(name, Path(tmp) / name)
            pin = PIN_DIR / f"{name}.json"
            if check:
                same = json.loads(pin.read_text()) == metrics
                failed += [] if same else [name]
                print(name, "identical" if same else "DIFFERS")
            else:
                pin.write_text(json.dumps(metrics, indent=1) + "\n")
                print(name, len(metrics), "epochs pinned")
    sys.exit(1 if failed else 0)
