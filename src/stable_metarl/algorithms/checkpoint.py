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
    return torch.load(path, map_location="cpu", weights_only=True)
