"""End-to-end behaviour of the trainer on tiny budgets: resume, NaN handling, config errors."""

import json

import numpy as np
import pytest
import torch
import yaml

from stable_metarl.algorithms.runner import TrainingDiverged, load_experiment, train
from stable_metarl.algorithms.stable import StableExperiment, sac_batch
from stable_metarl.cli import main
from stable_metarl.config import PRESET_DIR, ConfigError, ExperimentConfig, apply_overrides, flatten, load_preset
from tiny_config import TINY, tiny_config


def tiny_cfg(**extra):
    return tiny_config(**extra)


def read_metrics(run_dir):
    rows = [json.loads(x) for x in (run_dir / "metrics.jsonl").read_text().splitlines()]
    return [{k: v for k, v in r.items() if not k.endswith("_s")} for r in rows]  # timings differ


def test_resume_matches_uninterrupted_run(tmp_path):
    full = train(tiny_cfg(), tmp_path / "full", progress=False)
    train(tiny_cfg(), tmp_path / "cut", progress=False, stop_after_epochs=2)  # "killed" after epoch 2
    assert len(read_metrics(tmp_path / "cut")) == 2
    train(None, tmp_path / "cut", resume=True, progress=False)
    assert read_metrics(tmp_path / "cut") == read_metrics(tmp_path / "full")
    assert full.summary["epochs"] == 4
    for name in ("config.yaml", "summary.json", "summary.md", "checkpoints/last.pt"):
        assert (tmp_path / "full" / name).exists()
    assert list((tmp_path / "full" / "tb").iterdir())


def test_nan_stops_with_message_and_keeps_checkpoint(tmp_path, monkeypatch):
    run = tmp_path / "nan"
    train(tiny_cfg(**{"train.epochs": 2}), run, progress=False)
    ckpt = run / "checkpoints" / "last.pt"
    before = ckpt.read_bytes()
    from stable_metarl.sac import losses

    real = losses.critic_loss

    def poisoned(*args):
        loss, stats = real(*args)
        return loss * float("nan"), stats

    monkeypatch.setattr("stable_metarl.sac.trainer.critic_loss", poisoned)
    cfg_path = run / "config.yaml"
    cfg_path.write_text(cfg_path.read_text().replace("epochs: 2", "epochs: 3"))
    with pytest.raises(
        TrainingDiverged,
        match=r"loss 'sac/critic_loss' is not finite .* in epoch 3; the last good checkpoint \(epoch 2\)",
    ):
        train(None, run, resume=True, progress=False)
    assert ckpt.read_bytes() == before
    state = torch.load(ckpt, weights_only=True)
    assert state["counters"]["epoch"] == 2


def test_bad_config_gives_one_line_error(capsys):
    with pytest.raises(ConfigError, match=r"unknown config key 'sac.hiddn'"):
        apply_overrides(ExperimentConfig(), {"sac.hiddn": 3})
    with pytest.raises(ConfigError, match=r"sac.hidden='wide': expected an integer"):
        apply_overrides(ExperimentConfig(), {"sac.hidden": "wide"})
    with pytest.raises(ConfigError, match=r"train.relabel='sometimes': expected one of"):
        apply_overrides(ExperimentConfig(), {"train.relabel": "sometimes"}).validate()
    with pytest.raises(ConfigError, match=r"train.grid_smoothing=-1.0: expected a value in \[0, 1000\]"):
        apply_overrides(ExperimentConfig(), {"train.grid_smoothing": -1.0}).validate()
    with pytest.raises(ConfigError, match="symmetry_breaking"):
        StableExperiment(tiny_cfg(**{"train.policy_input": "belief"}))
    assert main(["train", "--preset", "toy1d", "sac.gamma=2"]) == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and "sac.gamma=2" in err


