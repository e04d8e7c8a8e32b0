"""An agent that acts with sampled actions in one stretch of every evaluation episode's steps.

The evaluation protocol acts with the policy's mean (``train.eval_actions=mean``); a mean that
hardly changes can starve the task inference of the moves it learned from in training, where
actions are sampled. Wrapping the agent tells apart what the inference lacks (sampling helps)
from what the policy lacks (it does not), without retraining.
"""

from __future__ import annotations

import argparse

import torch


class SampledInStretch:
    """The agent, sampling its actions at steps [start, stop) of each episode and acting as asked
    (the mean, under the mean protocol) elsewhere. The rollout asks for the episodes' ``belief``
    and then calls ``act`` once per step for the whole batch; everything else is the agent's."""

    def __init__(self, agent, start: int, stop: int) -> None:
        if not 0 <= start <= stop:
            raise ValueError(f"sampled stretch [{start}, {stop}): expected 0 <= start <= stop")
        self.agent, self.start, self.stop, self.step = agent, start, stop, 0

    def __getattr__(self, name):
        return getattr(self.agent, name)

    def belief(self, batched_env):
        self.step = 0  # a new split's episodes start
        return self.agent.belief(batched_env)

    def act(self, obs: torch.Tensor, enc: torch.Tensor, *, deterministic: bool) -> torch.Tensor:
        sampled = self.start <= self.step < self.stop
        self.step += 1
        return self.agent.act(obs, enc, deterministic=deterministic and not sampled)


def parse_stretch(text: str) -> tuple[int, int]:
    """``START:STOP`` (a command-line argument) -> (start, stop)."""
    try:
        start, stop = (int(part) for part in text.split(":"))
    except ValueError:
        raise argparse.ArgumentTypeError(f"stretch {text!r}: expected START:STOP, two integers") from None
    if not 0 <= start <= stop:
        raise argparse.ArgumentTypeError(f"stretch {text!r}: expected 0 <= START <= STOP")
    return start, stop


def evaluate_sampled_in(exp, sampled_steps: tuple[int, int] | None):
    """``exp.evaluate()`` with the agent sampling in ``sampled_steps`` (start, stop) of every
    episode, or as it is with None; the experiment keeps its own agent afterwards."""
    if sampled_steps is None:
        return exp.evaluate()
    agent = exp.agent
    exp.agent = SampledInStretch(agent, *sampled_steps)
    try:
        return exp.evaluate()
    finally:
        exp.agent = agent
