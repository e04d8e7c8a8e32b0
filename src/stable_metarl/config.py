"""Typed experiment configuration: every field documented where it is declared.

One ``ExperimentConfig`` drives ``train``, ``eval`` and (later) sweeps. Presets are YAML files
in ``stable_metarl/presets``; ``key=value`` overrides use dotted paths (``sac.hidden=128``).
Bad keys or values raise ``ConfigError`` naming the key and what was expected.
"""

from __future__ import annotations

import dataclasses
import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, get_args, get_origin, get_type_hints

import yaml

PRESET_DIR = Path(__file__).parent / "presets"


class ConfigError(ValueError):
    """A configuration key or value is invalid; the message names it."""


@dataclass
class EnvConfig:
    name: str = "toy1d"  #: short env name (stable_metarl.envs.ENV_IDS)
    group: str = "declared"  #: "declared" (the env's symmetry) or "trivial" (the non-equivariant baseline)
    num_train_tasks: int = 80  #: size of the fixed pool of training tasks
    num_test_tasks: int = 20  #: in-distribution evaluation tasks
    num_ood_tasks: int = 20  #: out-of-distribution (mirrored) evaluation tasks
    horizon: int = 0  #: steps per episode; 0: the env's own (200; 600 with three goals for non-stationary Toy1D)

    def make_kwargs(self) -> dict:
        """What ``make_env`` gets besides the name."""
        return {"horizon": self.horizon} if self.horizon else {}


@dataclass
class EncoderConfig:
    context: str = "episode"  #: "episode": the GRU reads the episode so far (report §3.1); "window": the last T steps
    window: int = 8  #: T for context="window", and the number of steps the decoders reconstruct
    times_per_episode: int = 16  #: context="episode": ELBO samples per sampled episode (one GRU pass each)
    hidden: int = 64  #: GRU hidden units (rounded to copies of the regular representation)
    input_layers: int = 0  #: equivariant ReLU layers applied to each transition before the GRU
    state_input_scale: float = 0.1  #: states are multiplied by this before the GRU
    reward_input_scale: float = 0.1  #: rewards are multiplied by this before the GRU
    reward_change_scale: float = 5.0  #: scale of the reward change r - r_prev as a GRU input (0: none)
    reward_gradient_scale: float = 25.0  #: scale of (s' - s)(r - r_prev), a reward-gradient GRU input (0: none)
    #: experimental: scale of the reward's slope along the step, (s' - s)(r - r_prev) / (|s' - s|^2
    #: + reward_slope_min_step^2), a GRU input that does not vanish when the agent moves slowly (0: none)
    reward_slope_scale: float = 0.0
    reward_slope_min_step: float = 0.02  #: steps much shorter than this give the slope input ~ 0 (state units)
    num_channels: int = 1  #: C, qualitatively distinct task families
    num_clusters: int = 4  #: K, mixture components per channel (a multiple of |G|)
    latent_dim: int = 1  #: n, dimension of z (the task parameter's)
    tie_orbits: bool = False  #: experimental: one mean per orbit, J-transformed per cluster (did not help)
    decoder_hidden: int = 64  #: width of the state and reward decoders
    scale_decoder: bool = False  #: the decoders work in the input-scaled units too
    #: steps decoded: last | window | episode | trajectory (future too) | segment (NS) | mixed
    #: (experimental: half window, half trajectory; no better than either on Toy2D)
    decode: str = "trajectory"
    objective: str = "em"  #: mixture fit: em (corrects a confident wrong side) | elbo | marginal | both
    symlog_rewards: bool = False  #: the reward decoder predicts sign(r) log(1 + |r|)
    lr: float = 3e-3  #: encoder/decoder learning rate (one of the report's key parameters)
    lr_decay: float = 1.0  #: the lr at the last epoch as a fraction of lr, reached geometrically (1: constant)
    batch_size: int = 256  #: contexts per ELBO step
    alpha_kl: float = 1e-3  #: weight of KL(q(z|tau,c,k) || p(z|c,k)) (CEMRL: 1e-3)
    beta_kl: float = 1e-3  #: weight of KL(q(c,k|tau) || Uniform) (CEMRL: 1e-3)
    channel_balance: float = 0.0  #: weight of KL(batch-mean q(c) || Uniform): every channel stays in use (0: off)
    prior_sigma: float = 1.0  #: std of the fixed prior components (a key parameter of the report)
    prior_range: float = 4.0  #: base prior means lie on a grid in [0, prior_range] along the diagonal
    learn_prior: bool = False  #: learn the base prior means and log-stds by the ELBO
    reward_loss_scale: float = 1.0  #: states and rewards are multiplied by this inside the squared errors
    state_loss_weight: float = 1.0  #: weight of the state decoder's error in the ELBO (0: rewards alone inform z)


