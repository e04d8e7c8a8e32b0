"""Checkpoints: written atomically, read with ``weights_only=True`` (no arbitrary pickles)."""

from __future__ import annotations

import io
import json
from pathlib import Path

import torch

from stable_metarl.utils.io import atomic_write_bytes


def save_checkpoint(path: str | Path, state: dict) -> None:
    buf = io.BytesIO()
    torch.save(state, buf)
    atomic_write_bytes(path, buf.getvalue())


def load_checkpoint(path: str | Path) -> dict:
    """The state saved at ``path``; an unreadable file raises ValueError naming it."""
    try:
        state = torch.load(path, map_location="cpu", weights_only=True)
    except FileNotFoundError:
        raise
    except Exception as err:  # truncated, empty, random bytes: torch raises several types
        raise ValueError(
            f"checkpoint {path} is unreadable ({type(err).__name__}): it is truncated or not a checkpoint; "
            "start the run over with --restart"
        ) from None
    if not isinstance(state, dict) or "counters" not in state:
        raise ValueError(f"checkpoint {path} is not a training checkpoint; start the run over with --restart")
    return state


def loop_state(exp) -> dict:
    """What every experiment checkpoints: the agent's modules, SAC's optimisers, the replay,
    the counters and all RNG states (its own optimisers it adds itself)."""
    sac = exp.agent.sac
    return {
        "agent": exp.agent.state_dict(),
        "policy_opt": sac.policy_opt.state_dict(),
        "critic_opt": sac.critic_opt.state_dict(),
        "alpha_opt": sac.alpha_opt.state_dict(),
        "replay": exp.replay.state_dict(),
        "counters": {"epoch": exp.epoch, "env_steps": exp.env_steps, "sac_updates": exp.sac_updates},
        "torch_rng": torch.get_rng_state(),
        "numpy_rng": json.dumps(exp.rng.bit_generator.state),  # big ints: stored as text
    }


def load_loop_state(exp, state: dict) -> None:
    sac = exp.agent.sac
    exp.agent.load_state_dict(state["agent"])
    sac.policy_opt.load_state_dict(state["policy_opt"])
    sac.critic_opt.load_state_dict(state["critic_opt"])
    sac.alpha_opt.load_state_dict(state["alpha_opt"])
    exp.replay.load_state_dict(state["replay"])
    c = state["counters"]
    exp.epoch, exp.env_steps, exp.sac_updates = int(c["epoch"]), int(c["env_steps"]), int(c["sac_updates"])
    torch.set_rng_state(state["torch_rng"])
    exp.rng.bit_generator.state = json.loads(state["numpy_rng"])
