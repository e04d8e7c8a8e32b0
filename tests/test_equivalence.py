"""Refactoring guard: fixed-seed short runs of every training path reproduce their pinned metrics.

Every loss, return and evaluation of each epoch (timings aside) must equal, up to another CPU's
rounding, the values the code gave when the pins were made (tests/equivalence_cases.py regenerates them). A change that
means to alter training regenerates the pins in the same commit; any other change must leave
them untouched.
"""

import json

import pytest

from equivalence_cases import CASES, PIN_DIR, run_case


@pytest.mark.parametrize("name", sorted(CASES))
def test_short_run_reproduces_its_pinned_metrics(tmp_path, name):
    pinned = json.loads((PIN_DIR / f"{name}.json").read_text())
    metrics = run_case(name, tmp_path / name)
    assert len(metrics) == len(pinned) == 6
    for got, want in zip(metrics, pinned, strict=True):
        # the pins' own machine gives them exactly; another CPU's kernels round differently (an
        # AMD EPYC: 1e-7 relative after two epochs, up to 1e-4 on small terms), far below what a
        # change to training moves
        assert got.keys() == want.keys() and got == pytest.approx(want, rel=2e-3, abs=1e-6), (
            f"{name}, epoch {want['epoch']}: "
            + ", ".join(f"{k}: {got.get(k)} != {v}" for k, v in want.items() if got.get(k) != v)
        )


def test_pins_cover_every_stage_of_the_iteration():
    """The pins would not guard a stage that the short runs never reach."""
    stable = json.loads((PIN_DIR / "toy1d_stable.json").read_text())
    keys = set().union(*stable)
    assert {"elbo/loss", "sac/critic_loss", "eval/test_score", "eval/ood_score", "eval/test_side_prob_t5"} <= keys
    pearl = json.loads((PIN_DIR / "toy1d_pearl.json").read_text())
    assert "pearl/kl" in set().union(*pearl) and "eval/test_protocol_score" in set().union(*pearl)
