"""The options for evaluating a finished run that the probes (benchmarks/probes) share, and the
evaluation keys they set, which the ``eval`` command builds the same way: which protocol acts, on
how many tasks, with how much latent noise, and where actions are sampled."""

from __future__ import annotations

import argparse

from stable_metarl.eval.sampled_stretch import parse_stretch


def add_evaluation_options(parser: argparse.ArgumentParser) -> None:
    """--actions, --eval-tasks, --latent-noise and --sampled-steps, each defaulting to the run's own."""
    parser.add_argument("--actions", choices=("mean", "sample"), default=None, help="default: the run's")
    parser.add_argument("--eval-tasks", type=int, default=None, help="test and OOD tasks each (default: the run's)")
    parser.add_argument(
        "--latent-noise",
        type=float,
        default=None,
        help="evaluation's latent noise, 0: the component's mean (default: the run's)",
    )
    parser.add_argument(
        "--sampled-steps",
        type=parse_stretch,
        default=None,
        metavar="START:STOP",
        help="act with the mean except in this stretch of each episode's steps (sampled there)",
    )


def check_evaluation_options(parser: argparse.ArgumentParser, args: argparse.Namespace) -> None:
    """Refuses the combinations that mean nothing, naming the option."""
    if args.eval_tasks is not None and args.eval_tasks < 1:
        parser.error(f"--eval-tasks {args.eval_tasks}: expected at least 1")
    if args.sampled_steps is not None and args.actions == "sample":
        parser.error("--sampled-steps needs the mean protocol: leave out --actions sample")


def evaluation_keys(
    actions: str | None = None,
    eval_tasks: int | None = None,
    latent_noise: float | None = None,
    sampled_steps: tuple[int, int] | None = None,
) -> dict:
    """The ``load_experiment(evaluation=...)`` keys the options set (None: the run's own). A
    stretch of sampled actions acts with the mean elsewhere, so it sets the mean protocol."""
    if sampled_steps is not None:
        if actions == "sample":
            raise ValueError(
                "sampled_steps: a stretch of sampled actions needs the mean protocol, not actions='sample'"
            )
        actions = "mean"
    keys = {
        "train.eval_actions": actions,
        "train.eval_latent_noise": latent_noise,
        "env.num_test_tasks": eval_tasks,
        "env.num_ood_tasks": eval_tasks,
    }
    return {k: v for k, v in keys.items() if v is not None}
