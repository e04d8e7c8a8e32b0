"""What the figures draw, read back from the matplotlib figure: velocity tasks against their
target velocity (not as a position goal), and returns where an env has no normalised score."""

from types import SimpleNamespace

import numpy as np
import pytest
import torch
import yaml

from stable_metarl.envs.task import Task
from stable_metarl.viz import plots
from stable_metarl.viz.report import _acting, run_label


@pytest.fixture
def drawn(monkeypatch):
    figs = []
    monkeypatch.setattr(plots, "_save", lambda fig, path: figs.append(fig) or path)
    return figs


def test_velocity_tasks_are_drawn_as_velocities_and_goals_as_positions(drawn, tmp_path):
    H, dt = 20, 0.2
    x = torch.cumsum(torch.full((2, H, 1), 0.1), dim=1)  # 0.1 per step: velocity 0.5 with dt 0.2
    ro = SimpleNamespace(obs=torch.cat([torch.zeros(2, 1, 1), x[:, :-1]], dim=1), next_obs=x)
    tasks = [Task(0, np.array([2.0]), "goal"), Task(1, np.array([0.5]), "velocity")]
    plots.positions_vs_goals({"test": ro}, {"test": tasks}, tmp_path / "p.png", dt=dt)
    (fig,) = drawn
    goal_ax, vel_ax = fig.axes
    assert "position" in goal_ax.get_title() and "velocity" in vel_ax.get_title()
    pos, goal = (line.get_ydata() for line in goal_ax.get_lines())
    np.testing.assert_allclose(pos, x[0, :, 0].numpy())
    np.testing.assert_allclose(goal, 2.0)
    vel, target = (line.get_ydata() for line in vel_ax.get_lines())
    np.testing.assert_allclose(vel, 0.5, rtol=1e-5)  # one line per task: the goal task is not drawn here
    np.testing.assert_allclose(target, 0.5)


def test_learning_curves_fall_back_to_returns_without_scores(drawn, tmp_path):
    nan = float("nan")
    seed = [{"epoch": e, "eval/test_score": nan, "eval/ood_score": nan, "eval/test_return": -300.0 + 10 * e,
             "eval/ood_return": -700.0 + e} for e in range(1, 4)]  # fmt: skip
    plots.learning_curves({"cheetah-vel / STABLE": [seed]}, tmp_path / "c.png")
    (fig,) = drawn
    test_ax = fig.axes[0]
    assert test_ax.get_ylabel() == "episode return"
    np.testing.assert_allclose(test_ax.get_lines()[0].get_ydata(), [-290.0, -280.0, -270.0])
    # with scores, the scores are drawn
    drawn.clear()
    scored = [dict(m, **{"eval/test_score": 0.5, "eval/ood_score": 0.4}) for m in seed]
    plots.learning_curves({"toy": [scored]}, tmp_path / "s.png")
    assert drawn[0].axes[0].get_ylabel().startswith("normalised score")
    np.testing.assert_allclose(drawn[0].axes[0].get_lines()[0].get_ydata(), [0.5, 0.5, 0.5])
    assert [t.get_text() for t in drawn[0].axes[0].get_legend().get_texts()] == ["toy (1 seed)"]
    drawn.clear()
    plots.learning_curves({"toy": [scored, scored]}, tmp_path / "s2.png")
    assert [t.get_text() for t in drawn[0].axes[0].get_legend().get_texts()] == ["toy (2 seeds)"]


@pytest.mark.parametrize(
    "cfg, label",
    [
        ({}, "toy1d / STABLE"),
        ({"train": {"relabel": "batch"}}, "toy1d / STABLE, relabel per batch"),
        ({"sac": {"equivariant": False}}, "toy1d / STABLE, plain policy"),
        ({"train": {"algorithm": "pearl"}}, "toy1d / PEARL"),
        ({"train": {"eval_actions": "sample"}}, "toy1d / STABLE, evaluated with sampled actions"),
    ],
)
def test_run_labels_tell_the_suite_methods_apart(tmp_path, cfg, label):
    """The report's learning curves group runs by label: two methods must never share one."""
    (tmp_path / "config.yaml").write_text(yaml.safe_dump(cfg))
    assert run_label(tmp_path, {"env": "toy1d", "group": "declared"}) == label


def test_the_episode_captions_say_how_the_drawn_runs_act(tmp_path):
    """The drawn episodes are each run's own evaluation, so a sampling preset's are not 'deterministic'."""
    runs = {}
    for name, train in (("mean", {}), ("sample", {"eval_actions": "sample"})):
        runs[name] = tmp_path / name
        runs[name].mkdir()
        (runs[name] / "config.yaml").write_text(yaml.safe_dump({"train": train}))
    assert _acting([runs["mean"]]) == "deterministic policy"
    assert _acting([runs["sample"]]) == "actions sampled from the policy"
    assert _acting([runs["mean"], runs["sample"]]).startswith("each run's own evaluation actions")