@pytest.mark.parametrize("group", ["declared", "trivial"])
def test_agent_leaves_origin_in_train_and_ood_tasks(group):
    """At x=0 with an empty context an exactly equivariant deterministic policy outputs 0 (SPEC §4);
    sampling the latent breaks the symmetry, so the agent moves in train and OOD tasks alike."""
    from stable_metarl.eval.evaluator import evaluate

    exp = StableExperiment(tiny_cfg(**{"env.group": group}))
    splits = {"train": exp.train_tasks[:4], **exp.eval_tasks}
    _, rollouts = evaluate(exp.agent, exp.env, splits, stochastic_first_action=False)
    for split in ("train", "test", "ood"):
        x = rollouts[split].next_obs[:, :20, 0].abs().amax(1)
        assert torch.all(x > 1e-3), (split, x)
    # the fixed point itself: the deterministic policy with a mirror-symmetric *belief* stays at 0
    if group == "declared":
        exp2 = StableExperiment(tiny_cfg(**{"train.policy_input": "belief", "train.symmetry_breaking": "none"}))
        _, ro = exp2.evaluate()
        assert torch.allclose(ro["test"].next_obs, torch.zeros_like(ro["test"].next_obs), atol=1e-6)
        exp3 = StableExperiment(
            tiny_cfg(**{"train.policy_input": "belief", "train.symmetry_breaking": "stochastic_first_action"})
        )
        _, ro = exp3.evaluate()
        assert torch.all(ro["ood"].next_obs[:, 0, 0].abs() > 0)


def test_checkpoint_round_trip_acts_identically(tmp_path):
    run = tmp_path / "rt"
    train(tiny_cfg(**{"train.epochs": 2}), run, progress=False)
    from stable_metarl.algorithms.runner import load_experiment

    a, b = load_experiment(run), load_experiment(run)
    torch.manual_seed(0)
    ra, _ = a.evaluate()
    torch.manual_seed(0)
    rb, _ = b.evaluate()
    assert ra == rb
    assert np.isfinite(ra["test"]["return"])


@pytest.mark.parametrize("actions", ["mean", "sample"])
def test_eval_actions_choose_the_policy_mean_or_a_sample(actions):
    """train.eval_actions: evaluation acts with the policy's mean at every step, or samples."""
    exp = StableExperiment(tiny_cfg(**{"train.eval_actions": actions}))
    _, rollouts = exp.evaluate()
    ro = rollouts["test"]
    B, H = ro.act.shape[:2]
    obs, enc = ro.obs.reshape(B * H, -1), ro.enc[:, :H].reshape(B * H, -1)  # enc[:, t]: before step t
    mean = exp.agent.act(obs, enc, deterministic=True).reshape(ro.act.shape)
    assert torch.allclose(ro.act, mean, atol=1e-6) == (actions == "mean")


def test_eval_command_samples_actions_on_request(tmp_path, capsys):
    run = tmp_path / "run"
    train(tiny_cfg(**{"train.epochs": 2}), run, progress=False)
    capsys.readouterr()
    protocols = []
    for flag in ([], ["--actions", "sample"]):
        assert main(["eval", str(run), *flag]) == 0
        protocols.append(json.loads(capsys.readouterr().out)["eval_actions"])
    assert protocols == ["mean", "sample"]  # the run's own protocol, then the one asked for
    assert load_experiment(run).cfg.train.eval_actions == "mean"  # the run itself is unchanged
    assert main(["eval", str(run), "--latent-noise", "0"]) == 0
    assert json.loads(capsys.readouterr().out)["eval_latent_noise"] == 0
    assert load_experiment(run).cfg.eval_latent_noise() == 1  # the training's, as saved
    assert main(["eval", str(run), "--latent-noise", "-0.5"]) == 2
    assert "train.eval_latent_noise=-0.5" in capsys.readouterr().err


def test_load_experiment_sets_evaluation_keys_alone(tmp_path):
    """A finished run evaluated on other numbers of tasks (drawn from its seed); keys that the
    checkpoint holds, and values out of range, are refused by name."""
    run = tmp_path / "run"
    train(tiny_cfg(**{"train.epochs": 1}), run, progress=False)
    own = load_experiment(run)
    more = load_experiment(run, evaluation={"env.num_test_tasks": 7, "env.num_ood_tasks": 5})
    assert [len(more.eval_tasks[s]) for s in ("test", "ood")] == [7, 5]
    _, rollouts = more.evaluate()
    assert rollouts["test"].act.shape[0] == 7
    assert own.cfg.env.num_test_tasks != 7  # the run itself is unchanged
    with pytest.raises(ConfigError, match="sac.hidden"):
        load_experiment(run, evaluation={"sac.hidden": 8})
    with pytest.raises(ConfigError, match="env.num_test_tasks"):
        load_experiment(run, evaluation={"env.num_test_tasks": 0})