@dataclass
class SACConfig:
    hidden: int = 128  #: units per hidden layer (the report's "SAC layer size")
    layers: int = 2  #: hidden layers of policy and critics
    lr: float = 3e-4  #: learning rate of policy, critics and temperature
    batch_size: int = 256  #: transitions per update
    gamma: float = 0.9  #: discount (the dense toy rewards make the greedy step optimal; MuJoCo presets: 0.99)
    tau: float = 0.005  #: Polyak factor of the target critics
    reward_scale: float = 0.1  #: rewards are multiplied by this inside the critic target
    symlog_rewards: bool = False  #: experimental: the critic learns symlog returns (did not help Toy1D-multi)
    #: experimental, p > 0: each critic error is weighted by std_c^-p of the batch's critic targets
    #: in its task channel c (the policy input's one-hot), so a family with a narrow range of returns
    #: is fitted in its own units; 0: one unweighted loss. PEARL, whose z names no channel, ignores
    #: it. On Toy1D-multi p = 2 starved the goal family (docs/findings.md)
    critic_channel_power: float = 0.0
    #: experimental: a twin critic per task channel, each fitted on the transitions whose encoding
    #: names its channel ("sample" and "oracle" policy inputs; PEARL ignores it). On Toy1D-multi it
    #: kept the goal family and did not help the velocity one (docs/findings.md)
    critic_per_channel: bool = False
    target_entropy_factor: float = 1.0  #: target entropy = -factor * dim(A) (a key parameter of the report)
    init_alpha: float = 0.1  #: initial temperature
    learn_alpha: bool = True  #: tune the temperature toward the target entropy
    equivariant: bool = True  #: False: plain policy and critics on the equivariant encoder (an ablation)


@dataclass
class PearlConfig:
    """The PEARL baseline (train.algorithm=pearl; Rakelly et al. 2019)."""

    latent_dim: int = 5  #: dimension of z (reference: 5)
    hidden: int = 200  #: units per hidden layer of the per-transition encoder (reference: 200)
    layers: int = 3  #: hidden layers of the encoder (reference: 3)
    lr: float = 3e-4  #: encoder learning rate (reference: 3e-4)
    kl_weight: float = 0.004  #: weight of the KL to N(0, I) (reference 0.1 goes with 50x larger rewards)
    meta_batch: int = 16  #: tasks per SAC update, each with its own posterior (reference: 16)
    context_size: int = 64  #: transitions of a task that form its posterior in training
    posterior_fraction: float = 0.5  #: share of episodes acting on a posterior sample (the rest: the prior)
    exploration_episodes: int = 2  #: PEARL's own evaluation: episodes before the scored one (reference: 2)


