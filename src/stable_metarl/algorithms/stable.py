"""STABLE's training iteration (SPEC §5), top to bottom. One epoch:

1. collect one episode in each of ``tasks_per_epoch`` train tasks, all stepped together;
2. ``recon_steps`` ELBO steps on contexts from the episodic replay;
3. relabel: re-encode the buffer with the new encoder (CEMRL/STABLE); with ``relabel="batch"``
   each SAC batch is encoded on the fly instead (TIGR: the same encodings, since the encoder is
   fixed during the SAC steps), with ``"none"`` the collector's encodings stay (ablation);
4. ``policy_steps`` SAC updates;
5. every ``eval_interval`` epochs, zero-shot deterministic evaluation on test and OOD tasks.

With ``parallel_inference`` the ELBO steps run in a worker process during the first
``parallel_share`` of the SAC updates, which read the previous epoch's encodings; the relabel
follows the worker's result, and the remaining updates read the new ones (``inference_worker``).

The trivial group gives the TIGR/CEMRL-style agent, ``policy_input="oracle"`` the agent told the
task. The run directory, resume and summaries are ``runner.TrainingRun``'s.
"""

from __future__ import annotations

import time

import torch

from stable_metarl.algorithms.agent import StableAgent
from stable_metarl.algorithms.elbo_trainer import ElboTrainer
from stable_metarl.algorithms.experiment import EpochTimer, ExperimentBase, on_device
from stable_metarl.algorithms.inference_worker import InferenceWorker, inference_state, load_inference_state
from stable_metarl.collection import Rollout, rollout
from stable_metarl.eval.evaluator import evaluate
from stable_metarl.sac import SACBatch, encoding_channel

#: offsets the seed of the ELBO's own random stream (parallel_inference) from the main stream's
_INFERENCE_STREAM = 7919