def sampled_latents_and_component_means(ro, agent):
    """The z each step of an evaluation rollout read, and every component's mean there."""
    C = agent.spaces.num_channels
    n = agent.spaces.latent.dim
    return ro.enc[..., C : C + n], ro.component_means  # both (B, H + 1, ...): before step t


@pytest.mark.parametrize("noise", [0.0, 1.0])
def test_eval_latent_noise_sets_evaluations_z_alone(noise):
    """train.eval_latent_noise=0 evaluates with the sampled component's mean as z; 1 samples
    around it as training does; the experiment's own latent noise is unchanged afterwards."""
    exp = StableExperiment(tiny_cfg(**{"train.eval_latent_noise": noise}))
    _, rollouts = exp.evaluate()
    z, means = sampled_latents_and_component_means(rollouts["test"], exp.agent)
    nearest = (means - z[:, :, None]).abs().amax(-1).amin(-1)  # distance to the closest mean
    if noise == 0:
        assert nearest.max() < 1e-6
    else:
        assert nearest.max() > 1e-3
    assert exp.agent.task_rep.latent_noise == exp.cfg.train.latent_noise


def test_eval_latent_noise_leaves_training_unchanged(tmp_path):
    """Evaluation draws the same random numbers at any eval_latent_noise, so a run trains the
    same; only what its evaluations score differs."""
    base = read_metrics(train(tiny_cfg(), tmp_path / "a", progress=False).run_dir)
    other = read_metrics(train(tiny_cfg(**{"train.eval_latent_noise": 0}), tmp_path / "b", progress=False).run_dir)
    trained = [{k: v for k, v in r.items() if not k.startswith("eval/")} for r in base]
    assert trained == [{k: v for k, v in r.items() if not k.startswith("eval/")} for r in other]
    evals = [(r.get("eval/test_score"), o.get("eval/test_score")) for r, o in zip(base, other, strict=True)]
    assert any(a is not None and a != b for a, b in evals)


def test_eval_latent_noise_between_minus_one_and_zero_is_refused():
    with pytest.raises(ConfigError, match="train.eval_latent_noise=-0.5"):
        tiny_cfg(**{"train.eval_latent_noise": -0.5}).validate()
    cfg = tiny_cfg(**{"train.latent_noise": 0.5})
    assert cfg.eval_latent_noise() == 0.5  # -1: the training's
    assert tiny_cfg(**{"train.eval_latent_noise": 0}).eval_latent_noise() == 0


@pytest.mark.parametrize("context", ["episode", "window"])
def test_relabeled_encodings_match_those_seen_while_acting(context):
    """Relabeling must reproduce, step for step, the encoding the collector computed online
    (same encoder, same per-episode noise, same reward changes): no shift across time or
    episode boundaries."""
    from stable_metarl.collection import rollout

    exp = StableExperiment(tiny_cfg(**{"encoder.context": context, "encoder.reward_change_scale": 5.0}))
    tasks = exp.train_tasks[:4]
    ro = rollout(exp.agent, exp.agent.belief(exp.collector_env), exp.collector_env, tasks, deterministic=False)
    exp.replay.add(ro.obs, ro.act, ro.rew, ro.next_obs, torch.arange(4), torch.zeros_like(ro.enc), ro.noise)
    exp.relabel()
    assert torch.allclose(exp.replay.enc[:4], ro.enc, atol=1e-5)


