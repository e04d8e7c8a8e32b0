"""The evaluation wrapper that samples actions in one stretch of each episode's steps."""

import argparse

import pytest
import torch

from stable_metarl.eval.sampled_stretch import SampledInStretch, evaluate_sampled_in, parse_stretch


class RecordingAgent:
    """Records whether each ``act`` call asked for the mean."""

    def __init__(self):
        self.calls, self.sac = [], "the agent's own"

    def belief(self, batched_env):
        return "belief"

    def act(self, obs, enc, *, deterministic):
        self.calls.append(deterministic)
        return torch.zeros(obs.shape[0], 1)


def run_episode(agent, steps: int, deterministic: bool = True) -> None:
    agent.belief(None)
    for _ in range(steps):
        agent.act(torch.zeros(3, 1), torch.zeros(3, 2), deterministic=deterministic)


def test_samples_inside_the_stretch_and_starts_again_with_each_episode():
    inner = RecordingAgent()
    agent = SampledInStretch(inner, 2, 4)
    run_episode(agent, 6)
    run_episode(agent, 6)
    expected = [True, True, False, False, True, True]
    assert inner.calls == expected + expected
    assert agent.sac == "the agent's own"  # everything else is the wrapped agent's


def test_sampled_evaluations_stay_sampled_everywhere():
    inner = RecordingAgent()
    run_episode(SampledInStretch(inner, 0, 2), 4, deterministic=False)
    assert inner.calls == [False] * 4


def test_an_empty_stretch_is_the_mean_protocol():
    inner = RecordingAgent()
    run_episode(SampledInStretch(inner, 0, 0), 3)
    assert inner.calls == [True] * 3


def test_bad_stretches_are_refused_with_the_expected_form():
    with pytest.raises(ValueError, match="0 <= start <= stop"):
        SampledInStretch(RecordingAgent(), 5, 2)
    assert parse_stretch("0:50") == (0, 50)
    for text in ("50", "a:b", "5:2", "-1:3"):
        with pytest.raises(argparse.ArgumentTypeError, match="expected .*START.*STOP"):
            parse_stretch(text)


class Experiment:
    def __init__(self, fail: bool = False):
        self.agent, self.fail, self.seen = RecordingAgent(), fail, None

    def evaluate(self):
        self.seen = self.agent
        if self.fail:
            raise RuntimeError("evaluation failed")
        return "results"


def test_evaluate_sampled_in_wraps_the_agent_for_one_evaluation_only():
    exp = Experiment()
    agent = exp.agent
    assert evaluate_sampled_in(exp, (0, 5)) == "results"
    assert isinstance(exp.seen, SampledInStretch) and exp.agent is agent
    assert evaluate_sampled_in(exp, None) == "results" and exp.seen is agent
    failing = Experiment(fail=True)
    agent = failing.agent
    with pytest.raises(RuntimeError):
        evaluate_sampled_in(failing, (0, 5))
    assert failing.agent is agent  # restored when the evaluation raises