class StableExperiment(ExperimentBase):
    def build_agent(self) -> StableAgent:
        agent = StableAgent(self.cfg, self.env.symmetry)
        self.elbo = ElboTrainer(agent, self.cfg.encoder)
        self.worker: InferenceWorker | None = None
        seed = self.cfg.train.seed + _INFERENCE_STREAM
        self.inference_rng = torch.Generator().manual_seed(seed).get_state()
        return agent

    # ------------------------------------------------------------------ one epoch
    @on_device
    def run_epoch(self) -> dict:
        timer = EpochTimer()
        with timer("collect_s"):
            ro = self.collect()
        stats = {"train/return": float(ro.returns.mean())}
        if self.updating:
            train_encoder = self.encoder_training
            if self.cfg.train.parallel_inference and train_encoder and not self.first_update:
                stats |= self.train_in_parallel(timer)
            else:  # the first update stays in order: SAC's first encodings come from a trained encoder
                with timer("elbo_s"):
                    stats |= self.train_inference(train_encoder)
                with timer("relabel_s"):
                    if train_encoder and self.cfg.train.relabel == "buffer":  # a frozen encoder's stay valid
                        self.relabel()
                with timer("sac_s"):
                    stats |= self.train_policy()
        record = self.end_epoch(stats, timer.times)
        if self.evaluation_due:
            record |= self.evaluation_record()
        return record

    def collect(self) -> Rollout:
        """One episode in each of this epoch's training tasks, into the replay."""
        tr = self.cfg.train
        pick = self.pick_tasks()
        tasks = [self.train_tasks[i] for i in pick]
        start = None
        if tr.start_range > 0:
            start = self.rng.uniform(-tr.start_range, tr.start_range, (len(tasks), self.agent.spaces.state.dim))
        ro = rollout(
            self.agent,
            self.agent.belief(self.collector_env),
            self.collector_env,
            tasks,
            deterministic=False,
            persistent_actions=self.epoch < tr.initial_epochs and tr.warmup_actions == "persistent",
            probe_steps=tr.probe_steps,
            start_states=start,
        )
        self.replay.add(
            ro.obs, ro.act, ro.rew, ro.next_obs, torch.as_tensor(pick), ro.enc, ro.noise, segment=ro.task_index
        )
        self.env_steps += ro.rew.numel()
        return ro

    @property
    def first_update(self) -> bool:
        """Whether this epoch is the first that trains (it also takes the pretraining steps)."""
        return self.epoch + 1 == max(self.cfg.train.initial_epochs, 1)

    @property
    def encoder_training(self) -> bool:
        """An oracle acts on the true task: its encoder is never read, so it is not trained (that
        was 42 % of a Toy1D oracle run's wall clock); ``encoder_epochs`` freezes it later."""
        tr = self.cfg.train
        frozen = tr.encoder_epochs and self.epoch >= tr.encoder_epochs
        return not self.agent.encodings_fixed and not frozen

    def train_inference(self, train_encoder: bool) -> dict[str, float]:
        """``recon_steps`` ELBO steps, and ``initial_recon_steps`` more on the warm-up data at the
        first update epoch (the encoder learns the task before SAC starts reading it)."""
        tr = self.cfg.train
        steps = tr.recon_steps if train_encoder else 0
        if train_encoder and self.first_update:
            steps += tr.initial_recon_steps
        self.elbo.set_progress(self.epoch / max(tr.epochs - 1, 1))
        stats: dict[str, float] = {}
        for _ in range(steps):
            stats = self.elbo.step(self.replay)
        return stats

    def train_in_parallel(self, timer: EpochTimer) -> dict[str, float]:
        """The epoch's ELBO steps in the worker while SAC makes ``parallel_share`` of its updates
        on the stored encodings; then the worker's encoder in place, the buffer relabeled with
        it, and the rest of the updates."""
        tr = self.cfg.train
        if self.worker is None:
            self.worker = InferenceWorker(self.cfg, self.replay)
        progress = self.epoch / max(tr.epochs - 1, 1)
        state = inference_state(self.agent, self.elbo)
        during = round(tr.policy_steps * tr.parallel_share)
        t0 = time.perf_counter()
        self.worker.submit(state, self.replay, tr.recon_steps, progress, self.inference_rng)
        stats = self.train_policy(during)
        with timer("elbo_wait_s"):  # what the ELBO added to the epoch beyond the SAC updates
            state, elbo_stats, self.inference_rng, timer.times["elbo_s"] = self.worker.result()
        sac_s = time.perf_counter() - t0 - timer.times["elbo_wait_s"]
        load_inference_state(self.agent, self.elbo, state)
        with timer("relabel_s"):
            if tr.relabel == "buffer":
                self.relabel()
        t0 = time.perf_counter()
        stats |= self.train_policy(tr.policy_steps - during)
        timer.times["sac_s"] = sac_s + time.perf_counter() - t0
        return stats | elbo_stats

    def close(self) -> None:
        if self.worker is not None:
            self.worker.close()
            self.worker = None

    @torch.no_grad()
    def relabel(self, chunk_rows: int = 64) -> None:
        """Re-encode every stored step with the current encoder (the oracle's encodings are final)."""
        if self.agent.encodings_fixed:
            return
        replay, H = self.replay, self.replay.horizon
        self.agent.encoder.eval()
        for i in range(0, replay.size, chunk_rows):
            rows = torch.arange(i, min(i + chunk_rows, replay.size))
            times = torch.arange(H + 1)[None].expand(rows.shape[0], H + 1)
            replay.set_encodings(rows, self.agent.encodings_at(replay, rows, times))
        self.agent.encoder.train()

    def train_policy(self, updates: int | None = None) -> dict[str, float]:
        """``updates`` (by default ``policy_steps``) SAC updates on the detached encodings."""
        updates = self.cfg.train.policy_steps if updates is None else updates
        stats: dict[str, float] = {}
        for _ in range(updates):
            stats = self.agent.sac.update(self.sac_batch())
        self.sac_updates += updates
        return stats

    def sac_batch(self) -> SACBatch:
        on_the_fly = self.cfg.train.relabel == "batch" and not self.agent.encodings_fixed
        return sac_batch(self.agent, self.replay, self.cfg.sac.batch_size, encode_on_the_fly=on_the_fly)

    # ------------------------------------------------------------------ evaluation and state
    @on_device
    def evaluate(self):
        with self.agent.task_rep.latent_noise_set_to(self.cfg.eval_latent_noise()):
            return evaluate(
                self.agent,
                self.env,
                self.eval_tasks,
                stochastic_first_action=self.cfg.train.symmetry_breaking == "stochastic_first_action",
                deterministic=self.cfg.train.eval_actions == "mean",
                probe_steps=self.cfg.train.probe_steps,
            )

    def extra_optimizers(self) -> dict:
        return {"inference_opt": self.elbo.opt}

    def state_dict(self) -> dict:
        state = super().state_dict()
        if self.cfg.train.parallel_inference:
            state["inference_rng"] = self.inference_rng
        return state

    def load_state_dict(self, state: dict) -> None:
        super().load_state_dict(state)
        if "inference_rng" in state:
            self.inference_rng = state["inference_rng"]


def sac_batch(agent: StableAgent, replay, batch_size: int, *, encode_on_the_fly: bool) -> SACBatch:
    """Random stored steps with their task encodings: the stored ones (relabeled, or as collected),
    or, ``encode_on_the_fly`` (TIGR), the batch's contexts encoded now."""
    rows, times = replay.sample_index(batch_size)
    if encode_on_the_fly:
        both = agent.encodings_at(replay, rows, torch.stack([times, times + 1], dim=1))
        enc, next_enc = both[:, 0], both[:, 1]
    else:
        enc, next_enc = replay.encodings(rows, times), replay.encodings(rows, times + 1)
    obs, act, rew, next_obs = replay.steps(rows, times)
    channel = encoding_channel(enc, agent.spaces.num_channels) if agent.sac.critic_channel_power > 0 else None
    # toy and MuJoCo meta-tasks truncate, never terminate
    return SACBatch(obs, act, rew, next_obs, torch.zeros(rows.shape[0]), enc, next_enc, channel)