@pytest.mark.parametrize("context", ["episode", "window"])
def test_relabel_per_batch_gives_sac_the_encodings_the_buffer_relabel_stores(context):
    """The encoder is fixed during the SAC steps, so encoding each batch on the fly (TIGR) gives
    the encodings the buffer relabel stored, batch for batch (on full Toy1D runs rounding
    differences appear after two SAC epochs, from the GRU's other batch sizes). Encodings kept
    from collection ("none") are older and must differ: the control that shows the test can fail."""
    cfg = tiny_cfg(**{"encoder.context": context, "train.recon_steps": 10, "train.relabel": "none"})
    exp = StableExperiment(cfg)
    for _ in range(3):
        exp.run_epoch()

    def batch(on_the_fly: bool):
        torch.manual_seed(7)  # the same rows and times each time
        return sac_batch(exp.agent, exp.replay, 64, encode_on_the_fly=on_the_fly)

    as_collected, on_the_fly = batch(False), batch(True)
    exp.relabel()
    relabeled = batch(False)
    assert torch.equal(on_the_fly.obs, relabeled.obs)
    assert torch.allclose(on_the_fly.enc, relabeled.enc, atol=1e-6)
    assert torch.allclose(on_the_fly.next_enc, relabeled.next_enc, atol=1e-6)
    assert not torch.allclose(as_collected.enc, relabeled.enc, atol=1e-3)


def test_relabel_per_batch_trains_exactly_like_relabeling_the_buffer(tmp_path):
    """End to end, on a short run every metric agrees bit for bit; "none" must differ (the control)."""
    runs = {}
    for mode in ("buffer", "batch", "none"):
        train(tiny_cfg(**{"train.relabel": mode, "train.epochs": 3}), tmp_path / mode, progress=False)
        runs[mode] = read_metrics(tmp_path / mode)  # every loss, return and evaluation, without timings
    assert runs["batch"] == runs["buffer"]
    assert runs["none"] != runs["buffer"]


def test_relabel_none_gives_sac_the_encodings_computed_while_collecting():
    exp = StableExperiment(tiny_cfg(**{"train.relabel": "none", "train.recon_steps": 10}))
    for _ in range(3):
        exp.run_epoch()
    stored = exp.replay.enc[: exp.replay.size].clone()
    torch.manual_seed(1)
    rows, times = exp.replay.sample_index(exp.cfg.sac.batch_size)
    torch.manual_seed(1)
    batch = exp.sac_batch()
    assert torch.equal(batch.enc, stored[rows, times]) and torch.equal(batch.next_enc, stored[rows, times + 1])
    exp.relabel()  # what "buffer" would have given SAC instead
    # every epoch's episodes were encoded before that epoch's ELBO steps moved the encoder
    for epoch in range(3):
        old, new = stored[4 * epoch : 4 * epoch + 4], exp.replay.enc[4 * epoch : 4 * epoch + 4]
        assert not torch.allclose(old, new, atol=1e-3), f"epoch {epoch}"


def test_persistent_warmup_holds_one_action_per_episode():
    exp = StableExperiment(
        tiny_cfg(**{"train.warmup_actions": "persistent", "train.initial_epochs": 2, "train.epochs": 3})
    )
    for epoch in range(3):
        exp.run_epoch()
        act = exp.replay.act[epoch * 4 : (epoch + 1) * 4]  # this epoch's 4 episodes
        held = torch.allclose(act, act[:, :1].expand_as(act))
        assert held == (epoch < 2), f"epoch {epoch}"
    first = exp.replay.act[:8, 0, 0]
    assert first.abs().max() <= 1 and first.std() > 0.1  # uniform in [-1, 1], not all equal
    assert exp.sac_updates == 2 * 5  # updates start with the last warm-up epoch


