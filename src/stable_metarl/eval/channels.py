"""Does the task channel c separate task families? (Toy1D-multi, SPEC §6)"""

from __future__ import annotations

from itertools import permutations

import numpy as np


def channel_probabilities(probs: np.ndarray, families: np.ndarray, num_channels: int, from_step: int = 0):
    """probs (B, T, C*K) component probabilities over an episode, families (B,) task family ids.

    Returns {family: [mean q(c) over steps >= from_step and that family's episodes, per channel]}
    and the separation: the share of probability on the best one-to-one family -> channel
    assignment (1 = every family has its own channel, 1/C = no separation).
    """
    B, T, CK = probs.shape
    q_c = probs.reshape(B, T, num_channels, CK // num_channels).sum(-1)[:, from_step:].mean(1)  # (B, C)
    fams = sorted(set(int(f) for f in families))
    table = {f: q_c[families == f].mean(0).tolist() for f in fams}
    if len(fams) > num_channels:
        return table, float("nan")
    best = max(
        np.mean([table[f][c] for f, c in zip(fams, perm, strict=False)])
        for perm in permutations(range(num_channels), len(fams))
    )
    return table, float(best)
