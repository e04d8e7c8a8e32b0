"""The benchmark suite: methods x environments x seeds, resumable, aggregated (SPEC §6).

Every (env, method, seed) trains in its own run directory and, when done, writes one result file
``<results>/<env>/<method>/seed<S>.json``; a result on disk is never rerun, and a run killed
midway resumes from its checkpoint. ``aggregate`` turns the result files into suite.json (IQM
and 95 % stratified-bootstrap CIs over seeds and tasks, stability, wall clock) and
``stable_metarl.suite.results_markdown`` turns that into RESULTS.md.
"""

from __future__ import annotations

import json
import shutil
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from stable_metarl.algorithms.runner import load_experiment, train
from stable_metarl.config import (
    ExperimentConfig,
    PearlConfig,
    apply_overrides,
    config_from_dict,
    flatten,
    load_preset,
    load_run_config,
)
from stable_metarl.envs.task import Task
from stable_metarl.eval.channels import channel_probabilities
from stable_metarl.eval.metrics import (
    iqm,
)
from stable_metarl.eval.readaptation import compact_records, segment_readaptation, summarize_readaptation
from stable_metarl.suite.claims import claim_job, release_job
from stable_metarl.suite.coverage import PLANNED_SEEDS
from stable_metarl.utils.io import atomic_write_text, strict_dumps


@dataclass(frozen=True)
class Method:
    label: str
    overrides: dict = field(default_factory=dict)
    equivariant: bool = True  #: False: a non-equivariant baseline STABLE's OOD score must beat
    #: a method that computes what another does, up to float rounding (a test checks it): outside
    #: the plan, since its seeds would rerun that method's; the runs it has are still tabled
    same_training_as: str | None = None
    why_same: str = ""  #: why it computes the same, for RESULTS.md
    caveat: str = ""  #: what a reader must know to weigh this method's rows, printed under each table
    planned: bool = True  #: False: tabled where its runs exist, but the plan asks for no seeds of it

    @property
    def in_plan(self) -> bool:
        return self.planned and self.same_training_as is None


#: the cheetah presets' PEARL KL weight, named in PEARL's caveat
_CHEETAH_PEARL_KL = load_preset("cheetah_vel").pearl.kl_weight

METHODS: dict[str, Method] = {
    "stable": Method("STABLE (equivariant)"),
    "tigr": Method("TIGR/CEMRL-style (trivial group)", {"env.group": "trivial"}, equivariant=False),
    "pearl": Method(
        "PEARL",
        {"train.algorithm": "pearl", "env.group": "trivial"},
        equivariant=False,
        caveat=f"its KL weight (pearl.kl_weight={PearlConfig().kl_weight} on the toy envs, {_CHEETAH_PEARL_KL:g} "
        "in the cheetah presets) is not the reference's 0.1, which goes with rewards scaled by 5 where this SAC "
        "scales them by 0.1; Toy1D pilots picked the toy weight (benchmarks/archive/suite_pilots/README.md), and "
        "the cheetah weight restores the reference's balance of the encoder's critic loss and KL at those smaller "
        "rewards (docs/baselines.md). The rows with the reference's weight show what it costs",
    ),
    "pearl_reference_kl": Method(
        "PEARL, the reference's KL weight 0.1",
        {"train.algorithm": "pearl", "env.group": "trivial", "pearl.kl_weight": 0.1},
        equivariant=False,
        planned=False,
        caveat="the suite's PEARL until the weight was changed: its KL to N(0, I) outweighs the critic loss "
        "that trains the encoder 7-11x and keeps the posterior wide (benchmarks/probes/pearl_probe.py)",
    ),
    "oracle": Method(
        "Oracle SAC (true task, equivariant)", {"train.policy_input": "oracle", "train.symmetry_breaking": "none"}
    ),
    "abl_belief": Method(
        "ablation: belief policy input",
        {"train.policy_input": "belief", "train.symmetry_breaking": "stochastic_first_action"},
    ),
    "abl_grid": Method(
        "ablation: grid policy input",
        {"train.policy_input": "grid", "train.symmetry_breaking": "stochastic_first_action"},
    ),
    "abl_plain_policy": Method(
        "ablation: equivariant encoder, plain policy", {"sac.equivariant": False}, equivariant=False
    ),
    "abl_relabel_batch": Method(
        "ablation: relabel per SAC batch",
        {"train.relabel": "batch"},
        # tests/test_training.py::test_relabel_per_batch_trains_exactly_like_relabeling_the_buffer
        same_training_as="stable",
        why_same="the encoder is fixed during the SAC steps, so a batch encoded on the fly gets the encodings "
        "the buffer relabel stores (a test checks every metric of a short run; on full Toy1D runs the two "
        "agree for the first SAC epochs, then rounding differences grow)",
    ),
    "abl_relabel_none": Method("ablation: no relabeling (encodings from collection)", {"train.relabel": "none"}),
}

