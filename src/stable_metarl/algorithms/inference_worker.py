"""ELBO steps in a second process while SAC updates run (``train.parallel_inference``).

Once SAC reads stored encodings, an epoch's ELBO steps and SAC updates touch disjoint networks:
the ELBO trains the encoder, decoder and prior, SAC the policy and critics. In one process they
take turns on one core; Python threads overlap them only about 1.3x, because both loops are
bound by operator dispatch, which holds the GIL. A worker process runs the ELBO steps on the
other core instead.

The price is a lag. The SAC updates made while the worker trains (``train.parallel_share`` of
an epoch's) read the encodings of the encoder as it was after the previous epoch, the one that
collected this epoch's episodes; when the worker's result comes back the buffer is relabeled with
the new encoder, and the remaining updates read those.

The worker keeps no state between calls. Each call sends it the inference modules' weights, their
optimiser's state and the inference's own random stream, and it returns all three advanced; the
replay's tensors are in shared memory, so it reads the episodes without copying them. The main
process therefore holds the whole state at the end of every epoch (checkpoints and resume need
nothing from the worker), and a run is reproducible: the ELBO draws from its own stream, not
from one that SAC's draws interleave with.
"""

from __future__ import annotations

import io
import time
import traceback

import torch
import torch.multiprocessing as mp

from stable_metarl.config import ExperimentConfig, config_from_dict
from stable_metarl.replay import EpisodicReplay
from stable_metarl.sac.trainer import NonFiniteLossError

#: the modules the ELBO trains, by state key
INFERENCE_MODULES = ("encoder", "decoder", "prior")


def inference_state(agent, elbo) -> dict:
    """The inference modules' weights and their optimiser's state."""
    return {name: getattr(agent, name).state_dict() for name in INFERENCE_MODULES} | {"opt": elbo.opt.state_dict()}


def load_inference_state(agent, elbo, state: dict) -> None:
    for name in INFERENCE_MODULES:
        getattr(agent, name).load_state_dict(state[name])
    elbo.opt.load_state_dict(state["opt"])


def run_elbo_steps(
    elbo, replay: EpisodicReplay, steps: int, progress: float, rng: torch.Tensor
) -> tuple[dict, torch.Tensor]:
    """``steps`` ELBO steps drawing from the random state ``rng``; returns the last step's stats
    and the advanced random state. The caller's own random stream is left as it was."""
    outer = torch.get_rng_state()
    torch.set_rng_state(rng)
    try:
        elbo.set_progress(progress)
        stats: dict[str, float] = {}
        for _ in range(steps):
            stats = elbo.step(replay)
        return stats, torch.get_rng_state()
    finally:
        torch.set_rng_state(outer)


def _pack(obj) -> bytes:
    buf = io.BytesIO()
    torch.save(obj, buf)
    return buf.getvalue()


def _unpack(data: bytes):
    return torch.load(io.BytesIO(data), weights_only=True)


def _serve(conn, cfg_dict: dict, replay: EpisodicReplay) -> None:
    """The worker: build the agent's modules once, then answer jobs until an empty message."""
    # imported here: the parent imports this module from algorithms/stable.py
    from stable_metarl.algorithms.agent import StableAgent
    from stable_metarl.algorithms.elbo_trainer import ElboTrainer
    from stable_metarl.envs import make_env

    torch.set_num_threads(1)  # the main process has the other core
    cfg = config_from_dict(cfg_dict)
    agent = StableAgent(cfg, make_env(cfg.env.name, **cfg.env.make_kwargs()).symmetry)
    elbo = ElboTrainer(agent, cfg.encoder)
    while True:
        data = conn.recv_bytes()
        if not data:
            return
        job = _unpack(data)
        t0 = time.perf_counter()
        try:
            load_inference_state(agent, elbo, job["state"])
            replay.size, replay.cursor = job["size"], job["cursor"]
            stats, rng = run_elbo_steps(elbo, replay, job["steps"], job["progress"], job["rng"])
        except NonFiniteLossError as err:
            conn.send_bytes(_pack({"nonfinite": [err.name, str(err)]}))
            continue
        except Exception:  # noqa: BLE001 - any failure is reported to the parent, which raises it
            conn.send_bytes(_pack({"error": traceback.format_exc()}))
            continue
        state = inference_state(agent, elbo)
        conn.send_bytes(_pack({"state": state, "stats": stats, "rng": rng, "seconds": time.perf_counter() - t0}))


class InferenceWorker:
    """The main process's handle on the worker: ``submit`` a job, do other work, then ``result``."""

    def __init__(self, cfg: ExperimentConfig, replay: EpisodicReplay) -> None:
        for tensor in replay.state_dict().values():
            if isinstance(tensor, torch.Tensor):
                tensor.share_memory_()  # in place: the worker sees what collection writes later
        # fork, as torch's DataLoader workers do (one thread in the child keeps OpenMP out of it):
        # spawn would re-run a user's script that lacks a __main__ guard
        ctx = mp.get_context("fork" if "fork" in mp.get_all_start_methods() else "spawn")
        self._conn, child = ctx.Pipe()
        self._process = ctx.Process(target=_serve, args=(child, cfg.to_dict(), replay), daemon=True)
        self._process.start()
        child.close()
        self._pending = False

    def submit(self, state: dict, replay: EpisodicReplay, steps: int, progress: float, rng: torch.Tensor) -> None:
        """Start ``steps`` ELBO steps from ``state`` on the replay as it is now (it must not change
        until ``result``: collection writes only between epochs)."""
        if self._pending:
            raise RuntimeError("the inference worker already has a job; call result() first")
        job = {"state": state, "size": replay.size, "cursor": replay.cursor, "steps": steps}
        self._conn.send_bytes(_pack(job | {"progress": float(progress), "rng": rng}))
        self._pending = True

    def result(self) -> tuple[dict, dict, torch.Tensor, float]:
        """Wait for the job: (state, the last step's stats, the advanced random state, the worker's seconds)."""
        if not self._pending:
            raise RuntimeError("the inference worker has no job; submit() one first")
        try:
            data = self._conn.recv_bytes()
        except EOFError:
            raise RuntimeError(f"the inference worker died (exit code {self._process.exitcode})") from None
        finally:
            self._pending = False
        reply = _unpack(data)
        if "nonfinite" in reply:
            name, message = reply["nonfinite"]
            err = NonFiniteLossError(name, float("nan"))
            err.args = (message,)
            raise err
        if "error" in reply:
            raise RuntimeError(f"the inference worker failed:\n{reply['error']}")
        return reply["state"], reply["stats"], reply["rng"], float(reply["seconds"])

    def close(self) -> None:
        if self._process.is_alive():
            try:
                if self._pending:
                    self._conn.recv_bytes()  # let a running job finish before the stop signal
                self._conn.send_bytes(b"")
            except (BrokenPipeError, EOFError, OSError):
                pass
            self._process.join(timeout=10)
            if self._process.is_alive():
                self._process.terminate()
                self._process.join()
        self._conn.close()
