"""Episodic replay: whole episodes stored as rows, so context windows never cross episodes (SPEC §5).

Row e holds one episode of one task: obs/act/rew/next_obs over its H steps, the task id, and
the task encodings enc[e, t] (t = 0..H) of the context *before* step t, which SAC uses for
(s_t, s_{t+1}). Windows are gathered by index arithmetic inside a row; steps before the
episode start are zero with mask 0. Everything outside reads and writes the replay through its
methods: contexts (``transitions``, ``windows``), stored steps (``steps``, ``segment_steps``,
``sample_task_steps``) and encodings (``encodings``, ``set_encodings``).
"""

from __future__ import annotations

import torch

from stable_metarl.replay.transition import TransitionLayout


class EpisodicReplay:
    def __init__(
        self, capacity: int, horizon: int, obs_dim: int, act_dim: int, enc_dim: int, noise_dim: int = 0
    ) -> None:
        self.capacity, self.horizon = int(capacity), int(horizon)
        self.obs_dim, self.act_dim, self.enc_dim = obs_dim, act_dim, enc_dim
        E, H = self.capacity, self.horizon
        self.obs = torch.zeros(E, H, obs_dim)
        self.act = torch.zeros(E, H, act_dim)
        self.rew = torch.zeros(E, H)
        self.next_obs = torch.zeros(E, H, obs_dim)
        self.task_id = torch.zeros(E, dtype=torch.long)
        self.enc = torch.zeros(E, H + 1, enc_dim)
        self.noise = torch.zeros(E, noise_dim)  # the episode's latent-sampling noise, reused when relabeling
        self.segment = torch.zeros(E, H, dtype=torch.long)  # which task of a non-stationary schedule was active
        self.size = 0
        self.cursor = 0
        self.layout = TransitionLayout(obs_dim, act_dim)
        self._by_task = None  # (order, counts, starts, tasks with data) of the stored rows; rebuilt after a change

    @property
    def transition_dim(self) -> int:
        return self.layout.dim

    def add(self, obs, act, rew, next_obs, task_id, enc, noise=None, segment=None) -> torch.Tensor:
        """Add B episodes (B, H, .); returns their row indices. ``segment`` (B, H): the index of the
        schedule's active task per step (non-stationary envs; 0 everywhere when omitted)."""
        B = obs.shape[0]
        rows = (self.cursor + torch.arange(B)) % self.capacity
        self.obs[rows], self.act[rows], self.rew[rows] = obs, act, rew
        self.next_obs[rows], self.task_id[rows], self.enc[rows] = next_obs, task_id, enc
        if noise is not None:
            self.noise[rows] = noise
        self.segment[rows] = 0 if segment is None else torch.as_tensor(segment, dtype=torch.long)
        self.cursor = int((self.cursor + B) % self.capacity)
        self.size = min(self.size + B, self.capacity)
        self._by_task = None
        return rows

    def transitions(self, rows: torch.Tensor, times: torch.Tensor) -> torch.Tensor:
        """(s, a, r, s', 1, r - r_prev) at (rows, times), zero rows (mask 0) where times < 0: (..., D_tr).

        r_prev is the previous step's reward of the same episode (none at its first step: 0 change).
        """
        valid = times >= 0
        t = times.clamp_min(0)
        r = self.rew[rows, t]
        r_prev = torch.where(t > 0, self.rew[rows, (t - 1).clamp_min(0)], r)
        x = self.layout.pack(self.obs[rows, t], self.act[rows, t], r, self.next_obs[rows, t], r_prev)
        return x * valid[..., None]

    def steps(self, rows: torch.Tensor, times: torch.Tensor) -> tuple[torch.Tensor, ...]:
        """obs, act, rew, next_obs of the stored steps at (rows, times), any matching shapes."""
        return self.obs[rows, times], self.act[rows, times], self.rew[rows, times], self.next_obs[rows, times]

    def segment_steps(self, rows: torch.Tensor, times: torch.Tensor, n: int) -> torch.Tensor:
        """Up to n random steps of each row's episode in the segment of step ``times`` (-1: none).

        Draws 4n candidates and keeps those in the segment: with 600-step episodes of three
        200-step tasks about 21 of 64 qualify, and the mask covers any shortfall."""
        cand = torch.randint(0, self.horizon, (times.shape[0], 4 * n))
        # index only the steps needed (a per-ELBO-step copy of whole (N, H) rows was the cost)
        same = self.segment[rows[:, None], cand] == self.segment[rows, times][:, None]
        first = torch.argsort((~same).to(torch.int8), dim=1, stable=True)[:, :n]  # qualifying ones first
        return torch.where(torch.gather(same, 1, first), torch.gather(cand, 1, first), -1)

    def encodings(self, rows: torch.Tensor, times: torch.Tensor) -> torch.Tensor:
        """The stored task encodings of the context before step ``times`` (t = 0..H)."""
        return self.enc[rows, times]

    def set_encodings(self, rows: torch.Tensor, enc: torch.Tensor) -> None:
        """Replace whole rows' encodings (relabeling): enc (len(rows), H + 1, E)."""
        self.enc[rows] = enc

    def episode_noise(self, rows: torch.Tensor) -> torch.Tensor:
        """The latent-sampling noise each stored episode acted with."""
        return self.noise[rows]

    # ------------------------------------------------------------------ per-task access (PEARL)
    def _task_index(self):
        if self._by_task is None:
            ids = self.task_id[: self.size]
            counts = torch.bincount(ids, minlength=int(ids.max()) + 1 if self.size else 0)
            order, starts = torch.argsort(ids, stable=True), torch.cumsum(counts, 0) - counts
            self._by_task = (order, counts, starts, torch.nonzero(counts).squeeze(1))
        return self._by_task

    def task_counts(self, num_tasks: int) -> torch.Tensor:
        """Stored episodes of each task id 0..num_tasks-1."""
        counts = self._task_index()[1]
        return torch.cat([counts, torch.zeros(max(num_tasks - counts.shape[0], 0), dtype=counts.dtype)])[:num_tasks]

    def tasks_with_data(self) -> torch.Tensor:
        """The task ids with at least one stored episode."""
        return self._task_index()[3]

    def sample_task_steps(self, tasks: torch.Tensor, n: int) -> tuple[torch.Tensor, ...]:
        """n random stored steps of each task (each must have data): obs, act, rew, next_obs (M, n, .)."""
        order, counts, starts, _ = self._task_index()
        k = (torch.rand(tasks.shape[0], n) * counts[tasks][:, None]).long()
        rows = order[starts[tasks][:, None] + k]
        return self.steps(rows, torch.randint(0, self.horizon, rows.shape))

    def windows(self, rows: torch.Tensor, end: torch.Tensor, length: int) -> torch.Tensor:
        """Context before step ``end``: transitions end-T .. end-1 of the same episode, (N, T, D_tr)."""
        times = end[:, None] + torch.arange(-length, 0)[None]
        return self.transitions(rows[:, None].expand_as(times), times)

    def sample_index(self, n: int, generator: torch.Generator | None = None) -> tuple[torch.Tensor, torch.Tensor]:
        rows = torch.randint(0, self.size, (n,), generator=generator)
        times = torch.randint(0, self.horizon, (n,), generator=generator)
        return rows, times

    def state_dict(self) -> dict:
        return {
            k: getattr(self, k) for k in ("obs", "act", "rew", "next_obs", "task_id", "enc", "noise", "segment")
        } | {
            "size": self.size,
            "cursor": self.cursor,
        }

    def load_state_dict(self, state: dict) -> None:
        for k in ("obs", "act", "rew", "next_obs", "task_id", "enc", "noise"):
            getattr(self, k).copy_(state[k])
        if "segment" in state:
            self.segment.copy_(state["segment"])
        else:  # a checkpoint from before segments were stored: one task per episode
            self.segment.zero_()
        self.size, self.cursor = int(state["size"]), int(state["cursor"])
        self._by_task = None
