"""What the policy sees of the inferred task (SPEC §4): ``sample``, ``belief`` or ``grid``.

All three are computed without gradient: the encoder learns only from the ELBO.
"""

from __future__ import annotations

import contextlib
import itertools

import numpy as np
import torch

from stable_metarl.inference.encoder import Posterior
from stable_metarl.spaces import AgentSpaces
from stable_metarl.symmetry import Representation, direct_sum


class TaskRepresentation:
    def __init__(
        self,
        spaces: AgentSpaces,
        mode: str,
        *,
        grid_resolution: int = 16,
        grid_range: float = 6.0,
        grid_smoothing: float = 0.0,
        oracle_scale: float = 0.2,
        confidence: bool = False,
        channel_slots: bool = False,
        latent_noise: float = 1.0,
        component_temperature: float = 1.0,
    ) -> None:
        if mode not in ("sample", "belief", "grid", "oracle"):
            raise ValueError(f"policy_input={mode!r}: expected 'sample', 'belief', 'grid' or 'oracle'")
        self.spaces, self.mode, self.oracle_scale = spaces, mode, oracle_scale
        # ``sample``: z = mean + latent_noise * std * eps. The Gumbel draw of the component is
        # what breaks the mirror symmetry; the Gaussian part only offsets the goal the policy
        # reads, by the same std-sized amount for the whole episode (noise is drawn per episode)
        self.latent_noise = float(latent_noise)
        # Gumbel-max over log p / T draws the component from p^(1/T), normalised: at T < 1 a
        # clear favourite wins nearly always, and equal probabilities still split evenly
        if not component_temperature > 0:
            raise ValueError(f"component_temperature={component_temperature}: expected a value > 0")
        self.component_temperature = float(component_temperature)
        # ``sample`` + confidence: also the sampled component's probability (invariant) and log-std
        # (abs of the latent rep). A bare sample looks the same whether it came from the prior at
        # the episode start or from a sharp posterior; near the start state the policy then learns
        # to ignore z, which is what strands it there when the goal is near.
        self.confidence = confidence and mode == "sample"
        # ``sample`` + channel slots: the sample goes into its channel's own copy of the latent space
        # (zeros in the others), so one z value means different tasks in different channels. With a
        # single latent slot the policy must learn to gate z by the one-hot channel, and a Toy1D-multi
        # run read target velocities as goals (benchmarks/probes/family_probe.py). The channel c is invariant,
        # so each slot transforms by J_g like z itself.
        self.channel_slots = channel_slots and mode == "sample"
        C, O = spaces.num_channels, spaces.num_orbits
        if mode in ("sample", "oracle"):  # one-hot channel (+) a point in the latent space (or C slots)
            self.rep = direct_sum(spaces.channels, spaces.latent.copies(C) if self.channel_slots else spaces.latent)
            if self.confidence:
                self.rep = direct_sum(self.rep, spaces.trivial, spaces.latent.abs())
        elif mode == "belief":
            self.rep = direct_sum(
                spaces.clusters.copies(C),
                spaces.orbit_latent.copies(C * O),
                spaces.orbit_latent.abs().copies(C * O),
            )
        else:
            n = spaces.latent.dim
            axis = np.linspace(-grid_range, grid_range, grid_resolution)  # symmetric about 0
            self.grid = torch.tensor(list(itertools.product(axis, repeat=n)), dtype=torch.float32)  # (M, n)
            # A sharp posterior (std 0.005-0.36 in a Toy1D run) between points 0.8 apart rasterises
            # to a near one-hot bin, or to nothing at all once every point's density underflows:
            # the policy then reads the goal in steps of a whole bin. Convolving each component
            # with a Gaussian of std ``grid_smoothing`` spacings makes the encoding move smoothly
            # with the mean (a scalar variance commutes with J: still equivariant).
            spacing = 2 * grid_range / max(grid_resolution - 1, 1)
            self.kernel_var = (grid_smoothing * spacing) ** 2
            self.rep = self._grid_rep(spaces, self.grid.double().cpu().numpy()).copies(C)

    @staticmethod
    def _grid_rep(spaces: AgentSpaces, points: np.ndarray) -> Representation:
        """Grid points permute under the signed permutations J_g."""
        if spaces.group.order == 1:
            return spaces.trivial.copies(len(points))
        index = {tuple(np.round(p, 9)): i for i, p in enumerate(points)}
        perms = []
        for gen in spaces.latent.generator_matrices:
            perms.append([index[tuple(np.round(gen @ p, 9) + 0.0)] for p in points])
        return Representation.permutation(spaces.group, perms, name="grid")

    @property
    def dim(self) -> int:
        return self.rep.dim

    @property
    def noise_dim(self) -> int:
        """Gumbel noise over the C*K components plus a standard normal for z."""
        return self.spaces.num_channels * self.spaces.num_clusters + self.spaces.latent.dim

    def sample_noise(self, batch: int) -> torch.Tensor:
        """Noise for ``sample`` mode, drawn once per episode (posterior sampling, as in PEARL):
        a fresh sample at every step would dither between mirror-image hypotheses and never commit
        to a direction, so the symmetric belief would never be resolved."""
        ck = self.spaces.num_channels * self.spaces.num_clusters
        gumbel = -torch.log(-torch.log(torch.rand(batch, ck).clamp(1e-20, 1.0)))
        return torch.cat([gumbel, torch.randn(batch, self.spaces.latent.dim)], dim=-1)

    def oracle(self, families: torch.Tensor, targets: torch.Tensor) -> torch.Tensor:
        """The true task as an encoding: one-hot family (as channel) (+) scaled parameter, (B, dim)."""
        C = self.spaces.num_channels
        if int(families.max()) >= C:
            raise ValueError(
                f"policy_input='oracle': task family {int(families.max())} needs encoder.num_channels > it"
            )
        onehot = torch.nn.functional.one_hot(families.long(), C).float()
        return torch.cat([onehot, self.oracle_scale * targets.float()], dim=-1)

    @contextlib.contextmanager
    def latent_noise_set_to(self, value: float):
        """``latent_noise`` is ``value`` inside the block (evaluation's own), restored after it."""
        before, self.latent_noise = self.latent_noise, float(value)
        try:
            yield self
        finally:
            self.latent_noise = before

    @torch.no_grad()
    def __call__(self, post: Posterior, noise: torch.Tensor | tuple | None = None) -> torch.Tensor:
        """Posterior over a batch B -> encoding (B, dim). ``noise`` (B, noise_dim), or the pair
        (gumbel (B, C*K), eps (B, n)), fixes the sample of the ``sample`` mode."""
        B, C, K, n = post.means.shape
        if self.mode == "sample":
            flat = post.probs.reshape(B, C * K)
            if noise is None:
                gumbel = -torch.log(-torch.log(torch.rand_like(flat).clamp(1e-20, 1.0)))
                eps = torch.randn(B, n, dtype=post.means.dtype, device=post.means.device)
            elif isinstance(noise, tuple):
                gumbel, eps = noise
            else:
                gumbel, eps = noise[:, : C * K].to(flat), noise[:, C * K :].to(flat)
            logits = torch.log(flat.clamp_min(1e-30)) / self.component_temperature
            idx = torch.argmax(logits + gumbel, dim=-1)  # Gumbel-max sample of (c, k)
            mean = post.means.reshape(B, C * K, n)[torch.arange(B), idx]
            var = post.vars.reshape(B, C * K, n)[torch.arange(B), idx]
            c = torch.nn.functional.one_hot(idx // K, C).to(mean.dtype)
            z = mean + self.latent_noise * var.sqrt() * eps
            out = [c, (c[:, :, None] * z[:, None, :]).reshape(B, C * n) if self.channel_slots else z]
            if self.confidence:
                out += [flat[torch.arange(B), idx][:, None], 0.5 * torch.log(var)]
            return torch.cat(out, dim=-1)
        if self.mode == "belief":
            return torch.cat([post.probs.reshape(B, -1), post.means.reshape(B, -1), post.vars.reshape(B, -1)], dim=-1)
        grid = self.grid.to(post.means)  # (M, n)
        diff = grid[None, None, None] - post.means[:, :, :, None]  # (B, C, K, M, n)
        var = post.vars[:, :, :, None] + self.kernel_var
        log_n = -0.5 * (diff**2 / var + torch.log(2 * torch.pi * var)).sum(-1)  # (B, C, K, M)
        # in log space, normalised over (C, M) jointly: no point's density underflows to 0 / 0
        log_density = torch.logsumexp(torch.log(post.probs.clamp_min(1e-30))[..., None] + log_n, dim=2)
        return torch.softmax(log_density.reshape(B, -1), dim=-1)