#: the methods the suite's plan runs on every env (the default of benchmarks/suite.py)
PLANNED_METHODS: list[str] = [name for name, m in METHODS.items() if m.in_plan]


def _stable_first(name: str) -> tuple[bool, bool]:
    """Sort key: STABLE, then what trains exactly as it does, then the rest."""
    return name != "stable", METHODS[name].same_training_as != "stable"


#: the methods whose trajectories and encodings show STABLE's inference (its encoder and an
#: equivariant policy acting on what it infers; the oracle is told the task), most like STABLE first
INFERRING_METHODS: list[str] = sorted(
    (name for name, m in METHODS.items() if m.equivariant and m.overrides.get("train.policy_input") != "oracle"),
    key=_stable_first,
)

#: suite env name -> preset
ENVS: dict[str, str] = {
    "toy1d": "toy1d",
    "toy2d": "toy2d_c4",
    "toy1d-multi": "toy1d_multi",
    "toy1d-nonstationary": "toy1d_nonstationary",
    "cheetah-vel": "cheetah_vel",
    "cheetah-dir": "cheetah_dir",
    "ant-goal": "ant_goal",
}


def job_config(env: str, method: str, seed: int, overrides: dict):
    if env not in ENVS:
        raise ValueError(f"env={env!r}: expected one of {sorted(ENVS)}")
    if method not in METHODS:
        raise ValueError(f"method={method!r}: expected one of {sorted(METHODS)}")
    cfg = load_preset(ENVS[env])
    cfg = apply_overrides(cfg, {**METHODS[method].overrides, **overrides, "train.seed": seed})
    return cfg.validate()


def result_path(results_dir: Path, env: str, method: str, seed: int) -> Path:
    return Path(results_dir) / env / method / f"seed{seed}.json"


#: keys that do not change what a run is: the thread count changes only float rounding (a Toy1D
#: seed's curves with 1 and 2 threads agree at the first evaluation and part after it)
_NOT_RESULT_KEYS = {"train.threads", "train.checkpoint_interval"}


#: keys read only by one policy input: a run with another cannot differ by them (so adding one,
#: such as train.grid_smoothing, leaves every other method's results valid)
_POLICY_INPUT_KEYS = {
    "grid": {"train.grid_resolution", "train.grid_range", "train.grid_smoothing"},
    "sample": {"train.channel_slots", "train.latent_noise", "train.eval_latent_noise"},
}


#: the STABLE encoder's keys that PEARL's own encoder reads (algorithms/pearl.py); it reads no other
_PEARL_READS = {"encoder.state_input_scale", "encoder.reward_input_scale"}


def _unread_keys(cfg: ExperimentConfig) -> set[str]:
    unread = set().union(*(keys for mode, keys in _POLICY_INPUT_KEYS.items() if cfg.train.policy_input != mode))
    keys = flatten(cfg.to_dict())
    if cfg.train.algorithm == "pearl":  # a changed STABLE encoder leaves PEARL's results valid
        unread |= {k for k in keys if k.startswith("encoder.")} - _PEARL_READS
        unread |= _POLICY_INPUT_KEYS["sample"]  # PEARL's policy reads its own z
        unread |= {"sac.critic_channel_power", "sac.critic_per_channel"}  # which names no task channel
    else:  # and a changed PEARL default leaves every other method's (only algorithms/pearl.py reads them)
        unread |= {k for k in keys if k.startswith("pearl.")}
    if not cfg.train.parallel_inference:  # a run in order never reads how the parallel one splits
        unread.add("train.parallel_share")
    return unread


def config_differences(have: ExperimentConfig, want: ExperimentConfig) -> dict:
    """{dotted key: (have, want)} for every config value that differs and that the run reads."""
    h, w = flatten(have.to_dict()), flatten(want.to_dict())
    same_kind = (have.train.policy_input, have.train.algorithm) == (want.train.policy_input, want.train.algorithm)
    skip = _NOT_RESULT_KEYS | (_unread_keys(want) if same_kind else set())
    return {k: (h.get(k), v) for k, v in w.items() if k not in skip and h.get(k) != v}


