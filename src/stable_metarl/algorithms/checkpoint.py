"""Checkpoints: written atomically, read with ``weights_only=True`` (no arbitrary pickles)."""

from __future__ import annotations

import io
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