@pytest.mark.parametrize("env,group", [("toy1d", "declared"), ("toy2d-c4", "declared"), ("toy1d", "trivial")])
def test_probe_steps_take_full_steps_along_the_orbit_of_the_first_action_axis(env, group):
    cfg = tiny_cfg(**{"env.name": env, "env.group": group, "train.probe_steps": 2, "train.initial_epochs": 1})
    cfg.encoder.latent_dim = 2 if env == "toy2d-c4" else 1
    exp = StableExperiment(cfg)
    exp.run_epoch()  # warm-up: held actions, no probe
    assert not torch.allclose(exp.replay.act[:4, :2].abs(), torch.ones(1))
    torch.manual_seed(3)
    exp.run_epoch()
    act = exp.replay.act[4:8]  # the policy's episodes
    orbit = torch.as_tensor(exp.agent.spaces.action.matrices, dtype=torch.float32)[:, :, 0]
    for episode in act:
        assert torch.equal(episode[0], episode[1]), "one probe per episode, held for its probe steps"
        assert (episode[0] - orbit).abs().sum(-1).min() == 0, "a probe is an image of the first axis"
        assert not torch.equal(episode[2], episode[0]), "the policy acts after the probe"
    probes = {tuple(e[0].tolist()) for e in act}
    if group == "trivial":
        assert probes == {tuple(orbit[0].tolist())}  # the identity only: always the same probe
    results, rollouts = exp.evaluate()
    for ro in rollouts.values():
        assert torch.all((ro.act[:, 0] - orbit[:, None]).abs().sum(-1).min(0).values == 0)


def test_probe_actions_cover_the_orbit_uniformly():
    from stable_metarl.collection.collector import probe_actions

    exp = StableExperiment(tiny_cfg(**{"env.name": "toy2d-c4", "encoder.latent_dim": 2}))
    torch.manual_seed(0)
    probes = probe_actions(exp.agent.spaces.action, 4000)
    values, counts = torch.unique(probes, dim=0, return_counts=True)
    assert len(values) == 4 and torch.all(values.abs().sum(-1) == 1)  # the four axis directions
    assert counts.min() > 850 and counts.max() < 1150


def test_encoder_freezes_after_encoder_epochs_and_its_encodings_stay_valid():
    exp = StableExperiment(tiny_cfg(**{"train.encoder_epochs": 2, "train.epochs": 4}))
    exp.run_epoch()
    exp.run_epoch()
    frozen = [p.detach().clone() for p in exp.agent.encoder.parameters()]
    for _ in range(2):
        exp.run_epoch()
    assert all(torch.equal(a, b) for a, b in zip(frozen, exp.agent.encoder.parameters(), strict=True))
    # the stored encodings of every episode, old and new, are what the frozen encoder computes
    stored = exp.replay.enc[: exp.replay.size].clone()
    exp.relabel()
    assert torch.allclose(stored, exp.replay.enc[: exp.replay.size], atol=1e-5)
    assert exp.sac_updates == 4 * 5  # SAC keeps training


def test_initial_recon_steps_pretrain_the_encoder_once_before_the_first_update():
    exp = StableExperiment(tiny_cfg(**{"train.initial_recon_steps": 7, "train.epochs": 4, "train.initial_epochs": 2}))
    calls = []
    real = exp.elbo.step
    exp.elbo.step = lambda replay: calls.append(exp.epoch) or real(replay)
    for _ in range(4):
        exp.run_epoch()
    per_epoch = [calls.count(e) for e in range(4)]
    first = exp.cfg.train.initial_epochs - 1
    R = exp.cfg.train.recon_steps
    assert per_epoch == [0] * first + [R + 7] + [R] * (3 - first)
    with pytest.raises(ConfigError, match="train.initial_recon_steps"):
        StableExperiment(tiny_cfg(**{"train.initial_recon_steps": -1}))


def test_encoder_lr_decays_geometrically_to_its_fraction_at_the_last_epoch():
    exp = StableExperiment(tiny_cfg(**{"train.epochs": 5, "train.initial_epochs": 1, "encoder.lr_decay": 0.01}))
    lr0 = exp.cfg.encoder.lr
    seen = []
    real = exp.elbo.step
    exp.elbo.step = lambda replay: seen.append((exp.epoch, exp.elbo.opt.param_groups[0]["lr"])) or real(replay)
    for _ in range(5):
        exp.run_epoch()
    per_epoch = dict(seen)
    assert sorted(per_epoch) == [0, 1, 2, 3, 4]
    for epoch, lr in per_epoch.items():
        assert lr == pytest.approx(lr0 * 0.01 ** (epoch / 4), rel=1e-12)
    assert per_epoch[4] == pytest.approx(lr0 / 100)
    # the default keeps the lr constant
    const = StableExperiment(tiny_cfg(**{"train.epochs": 3}))
    const.run_epoch()
    const.run_epoch()
    assert const.elbo.opt.param_groups[0]["lr"] == const.cfg.encoder.lr


