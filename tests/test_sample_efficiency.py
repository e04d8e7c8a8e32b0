"""Time to threshold (SPEC §6 sample efficiency) and the goal-inference probe of Toy1D runs."""

from types import SimpleNamespace

import numpy as np
import pytest
import torch

from stable_metarl.envs.task import Task
from stable_metarl.eval.goal_inference import decoded_goals, goal_inference
from stable_metarl.eval.metrics import median_time_to_threshold, time_to_threshold
from stable_metarl.suite.aggregate import result_time_to_threshold, threshold_aggregate
from stable_metarl.suite.results_markdown import results_markdown


def test_time_to_threshold_is_the_first_evaluation_at_or_above_it():
    scores = [0.2, 0.91, 0.85, 0.96, 0.97]
    hit = time_to_threshold(scores, [8, 16, 24, 32, 40], [1.0, 2.0, 3.0, 4.0, 5.0])
    assert hit["0.9"] == {"env_steps": 16, "wall_clock_s": 2.0}  # the first crossing, not a stable one
    assert hit["0.95"] == {"env_steps": 32, "wall_clock_s": 4.0}
    never = time_to_threshold([0.1, 0.89], [8, 16])
    assert never["0.9"] == {"env_steps": None, "wall_clock_s": None}
    with pytest.raises(ValueError, match="3 scores but 2 env-step"):
        time_to_threshold([0.1, 0.2, 0.3], [1, 2])


def test_a_never_counts_as_infinitely_late_in_the_median():
    assert median_time_to_threshold([{"env_steps": s} for s in (10, 30, None)]) == {
        "median": 30.0,
        "reached": 2,
        "seeds": 3,
    }
    # two of four never: the median lies between a hit and a never, so it is a never
    half = median_time_to_threshold([{"env_steps": s} for s in (10, 20, None, None)])
    assert half["median"] is None and half["reached"] == 2


def test_results_without_stored_times_get_them_from_the_curve():
    old = {"env_steps": 40, "eval_epochs": [2, 4, 6, 8, 10], "test": {"curve": [0.1, 0.5, 0.92, 0.96, 0.99]}}
    assert result_time_to_threshold(old, "test")["0.9"]["env_steps"] == 24  # epoch 6 of 4 steps each
    new = {"test": {"time_to_threshold": {"0.9": {"env_steps": 7, "wall_clock_s": 1.5}}}}
    assert result_time_to_threshold(new, "test")["0.9"]["env_steps"] == 7


def test_the_suite_tables_time_to_threshold_per_method():
    def result(steps, wall):
        hit = {"env_steps": steps, "wall_clock_s": wall}
        return {"test": {"time_to_threshold": {"0.9": hit, "0.95": {"env_steps": None, "wall_clock_s": None}}}}

    agg = threshold_aggregate([result(16000, 30.0), result(24000, 50.0), result(None, None)], "test")
    assert agg["0.9"]["env_steps"] == {"median": 24000.0, "reached": 2, "seeds": 3}
    assert agg["0.9"]["wall_clock_s"]["median"] == 50.0
    assert agg["0.95"]["env_steps"]["median"] is None
    row = {
        "label": "STABLE (equivariant)",
        "seeds": [0, 1, 2],
        "equivariant": True,
        "test": {"final_median": 0.9, "time_to_threshold": agg},
        "ood": {"final_median": 0.9, "time_to_threshold": agg},
        "env_steps": 40000,
        "wall_clock_s_mean": 60.0,
        "wall_clock_s_total": 180.0,
    }
    md = results_markdown(
        {
            "total_wall_clock_s": 1.0,
            "envs": {"toy1d": {"methods": {"stable": row}, "comparison": {"decided": False, "reason": "x"}}},
        }
    )
    assert "| STABLE (equivariant) | 24 k (2/3) | never (0/3) | 24 k (2/3) | never (0/3) |" in md
    assert "| ↳ wall clock | 50 s (2/3) |" in md


class _GoalDecoder(torch.nn.Module):
    """Reward -|x - sign * 5 z|: the goal a latent z means is sign * 5 z."""

    def __init__(self, sign: float) -> None:
        super().__init__()
        self.sign = sign

    def forward(self, s, a, c, z):
        return s, -(s - self.sign * 5 * z).abs().squeeze(-1)


def test_decoded_goal_is_the_reward_decoders_peak():
    grid = torch.linspace(-30, 30, 601)
    means = torch.tensor([[[1.0], [-2.0]]])  # (1, 2 components, 1)
    goals = decoded_goals(_GoalDecoder(1.0), means, num_clusters=2, grid=grid)
    assert torch.allclose(goals, torch.tensor([[5.0, -10.0]]), atol=0.05)


def test_goal_inference_reads_side_and_error_and_a_mirrored_decoder_reads_the_other_side():
    goals = [7.5, -5.0]
    tasks = [Task(0, np.array([g]), "goal") for g in goals]
    H = 21
    # component 0 means the right goal, component 1 its mirror; the posterior trusts component 0 with p
    right = torch.tensor(goals)[:, None] / 5
    means = torch.stack([right, -right], dim=1)[:, None].expand(2, H, 2, 1).clone()
    p = 0.8
    probs = torch.tensor([p, 1 - p]).expand(2, H, 2).clone()
    ro = SimpleNamespace(component_means=means, posterior_probs=probs)
    agent = SimpleNamespace(spaces=SimpleNamespace(num_clusters=2))
    agent.decoder = _GoalDecoder(1.0)
    out = goal_inference(agent, ro, tasks, steps=(1, 20))
    assert out["side_prob_t1"] == pytest.approx(p) and out["side_prob_t20"] == pytest.approx(p)
    assert out["goal_error_t20"] < 0.06
    agent.decoder = _GoalDecoder(-1.0)  # negative control: the decoder means every goal mirrored
    flipped = goal_inference(agent, ro, tasks, steps=(1, 20))
    assert flipped["side_prob_t1"] == pytest.approx(1 - p)
    assert flipped["goal_error_t20"] == pytest.approx(np.mean(2 * np.abs(goals)), abs=0.1)
