"""sign(x) log(1 + |x|): a monotone, odd squashing of rewards (DreamerV3)."""

from __future__ import annotations

import torch


def symlog(x: torch.Tensor) -> torch.Tensor:
    """sign(x) log(1 + |x|): compresses large magnitudes, keeps the sign and the order."""
    return torch.sign(x) * torch.log1p(x.abs())