def test_run_saved_before_a_default_changed_still_loads(tmp_path):
    cfg = tiny_cfg(**{"train.sample_confidence": False, "train.epochs": 1})
    train(cfg, tmp_path / "old", progress=False)
    saved = yaml.safe_load((tmp_path / "old" / "config.yaml").read_text())
    del saved["train"]["sample_confidence"]  # as written before the key existed
    (tmp_path / "old" / "config.yaml").write_text(yaml.safe_dump(saved))
    exp = load_experiment(tmp_path / "old")
    assert exp.cfg.train.sample_confidence is False
    assert ExperimentConfig().train.sample_confidence is True


def test_spread_starts_apply_to_training_episodes_only():
    exp = StableExperiment(tiny_cfg(**{"train.start_range": 3.0, "train.epochs": 2}))
    exp.run_epoch()
    x0 = exp.replay.obs[:4, 0, 0]
    assert x0.abs().max() <= 3.0 and x0.std() > 0.3  # spread over [-3, 3], not all at 0
    _, rollouts = exp.evaluate()
    assert torch.equal(rollouts["test"].obs[:, 0], torch.zeros_like(rollouts["test"].obs[:, 0]))
    with pytest.raises(ConfigError, match="train.start_range"):
        StableExperiment(tiny_cfg(**{"train.start_range": -1.0}))