def check_stale(what: str, have: ExperimentConfig, cfg: ExperimentConfig) -> None:
    """Refuse to reuse a result or run made with another config (after a preset changed, say)."""
    differ = config_differences(have, cfg)
    if differ:
        raise ValueError(f"{what} was made with another config (it, job): {differ}; move it away to rerun the job")


def run_job(env: str, method: str, seed: int, *, results_dir: Path, runs_dir: Path, overrides: dict) -> dict:
    """Train (or resume) one job and write its result file; returns the result."""
    cfg = job_config(env, method, seed, overrides)
    run_dir = Path(runs_dir) / env / method / f"seed{seed}"
    ckpt = run_dir / "checkpoints" / "last.pt"
    if ckpt.exists() and (run_dir / "config.yaml").exists():
        check_stale(f"run {run_dir}", load_run_config(run_dir), cfg)
        res = train(None, run_dir, resume=True, progress=False)
    else:
        if run_dir.exists():  # a run that died before its first checkpoint
            shutil.rmtree(run_dir)
        res = train(cfg, run_dir, progress=False)
    exp = load_experiment(run_dir)
    final, rollouts = exp.evaluate()  # per-task scores of the final policy, for the CIs
    s = res.summary
    out = {
        "env": env,
        "method": method,
        "seed": seed,
        "overrides": {k: str(v) for k, v in overrides.items()},
        "wall_clock_s": s["wall_clock_s"],
        "env_steps": s.get("env_steps", 0),
        "eval_epochs": s["eval_epochs"],
        "eval_env_steps": s["eval_env_steps"],
        "eval_wall_clock_s": s["eval_wall_clock_s"],
        "run_dir": str(run_dir),
        "config": cfg.to_dict(),  # what a later suite run checks before reusing this result
    }
    for split in ("test", "ood"):
        out[split] = {
            "curve": s[split]["scores"],
            "final": s[split]["final_score"],
            "last_window": s[split]["last_window"],
            "stability": s[split]["stability"],
            "peak": s[split]["peak"],
            "task_scores": final[split]["scores"],
            "task_returns_mean": final[split]["return"],
            "task_returns": final[split]["returns"],
            "return_curve": s[split].get("returns", []),
            "time_to_threshold": s[split]["time_to_threshold"],
        }
        if "protocol_scores" in final[split]:
            out[f"{split}_protocol"] = {
                "curve": s[f"{split}_protocol"]["scores"],
                "final": s[f"{split}_protocol"]["final_score"],
                "last_window": s[f"{split}_protocol"]["last_window"],
                "stability": s[f"{split}_protocol"]["stability"],
                "task_scores": final[split]["protocol_scores"],
                "task_returns": final[split]["protocol_returns"],
                "return_curve": s[f"{split}_protocol"].get("returns", []),
            }
    families = {split: task_families(tasks) for split, tasks in exp.eval_tasks.items()}
    for split, names in families.items():
        if names is not None and len(set(names)) > 1:  # per-family tables need each task's family
            for key in (split, f"{split}_protocol"):
                if key in out:
                    out[key]["task_families"] = names
    if env == "toy1d-nonstationary":
        episodes = {
            split: compact_records(segment_readaptation(ro, exp.eval_tasks[split], exp.env.base.step_size))
            for split, ro in rollouts.items()
        }
        out["readaptation"] = {split: summarize_readaptation(eps) for split, eps in episodes.items()}
        out["readaptation_episodes"] = episodes
    # the channel table reads the mixture's components: the oracle's and PEARL's beliefs have one
    if env == "toy1d-multi" and all(ro.posterior_probs.shape[-1] > 1 for ro in rollouts.values()):
        out["channels"] = {}
        for split, ro in rollouts.items():
            fams = np.array([t.family for t in exp.eval_tasks[split]])
            H = ro.posterior_probs.shape[1]
            table, sep = channel_probabilities(
                ro.posterior_probs.cpu().numpy(), fams, exp.cfg.encoder.num_channels, from_step=H // 2
            )
            out["channels"][split] = {"per_family": {str(k): v for k, v in table.items()}, "separation": sep}
    path = result_path(results_dir, env, method, seed)
    path.parent.mkdir(parents=True, exist_ok=True)
    atomic_write_text(path, strict_dumps(out, indent=2))
    return out