@dataclass
class TrainConfig:
    algorithm: str = "stable"  #: "stable" (STABLE, or TIGR-style with env.group=trivial) or "pearl"
    epochs: int = 24  #: training epochs
    tasks_per_epoch: int = 20  #: tasks collected per epoch, one episode each, stepped together
    initial_epochs: int = 3  #: warm-up epochs collected before the first update
    warmup_actions: str = "persistent"  #: warm-up actions: "persistent" (one random action held per episode) | "policy"
    start_range: float = 0.0  #: experimental: toy training episodes start at x0 ~ U[-r, r]^d
    recon_steps: int = 256  #: ELBO steps per epoch (reference STABLE: 128)
    initial_recon_steps: int = 600  #: extra ELBO steps on the warm-up data before the first SAC update
    encoder_epochs: int = 0  #: experimental: freeze the encoder after this many epochs (0: never)
    policy_steps: int = 2048  #: SAC updates per epoch (reference STABLE: 2048, on 5x the env steps per epoch)
    relabel: str = "buffer"  #: SAC's encodings: "buffer" (re-encoded, CEMRL) | "batch" (on the fly, TIGR) | "none"
    policy_input: str = "sample"  #: what the policy sees: "sample" | "belief" | "grid" | "oracle" (the true task)
    sample_confidence: bool = True  #: "sample": also the sampled component's probability and log-std
    channel_slots: bool = False  #: experimental: "sample" puts z in its channel's own slot (did not help)
    oracle_scale: float = 0.2  #: "oracle": the task parameter is multiplied by this
    latent_noise: float = 1.0  #: "sample": z = mean + latent_noise * std * eps of the sampled component
    #: "sample": latent_noise in evaluation alone (-1: the training's). The std-sized offset is
    #: drawn once per episode, so it moves the goal the policy heads for for the whole episode;
    #: 0 evaluates with the sampled component's mean, as the mean action leaves out the policy's
    #: noise. Training, and the random draws it makes, are the same either way
    eval_latent_noise: float = -1.0
    #: "sample": the component is drawn from p^(1/T) / sum p^(1/T) of the posterior p. 1 is posterior
    #: sampling; below 1 the draw leans to the likeliest component, while an exact tie (the symmetric
    #: start) still breaks at random. The draw is fixed per episode, so at 1 a component with a
    #: fifth of the mass steers a whole non-stationary segment a fifth of the time
    component_temperature: float = 1.0
    grid_resolution: int = 16  #: "grid": points per latent axis
    grid_range: float = 6.0  #: "grid": the grid spans [-grid_range, grid_range] per axis
    grid_smoothing: float = 1.0  #: "grid": std, in grid spacings, each component is smoothed with
    symmetry_breaking: str = "latent_sample"  #: "latent_sample" | "stochastic_first_action" | "none"
    #: experimental: the first N actions of every episode after the warm-up, in training and
    #: evaluation, are a full step along the first action axis, turned by a group element drawn
    #: per episode (always the identity for the trivial group), so that the first rewards show
    #: the task's side (0: none; on Toy1D it fixed the side near the start, not the speed)
    probe_steps: int = 0
    #: evaluation acts with the policy's "mean" (the protocol of every result in benchmarks/) or
    #: "sample"s from it, as in training: on Toy2D the sampled moves where the agent stays are what
    #: its inference needs to place the goal (benchmarks/probes/stochastic_actions.py)
    eval_actions: str = "mean"
    buffer_episodes: int = 2000  #: replay capacity in episodes
    eval_interval: int = 2  #: evaluate every this many epochs (a key parameter of the report)
    checkpoint_interval: int = 1  #: write a checkpoint every this many epochs
    seed: int = 0  #: seeds torch, NumPy and task sampling
    device: str = "cpu"  #: "cpu", "cuda" or "cuda:N": where networks, optimisers, replay and inference live
    threads: int = 0  #: torch intra-op threads (0: leave torch's default; 1 with parallel_inference)
    #: ELBO steps in a second process beside the SAC updates (CPU, STABLE): SAC then reads the
    #: encodings of the previous epoch's encoder (algorithms/inference_worker.py)
    parallel_inference: bool = False
    #: parallel_inference: the share of an epoch's SAC updates made while the worker trains (on
    #: the previous encoder's encodings); the rest follow the relabel with the new encoder. A
    #: smaller share lags less and waits for the worker where its ELBO steps outlast that share
    parallel_share: float = 0.5


