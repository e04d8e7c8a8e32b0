"""The evaluation options the probes share: what they set, and what they refuse."""

import argparse

import pytest

from stable_metarl.algorithms.runner import EVALUATION_KEYS
from stable_metarl.eval.probe_options import add_evaluation_options, check_evaluation_options, evaluation_keys


def parse(argv):
    parser = argparse.ArgumentParser()
    add_evaluation_options(parser)
    args = parser.parse_args(argv)
    check_evaluation_options(parser, args)
    return args


def test_unset_options_leave_the_runs_own_evaluation():
    args = parse([])
    assert evaluation_keys(args.actions, args.eval_tasks, args.latent_noise, args.sampled_steps) == {}


def test_options_set_only_the_evaluation_keys():
    args = parse(["--eval-tasks", "200", "--latent-noise", "0", "--sampled-steps", "0:50"])
    keys = evaluation_keys(args.actions, args.eval_tasks, args.latent_noise, args.sampled_steps)
    assert keys == {
        "train.eval_actions": "mean",  # a sampled stretch acts with the mean elsewhere
        "train.eval_latent_noise": 0.0,
        "env.num_test_tasks": 200,
        "env.num_ood_tasks": 200,
    }
    assert set(keys) <= set(EVALUATION_KEYS)
    assert evaluation_keys("sample") == {"train.eval_actions": "sample"}


@pytest.mark.parametrize(
    "argv, message",
    [(["--eval-tasks", "0"], "--eval-tasks 0"), (["--actions", "sample", "--sampled-steps", "0:5"], "--sampled-steps")],
)
def test_meaningless_combinations_are_refused_naming_the_option(argv, message, capsys):
    with pytest.raises(SystemExit):
        parse(argv)
    assert message in capsys.readouterr().err
    with pytest.raises(ValueError, match="mean protocol"):
        evaluation_keys("sample", sampled_steps=(0, 5))