def test_replay_keeps_which_task_of_a_schedule_was_active():
    exp = StableExperiment(tiny_cfg(**{"env.name": "toy1d-nonstationary", "encoder.decode": "segment"}))
    exp.run_epoch()  # collection, then ELBO steps that decode within segments
    steps = torch.arange(exp.replay.horizon)
    assert torch.equal(exp.replay.segment[: exp.replay.size], (steps // exp.env.period).expand(exp.replay.size, -1))
    for decode in ("trajectory", "mixed"):  # both decode steps of another task's segment
        with pytest.raises(ConfigError, match="use 'segment', 'window' or 'last'"):
            StableExperiment(tiny_cfg(**{"env.name": "toy1d-nonstationary", "encoder.decode": decode}))


@pytest.mark.parametrize(
    "env_name, latent", [("toy1d", 1), ("toy2d-c4", 2), ("toy1d-nonstationary", 1), ("toy1d-multi", 1)]
)
def test_report_writes_figures_and_summary(tmp_path, monkeypatch, env_name, latent):
    from stable_metarl.viz import plots
    from stable_metarl.viz.report import write_report

    run = tmp_path / "run"
    extra = {"encoder.decode": "window"} if env_name == "toy1d-nonstationary" else {}  # goals change mid-episode
    cfg = tiny_cfg(**{"train.epochs": 2, "env.name": env_name, "encoder.latent_dim": latent, **extra})
    train(cfg, run, progress=False)
    planar = []
    real = plots._paths_in_plane
    monkeypatch.setattr(plots, "_paths_in_plane", lambda *a: planar.append(a[0]) or real(*a))  # which plot ran
    out = write_report([run], tmp_path / "report")
    assert bool(planar) == (env_name == "toy2d-c4")  # a planar env gets its paths in the plane
    md = (out / "report.md").read_text()
    for name in ("score_vs_epoch", "score_vs_env_steps", "positions_vs_goals", "encoding"):
        png = out / f"{name}.png"
        assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and png.stat().st_size > 5000
        assert f"({name}.png)" in md
    assert "| run | env | method |" in md and f"| run | {env_name} | STABLE | 0 |" in md


@pytest.mark.filterwarnings("ignore::UserWarning")
@pytest.mark.parametrize("env_name, latent", [("ant-goal", 2), ("cheetah-vel", 1)])
def test_one_epoch_on_mujoco(env_name, latent):
    cfg = tiny_cfg(
        **{
            "env.name": env_name,
            "encoder.latent_dim": latent,
            "train.epochs": 1,
            "train.tasks_per_epoch": 2,
            "env.num_test_tasks": 2,
            "env.num_ood_tasks": 2,
            "encoder.num_clusters": 8 if env_name == "ant-goal" else 4,
        }
    )
    exp = StableExperiment(cfg)
    record = exp.run_epoch()
    assert np.isfinite(record["eval/test_return"]) and exp.env_steps == 2 * exp.replay.horizon
    assert exp.agent.spaces.group.order == (8 if env_name == "ant-goal" else 1)


def test_oracle_encodings_are_the_true_task_and_survive_relabeling():
    exp = StableExperiment(tiny_cfg(**{"train.policy_input": "oracle", "train.symmetry_breaking": "none"}))
    exp.run_epoch()
    n = exp.replay.size
    goals = torch.tensor([exp.train_tasks[i].target[0] for i in exp.replay.task_id[:n]], dtype=torch.float32)
    expected = torch.stack([torch.ones(n), 0.2 * goals], -1)[:, None].expand(n, exp.replay.horizon + 1, 2)
    assert torch.allclose(exp.replay.enc[:n], expected)
    exp.relabel()
    assert torch.allclose(exp.replay.enc[:n], expected)


def test_oracle_trains_no_encoder_but_its_policy():
    """The oracle acts on the true task, so ELBO steps would only cost time (42 % of a run)."""
    exp = StableExperiment(
        tiny_cfg(**{"train.policy_input": "oracle", "train.symmetry_breaking": "none", "train.initial_recon_steps": 5})
    )
    calls = []
    real = exp.elbo.step
    exp.elbo.step = lambda replay: calls.append(exp.epoch) or real(replay)
    before = [p.detach().clone() for p in exp.agent.encoder.parameters()]
    policy_before = [p.detach().clone() for p in exp.agent.policy.parameters()]
    for _ in range(3):
        record = exp.run_epoch()
    assert calls == [] and not any(k.startswith("elbo/") for k in record)
    assert all(torch.equal(a, b) for a, b in zip(before, exp.agent.encoder.parameters(), strict=True))
    assert not all(torch.equal(a, b) for a, b in zip(policy_before, exp.agent.policy.parameters(), strict=True))
    assert exp.sac_updates > 0 and np.isfinite(record["eval/test_score"])


@pytest.mark.parametrize("preset", sorted(p.stem for p in PRESET_DIR.glob("*.yaml")))
def test_every_shipped_preset_loads_and_names_a_registered_env(preset):
    from stable_metarl.envs import ENV_IDS

    cfg = load_preset(preset)
    assert cfg.env.name in ENV_IDS


def test_a_preset_extends_another_and_overrides_what_it_states(tmp_path):
    base, dir_ = load_preset("cheetah_vel"), load_preset("cheetah_dir")
    assert (dir_.env.name, dir_.train.epochs) == ("cheetah-dir", 125)
    differ = {k for k, v in flatten(dir_.to_dict()).items() if flatten(base.to_dict())[k] != v}
    assert differ == {"env.name", "train.epochs"}  # everything else is cheetah-vel's
    # a path base resolves next to the extending file, and chains apply in order
    (tmp_path / "a.yaml").write_text("extends: toy1d\nsac:\n  hidden: 32\n  lr: 0.001\n")
    (tmp_path / "b.yaml").write_text("extends: a.yaml\nsac:\n  lr: 0.002\n")
    cfg = load_preset(str(tmp_path / "b.yaml"))
    assert (cfg.sac.hidden, cfg.sac.lr, cfg.env.name) == (32, 0.002, "toy1d")
    (tmp_path / "loop.yaml").write_text("extends: b.yaml\n")
    (tmp_path / "a.yaml").write_text("extends: loop.yaml\n")
    with pytest.raises(ConfigError, match="extends itself"):
        load_preset(str(tmp_path / "b.yaml"))
    (tmp_path / "c.yaml").write_text("extends: [toy1d]\n")
    with pytest.raises(ConfigError, match="extends="):
        load_preset(str(tmp_path / "c.yaml"))
    (tmp_path / "d.yaml").write_text("extends: no_such_preset\n")
    with pytest.raises(ConfigError, match="no_such_preset"):
        load_preset(str(tmp_path / "d.yaml"))


def test_demo_trains_both_agents_and_reports_them(tmp_path, capsys):
    overrides = [f"{k}={v}" for k, v in {**TINY, "train.epochs": 2, "train.initial_recon_steps": 2}.items()]
    assert main(["demo", "--run-dir", str(tmp_path), *overrides]) == 0
    out = capsys.readouterr().out
    for agent in ("stable", "trivial"):
        summary = json.loads((tmp_path / agent / "summary.json").read_text())
        assert summary["group"] == ("declared" if agent == "stable" else "trivial")
        assert f"| {agent} | {summary['test']['final_score']:.3f} | {summary['ood']['final_score']:.3f} |" in out
    report = (tmp_path / "report" / "report.md").read_text()
    assert "positions_vs_goals.png" in report and "positions_vs_goals_trivial.png" in report  # both agents' episodes
    assert (tmp_path / "report" / "positions_vs_goals_trivial.png").stat().st_size > 0


def test_summary_records_time_to_threshold_and_wall_clock(tmp_path):
    res = train(tiny_cfg(), tmp_path / "run", progress=False)
    metrics = [json.loads(x) for x in (tmp_path / "run" / "metrics.jsonl").read_text().splitlines()]
    walls = [m["wall_clock_s"] for m in metrics]
    assert walls == sorted(walls) and walls[0] > 0  # cumulative
    s = res.summary
    assert s["eval_env_steps"] == [m["env_steps"] for m in metrics if "eval/test_score" in m]
    for split in ("test", "ood"):
        scores = s[split]["scores"]
        for thr, hit in s[split]["time_to_threshold"].items():
            first = next((i for i, v in enumerate(scores) if v >= float(thr)), None)
            assert hit["env_steps"] == (None if first is None else s["eval_env_steps"][first])
    assert "first at:" in (tmp_path / "run" / "summary.md").read_text()
    assert "eval/test_side_prob_t5" in metrics[-1] and "eval/ood_goal_error_t20" in metrics[-1]  # Toy1D's probe


def test_critic_channel_power_reads_the_encodings_channel_and_pearl_ignores_it():
    """With sac.critic_channel_power > 0 a STABLE batch carries the task channel of each encoding
    (its one-hot), and an update weights the critic by it; PEARL's z names no channel."""
    cfg = tiny_config("toy1d_multi", **{"sac.critic_channel_power": 2.0})
    exp = StableExperiment(cfg)
    exp.collect()
    batch = sac_batch(exp.agent, exp.replay, 64, encode_on_the_fly=False)
    C = cfg.encoder.num_channels
    assert torch.equal(batch.channel, batch.enc[:, :C].argmax(-1))
    assert torch.allclose(batch.enc[:, :C].sum(-1), torch.ones(64))  # a one-hot: the channel is its index
    stats = exp.agent.sac.update(batch)
    assert np.isfinite(stats["sac/critic_loss"])
    unweighted = tiny_config("toy1d_multi")
    assert sac_batch(StableExperiment(unweighted).agent, exp.replay, 8, encode_on_the_fly=False).channel is None
    from stable_metarl.algorithms.pearl import PearlExperiment

    pearl = PearlExperiment(apply_overrides(cfg, {"train.algorithm": "pearl", "env.group": "trivial"}))
    assert pearl.agent.sac.critic_channel_power == 0.0


def test_critic_per_channel_trains_resumes_and_pearl_keeps_one(tmp_path):
    cfg = tiny_config("toy1d_multi", **{"sac.critic_per_channel": True, "train.epochs": 2})
    result = train(cfg, tmp_path / "run", progress=False)
    exp = load_experiment(result.run_dir)
    assert exp.agent.sac.critic.channels == cfg.encoder.num_channels == 2
    assert exp.agent.sac.target_critic.channels == 2
    assert np.isfinite(read_metrics(result.run_dir)[-1]["sac/critic_loss"])
    from stable_metarl.algorithms.pearl import PearlExperiment

    pearl = PearlExperiment(apply_overrides(cfg, {"train.algorithm": "pearl", "env.group": "trivial"}))
    assert pearl.agent.sac.critic.channels == 1