@dataclass
class ExperimentConfig:
    env: EnvConfig = field(default_factory=EnvConfig)
    encoder: EncoderConfig = field(default_factory=EncoderConfig)
    sac: SACConfig = field(default_factory=SACConfig)
    train: TrainConfig = field(default_factory=TrainConfig)
    pearl: PearlConfig = field(default_factory=PearlConfig)

    def to_dict(self) -> dict:
        return dataclasses.asdict(self)

    def validate(self, *, check_device: bool = True) -> ExperimentConfig:
        """Every field in range and consistent; ``check_device``: also that this machine has
        ``train.device`` (a saved config is read anywhere, training needs the device)."""
        choices = {
            "env.group": (self.env.group, ("declared", "trivial")),
            "encoder.decode": (self.encoder.decode, ("last", "window", "episode", "trajectory", "mixed", "segment")),
            "encoder.context": (self.encoder.context, ("episode", "window")),
            "encoder.objective": (self.encoder.objective, ("elbo", "marginal", "both", "em")),
            "train.algorithm": (self.train.algorithm, ("stable", "pearl")),
            "train.warmup_actions": (self.train.warmup_actions, ("policy", "persistent")),
            "train.relabel": (self.train.relabel, ("buffer", "batch", "none")),
            "train.policy_input": (self.train.policy_input, ("sample", "belief", "grid", "oracle")),
            "train.symmetry_breaking": (
                self.train.symmetry_breaking,
                ("latent_sample", "stochastic_first_action", "none"),
            ),
            "train.eval_actions": (self.train.eval_actions, ("mean", "sample")),
        }
        for key, (value, allowed) in choices.items():
            if value not in allowed:
                raise ConfigError(f"{key}={value!r}: expected one of {list(allowed)}")
        for key, value in flatten(self.to_dict()).items():
            if isinstance(value, bool) or not isinstance(value, int | float):
                continue
            low, high, open_low, open_high = RANGES[key]
            if value != value or value in (float("inf"), float("-inf")):
                raise ConfigError(f"{key}={value!r}: expected a finite number")
            if value < low or value > high or (open_low and value == low) or (open_high and value == high):
                lo, hi = "(" if open_low else "[", ")" if open_high else "]"
                raise ConfigError(f"{key}={value!r}: expected a value in {lo}{low:g}, {high:g}{hi}")
        self._check_device(available=check_device)
        self._check_cross_fields()
        return self

    def eval_latent_noise(self) -> float:
        """The latent noise evaluation samples the policy's z with."""
        tr = self.train
        return tr.latent_noise if tr.eval_latent_noise < 0 else tr.eval_latent_noise

    def device_available(self) -> bool:
        """Whether this machine has ``train.device`` (a valid name is assumed)."""
        import torch

        dev = self.train.device
        if dev == "cpu":
            return True
        index = int(dev.split(":")[1]) if ":" in dev else 0
        return torch.cuda.is_available() and index < torch.cuda.device_count()

    def _check_device(self, *, available: bool) -> None:
        """train.device names a device (and, if ``available``, one this machine has)."""
        import torch

        dev = self.train.device
        if dev != "cpu" and not re.fullmatch(r"cuda(:\d+)?", dev):
            raise ConfigError(f"train.device={dev!r}: expected 'cpu', 'cuda' or 'cuda:N'")
        if not available or self.device_available():
            return
        if not torch.cuda.is_available():
            raise ConfigError(f"train.device={dev!r}: CUDA is not available on this machine; use train.device='cpu'")
        raise ConfigError(
            f"train.device={dev!r}: this machine has {torch.cuda.device_count()} CUDA device(s), "
            f"expected an index below {torch.cuda.device_count()}"
        )

    def _check_cross_fields(self) -> None:
        """Rules between fields, and between fields and the env they name."""
        from stable_metarl.envs.registry import env_facts  # the registry: which envs exist, and their shapes

        tr, enc = self.train, self.encoder
        if tr.policy_input in ("belief", "grid") and tr.symmetry_breaking == "latent_sample":
            raise ConfigError(
                f"train.symmetry_breaking='latent_sample' needs train.policy_input='sample' (got "
                f"{tr.policy_input!r}): a {tr.policy_input} encoding is deterministic, so an "
                "equivariant agent would stay at the symmetric fixed point; use 'stochastic_first_action'"
            )
        if tr.parallel_inference and (tr.algorithm != "stable" or tr.device != "cpu"):
            raise ConfigError(
                f"train.parallel_inference=True: expected train.algorithm='stable' and train.device='cpu' (got "
                f"{tr.algorithm!r} on {tr.device!r}): the worker process runs STABLE's ELBO steps on a CPU core"
            )
        if -1 < tr.eval_latent_noise < 0:
            raise ConfigError(
                f"train.eval_latent_noise={tr.eval_latent_noise!r}: expected -1 (the training's "
                "latent_noise) or a value >= 0"
            )
        if tr.buffer_episodes < tr.tasks_per_epoch:
            raise ConfigError(
                f"train.buffer_episodes={tr.buffer_episodes}: expected >= train.tasks_per_epoch={tr.tasks_per_epoch} "
                "(the replay must hold one epoch's episodes)"
            )
        facts = env_facts(self.env.name)
        order = facts.group_order if self.env.group == "declared" else 1
        if enc.num_clusters % order:
            raise ConfigError(
                f"encoder.num_clusters={enc.num_clusters}: expected a multiple of |G|={order}, the order of "
                f"{self.env.name}'s symmetry group (each orbit of clusters has |G| members)"
            )
        if self.env.group == "declared" and order > 1 and enc.latent_dim != facts.parameter_dim:
            raise ConfigError(
                f"encoder.latent_dim={enc.latent_dim}: expected {facts.parameter_dim}, the dimension of "
                f"{self.env.name}'s task parameter (the latent transforms like it)"
            )
        if facts.nonstationary and enc.decode in ("episode", "trajectory", "mixed") and tr.algorithm == "stable":
            raise ConfigError(
                f"encoder.decode={enc.decode!r} assumes one task per episode, but env.name={self.env.name!r} "
                "changes the task inside it: use 'segment', 'window' or 'last'"
            )
        if tr.start_range > 0 and not facts.toy:
            raise ConfigError(
                f"train.start_range={tr.start_range}: spread starts exist for the toy envs only, "
                f"not env.name={self.env.name!r}; use 0"
            )
        if tr.algorithm == "stable" and tr.policy_input not in ("sample", "oracle"):
            for key, value, off in (
                ("sac.critic_channel_power", self.sac.critic_channel_power, 0.0),
                ("sac.critic_per_channel", self.sac.critic_per_channel, False),
            ):
                if value != off:
                    raise ConfigError(
                        f"{key}={value!r}: expected {off!r} with train.policy_input={tr.policy_input!r}; "
                        "the task channel it reads is the one-hot of the 'sample' and 'oracle' encodings"
                    )
        if tr.policy_input == "oracle" and enc.num_channels < facts.num_families:
            raise ConfigError(
                f"encoder.num_channels={enc.num_channels}: train.policy_input='oracle' encodes the task family as "
                f"the channel, and {self.env.name} has {facts.num_families} families"
            )