def task_families(tasks: list) -> list[str] | None:
    """Each evaluation task's family name; None for tasks that are schedules of several tasks."""
    if not all(isinstance(t, Task) for t in tasks):
        return None
    return [t.family_name for t in tasks]


def adopt_run(env: str, method: str, seed: int, source: Path, *, runs_dir: Path, overrides: dict) -> Path:
    """Reuse a finished run trained elsewhere (e.g. by a sweep) as this job's run.

    Only if its saved config equals the job's config key by key (the run is then the one the
    suite would train: training is deterministic on CPU); otherwise a ValueError names the keys
    that differ. The run directory is copied, so the source stays untouched.
    """
    source = Path(source)
    if not (source / "summary.json").exists():
        raise ValueError(f"adopt {source}: not a finished run (no summary.json)")
    differ = config_differences(load_run_config(source), job_config(env, method, seed, overrides))
    if differ:
        raise ValueError(f"adopt {source} as {env}/{method}/seed{seed}: config differs (run, job): {differ}")
    dest = Path(runs_dir) / env / method / f"seed{seed}"
    if dest.exists():
        raise ValueError(f"adopt {source}: {dest} exists already")
    shutil.copytree(source, dest)
    return dest


def run_suite(
    envs: list[str],
    methods: list[str],
    seeds: list[int] | None,
    *,
    results_dir: Path,
    runs_dir: Path,
    overrides: dict | None = None,
    shard: tuple[int, int] = (0, 1),
    log=print,
) -> list[dict]:
    """Run every missing job of this shard (jobs[k::n]); existing result files are skipped.
    ``seeds=None``: each env's planned seeds (0 .. PLANNED_SEEDS[env] - 1). A job claimed by
    another live worker is skipped (``stable_metarl.suite.claims``), so that several workers can
    run the same command, each taking the next free job, instead of splitting it by --shard.

    A result (or a killed run) made with another config than the job's raises ValueError
    naming the keys, so that a changed preset never mixes old and new runs in one table.
    """
    overrides = overrides or {}
    jobs = [(e, m, s) for e in envs for m in methods for s in (range(PLANNED_SEEDS[e]) if seeds is None else seeds)]
    for e, m, s in jobs:
        job_config(e, m, s, overrides)  # every bad name or override fails before any training
    k, n = shard
    done = []
    for e, m, s in jobs[k::n]:
        path = result_path(results_dir, e, m, s)
        if path.exists():
            saved = _saved_config(path, Path(runs_dir) / e / m / f"seed{s}")
            if saved is None:
                log(f"skip {e}/{m}/seed{s}: result on disk (made before results kept their config: unchecked)")
            else:
                check_stale(f"result {path}", saved, job_config(e, m, s, overrides))
                log(f"skip {e}/{m}/seed{s}: result on disk")
            continue
        claim = Path(runs_dir) / e / m / f"seed{s}.claim"
        if not claim_job(claim):
            log(f"skip {e}/{m}/seed{s}: another worker is running it")
            continue
        try:
            if path.exists():  # finished by another worker since this one looked
                log(f"skip {e}/{m}/seed{s}: result on disk")
                continue
            log(f"run  {e}/{m}/seed{s}")
            r = run_job(e, m, s, results_dir=results_dir, runs_dir=runs_dir, overrides=overrides)
        finally:
            release_job(claim)
        # the IQM too: one task whose oracle barely beats standing still can swing the mean by 40
        t, o = r["test"], r["ood"]
        log(
            f"done {e}/{m}/seed{s}: test {t['final']:.3f} (IQM {iqm(t['task_scores']):.3f})  "
            f"OOD {o['final']:.3f} (IQM {iqm(o['task_scores']):.3f})"
        )
        done.append(r)
    return done


def _saved_config(result: Path, run_dir: Path) -> ExperimentConfig | None:
    """The config a result was made with: kept in it, else its run's config.yaml. Read like a
    run's config.yaml, so keys added (or defaults changed) since then get the values it had."""
    saved = json.loads(result.read_text()).get("config")
    if saved is not None:
        return config_from_dict(saved)
    return load_run_config(run_dir) if (run_dir / "config.yaml").exists() else None
