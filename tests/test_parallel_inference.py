"""ELBO steps in a worker process beside the SAC updates (train.parallel_inference): the worker
computes exactly what the same steps compute here, SAC reads the previous epoch's encodings,
and a parallel run is reproducible and resumes bit for bit."""

import copy
import json

import pytest
import torch

from stable_metarl.algorithms.inference_worker import (
    InferenceWorker,
    inference_state,
    run_elbo_steps,
)
from stable_metarl.algorithms.runner import train
from stable_metarl.algorithms.stable import StableExperiment
from stable_metarl.sac.trainer import NonFiniteLossError
from tiny_config import tiny_config

PARALLEL = {"train.parallel_inference": True}


def same_weights(a: dict, b: dict) -> bool:
    return a.keys() == b.keys() and all(torch.equal(a[k], b[k]) for k in a)


def collected_experiment(epochs: int = 2) -> StableExperiment:
    exp = StableExperiment(tiny_config(**PARALLEL))
    for _ in range(epochs):
        exp.collect()
        exp.epoch += 1
    return exp


def test_worker_computes_what_the_same_steps_compute_in_process():
    exp = collected_experiment()
    state = copy.deepcopy(inference_state(exp.agent, exp.elbo))
    rng = torch.Generator().manual_seed(3).get_state()
    worker = InferenceWorker(exp.cfg, exp.replay)
    try:
        worker.submit(state, exp.replay, 7, 0.5, rng)
        got_state, got_stats, got_rng, seconds = worker.result()
    finally:
        worker.close()
    main_stream = torch.get_rng_state()
    want_stats, want_rng = run_elbo_steps(exp.elbo, exp.replay, 7, 0.5, rng)
    assert torch.equal(torch.get_rng_state(), main_stream)  # the caller's stream is untouched
    want_state = inference_state(exp.agent, exp.elbo)
    assert torch.equal(got_rng, want_rng) and not torch.equal(got_rng, rng)
    assert got_stats == want_stats and seconds > 0
    for name in ("encoder", "decoder", "prior"):
        assert same_weights(got_state[name], want_state[name]), name
    assert not same_weights(state["encoder"], want_state["encoder"])  # it trained
    for got, want in zip(got_state["opt"]["state"].values(), want_state["opt"]["state"].values(), strict=True):
        assert all(torch.equal(got[k], want[k]) for k in want)


def test_the_worker_reads_episodes_collected_after_it_started():
    """The replay is shared: episodes written after the worker forked are what it trains on."""
    exp = collected_experiment(epochs=1)
    worker = InferenceWorker(exp.cfg, exp.replay)
    try:
        exp.collect()  # written into the shared tensors after the fork
        rng = torch.Generator().manual_seed(4).get_state()
        state = copy.deepcopy(inference_state(exp.agent, exp.elbo))
        worker.submit(state, exp.replay, 3, 0.0, rng)
        got_state = worker.result()[0]
    finally:
        worker.close()
    stale = copy.deepcopy(exp)
    stale.replay.size -= exp.cfg.train.tasks_per_epoch  # the buffer as it was at the fork
    run_elbo_steps(exp.elbo, exp.replay, 3, 0.0, rng)
    run_elbo_steps(stale.elbo, stale.replay, 3, 0.0, rng)
    assert same_weights(got_state["decoder"], exp.agent.decoder.state_dict())
    assert not same_weights(got_state["decoder"], stale.agent.decoder.state_dict())


def test_a_nonfinite_elbo_loss_in_the_worker_is_raised_here():
    exp = collected_experiment()
    exp.replay.rew.fill_(float("nan"))
    worker = InferenceWorker(exp.cfg, exp.replay)
    try:
        worker.submit(inference_state(exp.agent, exp.elbo), exp.replay, 2, 0.0, torch.get_rng_state())
        with pytest.raises(NonFiniteLossError, match="elbo/loss"):
            worker.result()
    finally:
        worker.close()


@pytest.mark.parametrize("share", [0.5, 1.0])
def test_sac_reads_the_previous_encoder_while_the_worker_trains_then_the_relabeled_buffer(share):
    cfg = tiny_config(**PARALLEL, **{"train.initial_epochs": 2, "train.parallel_share": share})
    exp = StableExperiment(cfg)
    for _ in range(2):  # warm-up, then the first update, which runs in order
        exp.run_epoch()
    before = copy.deepcopy(exp.agent)
    seen = []  # (updates, the buffer's encodings) per call
    real = exp.train_policy

    def recording(updates=None):
        seen.append((updates, exp.replay.enc[: exp.replay.size].clone()))
        return real(updates)

    exp.train_policy = recording
    try:
        updates_before = exp.sac_updates
        record = exp.run_epoch()
        rows, H = torch.arange(exp.replay.size), exp.replay.horizon
        times = torch.arange(H + 1)[None].expand(rows.shape[0], H + 1)
        with torch.no_grad():
            before.encoder.eval()
            previous = before.encodings_at(exp.replay, rows, times)  # this epoch's episodes included
            exp.agent.encoder.eval()
            current = exp.agent.encodings_at(exp.replay, rows, times)
        assert not torch.allclose(previous, current, atol=1e-3)  # the worker's steps changed the encoder
        (during, enc_during), (after, enc_after) = seen
        assert during == round(cfg.train.policy_steps * share) and during + after == cfg.train.policy_steps
        assert exp.sac_updates - updates_before == cfg.train.policy_steps
        assert torch.allclose(enc_during, previous, atol=1e-5)
        assert torch.allclose(enc_after, current, atol=1e-5)  # relabeled once the worker's result came
        assert {"elbo_s", "elbo_wait_s", "sac_s", "elbo/loss", "sac/critic_loss"} <= set(record)
    finally:
        exp.close()


def test_a_parallel_run_resumes_bit_for_bit(tmp_path):
    cfg = tiny_config(**PARALLEL, **{"train.epochs": 5})
    train(cfg, tmp_path / "full", progress=False)
    train(cfg, tmp_path / "cut", progress=False, stop_after_epochs=3)
    train(None, tmp_path / "cut", resume=True, progress=False)

    def metrics(run):
        rows = [json.loads(line) for line in (tmp_path / run / "metrics.jsonl").read_text().splitlines()]
        return [{k: v for k, v in r.items() if not k.endswith("_s")} for r in rows]

    full = metrics("full")
    assert full == metrics("cut")
    assert "elbo/loss" in full[-1]
    # and the ELBO's own stream makes it another run than the sequential one from the second update on
    train(tiny_config(**{"train.epochs": 5}), tmp_path / "sequential", progress=False)
    sequential = metrics("sequential")
    assert sequential[0] == full[0] and sequential[-1] != full[-1]