#: (low, high, low excluded, high excluded) of every numeric field: validate() checks them all
RANGES: dict[str, tuple[float, float, bool, bool]] = {
    "env.num_train_tasks": (1, 10**6, False, False),
    "env.num_test_tasks": (1, 10**5, False, False),
    "env.num_ood_tasks": (1, 10**5, False, False),
    "env.horizon": (0, 10**6, False, False),
    "encoder.window": (1, 4096, False, False),
    "encoder.times_per_episode": (1, 10**4, False, False),
    "encoder.hidden": (1, 65536, False, False),
    "encoder.input_layers": (0, 16, False, False),
    "encoder.state_input_scale": (0, 1e6, True, False),
    "encoder.reward_input_scale": (0, 1e6, True, False),
    "encoder.reward_change_scale": (0, 1e6, False, False),
    "encoder.reward_gradient_scale": (0, 1e6, False, False),
    "encoder.reward_slope_scale": (0, 1e6, False, False),
    "encoder.reward_slope_min_step": (0, 1e6, True, False),
    "encoder.num_channels": (1, 64, False, False),
    "encoder.num_clusters": (1, 1024, False, False),
    "encoder.latent_dim": (1, 64, False, False),
    "encoder.decoder_hidden": (1, 65536, False, False),
    "encoder.lr": (0, 1, True, False),
    "encoder.lr_decay": (0, 1, True, False),
    "encoder.batch_size": (1, 10**6, False, False),
    "encoder.alpha_kl": (0, 1e6, False, False),
    "encoder.beta_kl": (0, 1e6, False, False),
    "encoder.channel_balance": (0, 1e6, False, False),
    "encoder.prior_sigma": (0, 1e6, True, False),
    "encoder.prior_range": (0, 1e6, False, False),
    "encoder.reward_loss_scale": (0, 1e6, True, False),
    "encoder.state_loss_weight": (0, 1e6, False, False),
    "sac.hidden": (1, 65536, False, False),
    "sac.layers": (1, 64, False, False),
    "sac.lr": (0, 1, True, False),
    "sac.batch_size": (1, 10**6, False, False),
    "sac.gamma": (0, 1, True, True),
    "sac.tau": (0, 1, True, False),
    "sac.reward_scale": (0, 1e6, True, False),
    "sac.critic_channel_power": (0, 4, False, False),
    "sac.target_entropy_factor": (-100, 100, False, False),
    "sac.init_alpha": (0, 1e6, True, False),
    "pearl.latent_dim": (1, 64, False, False),
    "pearl.hidden": (1, 65536, False, False),
    "pearl.layers": (1, 64, False, False),
    "pearl.lr": (0, 1, True, False),
    "pearl.kl_weight": (0, 1e6, False, False),
    "pearl.meta_batch": (1, 10**4, False, False),
    "pearl.context_size": (1, 10**6, False, False),
    "pearl.posterior_fraction": (0, 1, False, False),
    "pearl.exploration_episodes": (0, 100, False, False),
    "train.epochs": (1, 10**7, False, False),
    "train.tasks_per_epoch": (1, 10**5, False, False),
    "train.initial_epochs": (0, 10**6, False, False),
    "train.probe_steps": (0, 10**6, False, False),
    "train.start_range": (0, 1e6, False, False),
    "train.recon_steps": (0, 10**7, False, False),
    "train.initial_recon_steps": (0, 10**7, False, False),
    "train.encoder_epochs": (0, 10**7, False, False),
    "train.policy_steps": (0, 10**7, False, False),
    "train.oracle_scale": (0, 1e6, True, False),
    "train.latent_noise": (0, 1e3, False, False),
    "train.eval_latent_noise": (-1, 1e3, False, False),
    "train.component_temperature": (0, 1e3, True, False),
    "train.grid_resolution": (1, 1024, False, False),
    "train.grid_range": (0, 1e6, True, False),
    "train.grid_smoothing": (0, 1e3, False, False),
    "train.buffer_episodes": (1, 10**7, False, False),
    "train.eval_interval": (1, 10**6, False, False),
    "train.checkpoint_interval": (1, 10**6, False, False),
    "train.seed": (0, 2**32 - 1, False, False),
    "train.threads": (0, 1024, False, False),
    "train.parallel_share": (0, 1, False, False),
}


