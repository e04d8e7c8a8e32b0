"""The one tiny configuration the tests train with: every stage runs, in a fraction of a second.

Short episodes (``env.horizon``), small networks and a handful of ELBO and SAC steps; tests
add what they are about on top (``tiny_config(**{"train.relabel": "batch"})``).
"""

from stable_metarl.config import ExperimentConfig, apply_overrides, load_preset

TINY = {
    "env.horizon": 40,
    "env.num_train_tasks": 8,
    "env.num_test_tasks": 3,
    "env.num_ood_tasks": 3,
    "encoder.hidden": 8,
    "encoder.decoder_hidden": 8,
    "encoder.batch_size": 32,
    "sac.hidden": 16,
    "sac.batch_size": 32,
    "pearl.hidden": 16,
    "pearl.meta_batch": 4,
    "pearl.context_size": 8,
    "train.epochs": 4,
    "train.tasks_per_epoch": 4,
    "train.initial_epochs": 1,
    "train.initial_recon_steps": 0,
    "train.recon_steps": 3,
    "train.policy_steps": 5,
    "train.eval_interval": 1,
    "train.threads": 1,
}


def tiny_config(preset: str | None = None, **extra) -> ExperimentConfig:
    """TINY (then ``extra``) over a preset, or over the library defaults."""
    base = load_preset(preset) if preset else ExperimentConfig()
    return apply_overrides(base, {**TINY, **extra})


def tiny_overrides(**extra) -> list[str]:
    """The same as command-line overrides."""
    return [f"{k}={v}" for k, v in {**TINY, **extra}.items()]
