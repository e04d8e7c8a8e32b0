"""q(c, k, z | tau): equivariant GRU over the last T transitions with Gaussian-mixture heads (SPEC §4)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch
from torch import nn
from torch.nn import functional as F

from stable_metarl.nn import EquivariantGRU, EquivariantLinear, EquivariantMLP, regular_hidden
from stable_metarl.spaces import AgentSpaces
from stable_metarl.symmetry import direct_sum

MIN_VARIANCE = 1e-6


@dataclass
class Posterior:
    """The encoder's mixture for a batch B.

    probs:  (B, C, K), joint q(c, k | tau), sums to 1 over (c, k); rep P per channel.
    means:  (B, C, K, n), mean of q(z | tau, c, k); rep P (x) J.
    vars:   (B, C, K, n), variances; rep P (x) abs(J).
    """

    probs: torch.Tensor
    means: torch.Tensor
    vars: torch.Tensor

    def detach(self) -> Posterior:
        return Posterior(self.probs.detach(), self.means.detach(), self.vars.detach())

    def flatten(self) -> Posterior:
        """Merge all leading axes into one batch axis."""
        C, K, n = self.means.shape[-3:]
        return Posterior(self.probs.reshape(-1, C, K), self.means.reshape(-1, C, K, n), self.vars.reshape(-1, C, K, n))


class MixtureEncoder(nn.Module):
    """Window (B, T, transition.dim) -> Posterior.

    The transition is (s, a, r, s', mask, r - r_prev); masked (padded) steps are zeros with mask 0.
    """

    def __init__(
        self,
        spaces: AgentSpaces,
        hidden: int,
        *,
        state_scale: float = 1.0,
        reward_scale: float = 1.0,
        reward_change_scale: float = 1.0,
        tie_orbits: bool = False,
        input_layers: int = 0,
        reward_gradient_scale: float = 0.0,
        reward_slope_scale: float = 0.0,
        reward_slope_min_step: float = 0.02,
    ) -> None:
        super().__init__()
        self.spaces = spaces
        # Fixed per-field input scales keep GRU gates out of saturation (Toy1D positions reach 40,
        # rewards -25). A scalar per field commutes with every representation: still equivariant.
        # the reward change makes "did that step bring me closer?" a first-order input: with a
        # dense reward it is where the task's side (sign, rotation) shows first
        self.layout = spaces.layout
        scale = self.layout.per_field(
            state=state_scale, action=1.0, reward=reward_scale, mask=1.0, reward_change=reward_change_scale
        )
        self.register_buffer("input_scale", scale, persistent=False)
        # The step's displacement times its reward change, (s' - s)(r - r_prev): a finite-difference
        # estimate of the reward's gradient, which points toward a goal. It carries the task's side
        # in the state's representation (L_g ds times an invariant), so the GRU gets the product
        # that reveals the side as an input instead of having to learn it with its nonlinearities;
        # an equivariant GRU learns that product slowly (the side is what it must infer, and the
        # training goals cannot teach it a fixed answer).
        self.reward_gradient_scale = float(reward_gradient_scale)
        # The same product over the squared step length: the reward's slope along the step. The
        # product is quadratic in the step, so an agent that drifts slowly, hedging between two
        # sides, feeds the GRU almost no evidence of either; the slope keeps its size at any speed
        # and fades only for steps well below ``reward_slope_min_step``. |s' - s|^2 is invariant
        # under the orthogonal state representations of every env here: still equivariant.
        self.reward_slope_scale = float(reward_slope_scale)
        self.reward_slope_min_step = float(reward_slope_min_step)
        if self.reward_slope_scale > 0:
            L = spaces.state.matrices
            if not np.allclose(L @ L.transpose(0, 2, 1), np.eye(L.shape[-1]), atol=1e-8):
                raise ValueError(
                    "reward_slope_scale > 0 needs an orthogonal state representation (|s' - s| "
                    "must be invariant); this env's is not: expected encoder.reward_slope_scale=0"
                )
        h_rep = regular_hidden(spaces.group, hidden)
        # Optional ReLU layers on each transition before the GRU. Reading the task's side from a
        # transition takes products of sign-carrying inputs with invariant ones (sign(x) |r|),
        # which a plain GRU learns quickly when train goals lie on one side and slowly on the
        # symmetric problem an equivariant GRU faces (benchmarks/probes/regression_probe.py).
        self.features = None
        gru_in = spaces.transition
        if self.reward_gradient_scale > 0:
            gru_in = direct_sum(gru_in, spaces.state)
        if self.reward_slope_scale > 0:
            gru_in = direct_sum(gru_in, spaces.state)
        if input_layers > 0:
            self.features = nn.Sequential(EquivariantMLP(gru_in, [h_rep] * (input_layers - 1), h_rep), nn.ReLU())
            gru_in = h_rep
        self.gru = EquivariantGRU(gru_in, h_rep)
        C, O = spaces.num_channels, spaces.num_orbits
        # logits: C copies of P (channel invariant, cluster permuted)
        self.logits = EquivariantLinear(h_rep, spaces.clusters.copies(C))
        self.tie_orbits = tie_orbits
        if tie_orbits:
            # Orbit-tied components: one invariant (mean, variance) per (channel, orbit), and the
            # cluster of element h_l gets J_{h_l} mean. Mirror hypotheses are then always both
            # present, and which one holds is decided by the cluster logits alone: a wrong side
            # is corrected by moving probability, not by dragging z through 0 (a double well).
            # This is a subspace of the untied equivariant heads, so still equivariant.
            n = spaces.latent.dim
            self.means = EquivariantLinear(h_rep, spaces.trivial.copies(C * O * n))
            self.raw_vars = EquivariantLinear(h_rep, spaces.trivial.copies(C * O * n))
            self.register_buffer("orbit_j", torch.tensor(spaces.latent.matrices, dtype=torch.float32), persistent=False)
            self.register_buffer(
                "orbit_abs_j", torch.tensor(spaces.latent.abs().matrices, dtype=torch.float32), persistent=False
            )
        else:
            # one head per (channel, orbit): means in regular (x) J, variances in regular (x) abs(J)
            self.means = EquivariantLinear(h_rep, spaces.orbit_latent.copies(C * O))
            self.raw_vars = EquivariantLinear(h_rep, spaces.orbit_latent.abs().copies(C * O))

    @property
    def hidden_dim(self) -> int:
        return self.gru.rho_hidden.dim

    def heads(self, h: torch.Tensor) -> Posterior:
        """GRU state(s) (..., H) -> Posterior with leading axes (...)."""
        lead = h.shape[:-1]
        C, K, n = self.spaces.num_channels, self.spaces.num_clusters, self.spaces.latent.dim
        probs = F.softmax(self.logits(h), dim=-1).reshape(*lead, C, K)
        if self.tie_orbits:
            O = self.spaces.num_orbits
            base_mean = self.means(h).reshape(*lead, C, O, n)
            base_var = F.softplus(self.raw_vars(h)).reshape(*lead, C, O, n) + MIN_VARIANCE
            j, abs_j = self.orbit_j.to(h.dtype), self.orbit_abs_j.to(h.dtype)
            means = torch.einsum("lij,...oj->...oli", j, base_mean).reshape(*lead, C, K, n)
            variances = torch.einsum("lij,...oj->...oli", abs_j, base_var).reshape(*lead, C, K, n)
            return Posterior(probs, means, variances)
        # orbit j, element l, latent i: index ((c * O + j) * |G| + l) * n + i == (c * K + k) * n + i
        means = self.means(h).reshape(*lead, C, K, n)
        variances = F.softplus(self.raw_vars(h)).reshape(*lead, C, K, n) + MIN_VARIANCE
        return Posterior(probs, means, variances)

    def gru_input(self, transitions: torch.Tensor) -> torch.Tensor:
        """Transitions (..., D_tr) -> what the GRU reads: scaled, then through the input layers."""
        x = transitions * self.input_scale
        if self.reward_gradient_scale > 0 or self.reward_slope_scale > 0:
            lay = self.layout
            displacement = transitions[..., lay.next_obs] - transitions[..., lay.obs]
            change = transitions[..., lay.reward_change, None]
        if self.reward_gradient_scale > 0:
            x = torch.cat([x, self.reward_gradient_scale * displacement * change], dim=-1)
        if self.reward_slope_scale > 0:
            length2 = displacement.square().sum(-1, keepdim=True) + self.reward_slope_min_step**2
            x = torch.cat([x, self.reward_slope_scale * displacement * change / length2], dim=-1)
        if self.features is None:
            return x
        mask = transitions[..., self.layout.mask, None]  # a padded step stays a zero input
        return self.features(x) * mask

    def forward(self, window: torch.Tensor) -> Posterior:
        """A context window (B, T, D_tr) -> the posterior after it."""
        _, h = self.gru(self.gru_input(window))
        return self.heads(h)

    def step(self, transition: torch.Tensor, h: torch.Tensor) -> torch.Tensor:
        """One transition (B, D_tr) folded into the GRU state (B, H): whole-episode context."""
        return self.gru(self.gru_input(transition)[:, None], h)[1]

    def states_at(self, sequences: torch.Tensor, times: torch.Tensor) -> torch.Tensor:
        """GRU states after the first ``times`` transitions of each sequence.

        sequences (N, L, D_tr), times (N, M) with 0 <= times <= L -> states (N, M, H); the state
        after 0 transitions (the empty context) is the zero initial state.
        """
        out, _ = self.gru(self.gru_input(sequences))
        out = torch.cat([torch.zeros_like(out[:, :1]), out], dim=1)  # out[:, t] = after t transitions
        return torch.gather(out, 1, times[..., None].expand(*times.shape, out.shape[-1]))