def _coerce(key: str, value: Any, typ: type) -> Any:
    if get_origin(typ) is not None:
        typ = get_args(typ)[0]
    if typ is bool:
        if isinstance(value, bool):
            return value
        if isinstance(value, str) and value.lower() in ("true", "false", "1", "0", "yes", "no"):
            return value.lower() in ("true", "1", "yes")
        raise ConfigError(f"{key}={value!r}: expected a boolean (true/false)")
    if typ is int:
        if isinstance(value, bool):
            raise ConfigError(f"{key}={value!r}: expected an integer")
        try:
            as_float = float(value)
        except (TypeError, ValueError):
            raise ConfigError(f"{key}={value!r}: expected an integer") from None
        if not as_float.is_integer():
            raise ConfigError(f"{key}={value!r}: expected an integer")
        return int(as_float)
    if typ is float:
        if isinstance(value, bool):
            raise ConfigError(f"{key}={value!r}: expected a number")
        try:
            return float(value)
        except (TypeError, ValueError):
            raise ConfigError(f"{key}={value!r}: expected a number") from None
    if typ is str:
        if not isinstance(value, str):
            raise ConfigError(f"{key}={value!r}: expected a string")
        return value
    return value


def apply_overrides(cfg: ExperimentConfig, overrides: dict[str, Any]) -> ExperimentConfig:
    """Set dotted keys (``sac.hidden``) with type coercion; unknown keys raise ConfigError."""
    sections = {f.name: getattr(cfg, f.name) for f in dataclasses.fields(cfg)}
    for key, value in overrides.items():
        parts = key.split(".")
        if len(parts) != 2 or parts[0] not in sections:
            raise ConfigError(
                f"unknown config key {key!r}: expected <section>.<field> with section in {list(sections)}"
            )
        section = sections[parts[0]]
        hints = get_type_hints(type(section))
        if parts[1] not in hints:
            raise ConfigError(f"unknown config key {key!r}: section {parts[0]!r} has fields {sorted(hints)}")
        setattr(section, parts[1], _coerce(key, value, hints[parts[1]]))
    return cfg


