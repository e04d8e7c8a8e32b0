"""STABLE's beliefs for the collector: the encoder's posterior, or the true task for the oracle."""

from __future__ import annotations

from dataclasses import dataclass

import torch

from stable_metarl.collection.belief import Readout
from stable_metarl.inference.encoder import MixtureEncoder
from stable_metarl.inference.task_representation import TaskRepresentation


@dataclass
class EncoderState:
    memory: torch.Tensor  # GRU state (B, H) for a whole-episode context, else the window (B, T, D)
    noise: torch.Tensor  # (B, noise_dim): drawn once per episode (posterior sampling)


class InferredBelief:
    """q(c, k, z | context) from the GRU encoder, encoded by the task representation.

    ``context="episode"``: the GRU folds in every step since the episode start; ``"window"``: it
    reads the last ``window`` transitions afresh at every step (zeros before the episode start)."""

    def __init__(self, encoder: MixtureEncoder, task_rep: TaskRepresentation, *, context: str, window: int) -> None:
        self.encoder, self.task_rep = encoder, task_rep
        self.whole_episode, self.window = context == "episode", window

    def initial(self, batch: int) -> EncoderState:
        if self.whole_episode:
            memory = torch.zeros(batch, self.encoder.hidden_dim)
        else:
            memory = torch.zeros(batch, self.window, self.encoder.layout.dim)
        return EncoderState(memory, self.task_rep.sample_noise(batch))

    def update(self, state: EncoderState, transition: torch.Tensor) -> EncoderState:
        if self.whole_episode:
            return EncoderState(self.encoder.step(transition, state.memory), state.noise)
        return EncoderState(torch.cat([state.memory[:, 1:], transition[:, None]], dim=1), state.noise)

    def encode(self, state: EncoderState) -> Readout:
        post = self.encoder.heads(state.memory) if self.whole_episode else self.encoder(state.memory)
        B, C, K, n = post.means.shape
        return Readout(self.task_rep(post, state.noise), post.probs.reshape(B, C * K), post.means.reshape(B, C * K, n))

    def episode_noise(self, state: EncoderState) -> torch.Tensor:
        return state.noise


class OracleBelief:
    """The true active task (family and parameter) of each env: the upper bound of inference.

    The episode noise is still drawn, so that an oracle run consumes the random stream as an
    inferring run with the same seed does (same exploration noise step for step)."""

    def __init__(self, task_rep: TaskRepresentation, batched_env) -> None:
        self.task_rep, self.env = task_rep, batched_env

    def initial(self, batch: int) -> torch.Tensor:
        return self.task_rep.sample_noise(batch)

    def update(self, state: torch.Tensor, transition: torch.Tensor) -> torch.Tensor:
        return state

    def encode(self, state: torch.Tensor) -> Readout:
        families, targets = self.env.active_targets()
        families, targets = torch.as_tensor(families), torch.as_tensor(targets)
        enc = self.task_rep.oracle(families, targets)
        return Readout(enc, torch.ones(enc.shape[0], 1), targets.float()[:, None])

    def episode_noise(self, state: torch.Tensor) -> torch.Tensor:
        return state
