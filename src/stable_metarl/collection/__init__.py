"""Rollouts of a batch of tasks in lockstep, for training and evaluation alike."""

from stable_metarl.collection.belief import Belief, Readout
from stable_metarl.collection.collector import Rollout, rollout

__all__ = ["Belief", "Readout", "Rollout", "rollout"]