def flatten(d: dict, prefix: str = "") -> dict[str, Any]:
    out = {}
    for k, v in d.items():
        if isinstance(v, dict):
            out.update(flatten(v, f"{prefix}{k}."))
        else:
            out[f"{prefix}{k}"] = v
    return out


def read_yaml(path: str | Path, what: str):
    """The YAML document at ``path``; ConfigError naming the file (and line) if it is missing or malformed."""
    path = Path(path)
    if not path.is_file():
        raise ConfigError(f"{what} {path}: no such file")
    try:
        return yaml.safe_load(path.read_text())
    except yaml.YAMLError as err:
        mark = getattr(err, "problem_mark", None)
        where = f", line {mark.line + 1}" if mark is not None else ""
        problem = getattr(err, "problem", None) or type(err).__name__
        raise ConfigError(f"{what} {path}{where}: malformed YAML ({problem})") from None
    except UnicodeDecodeError:
        raise ConfigError(f"{what} {path}: not a text file") from None


def load_preset(name_or_path: str) -> ExperimentConfig:
    """A shipped preset by name, or a preset YAML file. A preset may name another in ``extends:``;
    its keys apply first and the extending preset's on top, so a variant states only what differs."""
    return apply_overrides(ExperimentConfig(), _preset_keys(name_or_path, ()))


def _preset_keys(name_or_path: str, chain: tuple[Path, ...], relative_to: Path | None = None) -> dict[str, Any]:
    path = Path(name_or_path)
    if not path.suffix:
        path = PRESET_DIR / f"{name_or_path}.yaml"
    elif relative_to is not None and not path.is_absolute():
        path = relative_to / path
    if not path.exists():
        known = sorted(p.stem for p in PRESET_DIR.glob("*.yaml"))
        raise ConfigError(f"preset {name_or_path!r} not found: expected a YAML path or one of {known}")
    if path.resolve() in chain:
        raise ConfigError(f"preset {path}: extends itself through {[str(p) for p in chain]}")
    data = read_yaml(path, "preset") or {}
    if not isinstance(data, dict):
        raise ConfigError(f"preset {path}: expected a mapping of sections")
    base = data.pop("extends", None)
    if base is None:
        return flatten(data)
    if not isinstance(base, str):
        raise ConfigError(f"preset {path}: extends={base!r}: expected a preset name or a YAML path")
    return {**_preset_keys(base, (*chain, path.resolve()), path.parent), **flatten(data)}


#: keys whose default changed after run directories were written: a saved config without the key
#: was trained with the old value, so resuming or evaluating it must keep that value
CHANGED_DEFAULTS = {
    "train.sample_confidence": False,
    "train.grid_smoothing": 0.0,
    "encoder.reward_gradient_scale": 0.0,
    "train.initial_recon_steps": 0,
}


def config_from_dict(data: dict) -> ExperimentConfig:
    """A saved run config (config.yaml) -> the config that run was trained with."""
    flat = flatten(data)
    # a run trained on a GPU is still read (evaluated, reported, resumed with another device) here
    return apply_overrides(ExperimentConfig(), {**CHANGED_DEFAULTS, **flat}).validate(check_device=False)


def load_run_config(run_dir: str | Path) -> ExperimentConfig:
    """The config a run directory was trained with (its config.yaml)."""
    data = read_yaml(Path(run_dir) / "config.yaml", "run config")
    if not isinstance(data, dict):
        raise ConfigError(f"run config {Path(run_dir) / 'config.yaml'}: expected a mapping of sections")
    return config_from_dict(data)


def parse_overrides(items: list[str]) -> dict[str, str]:
    out = {}
    for item in items:
        if "=" not in item:
            raise ConfigError(f"override {item!r}: expected key=value")
        k, v = item.split("=", 1)
        try:
            out[k.strip()] = yaml.safe_load(v) if v.strip() else v
        except yaml.YAMLError:
            raise ConfigError(f"override {item!r}: the value is not a valid YAML scalar") from None
    return out
