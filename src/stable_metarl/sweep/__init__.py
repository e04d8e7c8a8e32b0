"""Hyperparameter sweeps (``stable-metarl sweep``): search spaces, trials, Optuna and Ray backends."""

from stable_metarl.sweep.space import Param, load_space
from stable_metarl.sweep.study import SweepSpec, run_sweep
from stable_metarl.sweep.trial import TrialResult, run_trial

__all__ = ["Param", "SweepSpec", "TrialResult", "load_space", "run_sweep", "run_trial"]
