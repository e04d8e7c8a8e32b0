import json
import random

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import stable_metarl  # noqa: F401  (registers the ids)
from stable_metarl.envs import ENV_IDS, NonStationaryEnv, Task, Toy1D, Toy1DMulti, Toy2D, check_symmetry, make_env

TOY = [n for n in ENV_IDS if not n.startswith(("cheetah", "ant"))]


@pytest.mark.parametrize("name", TOY)
def test_check_env_passes(name):
    env = gym.make(ENV_IDS[name]).unwrapped
    check_env(env, skip_render_check=True)


@pytest.mark.parametrize("name", TOY)
def test_symmetry_conformance_exact(name):
    env = make_env(name)
    report = check_symmetry(env, num_tasks=4, num_states=6)
    assert report.checks >= 4 * 6 * 2
    assert report.ok(0.0), report


def test_conformance_negative_control_detects_a_wrong_symmetry():
    env = Toy1D()
    sym = env.symmetry

    class Broken(Toy1D):
        @property
        def symmetry(self):  # forgets to mirror the goal
            return type(sym)(sym.group, sym.state_rep, sym.action_rep, lambda g, task: task)

    report = check_symmetry(Broken(), num_tasks=3, num_states=3)
    assert not report.ok(1e-6)


def rollout(env, task, policy):
    obs, _ = env.reset(options={"task": task})
    total, done = 0.0, False
    while not done:
        obs, r, term, trunc, _ = env.step(policy(obs))
        total += r
        done = term or trunc
    return total


@pytest.mark.parametrize("env", [Toy1D(), Toy2D("C4"), Toy2D("D4"), Toy1DMulti()], ids=["1d", "c4", "d4", "multi"])
def test_scripted_oracle_and_still_returns(env):
    for split in ("train", "test", "ood"):
        for task in env.sample_tasks(4, split, seed=3):
            oracle = rollout(env, task, lambda x, t=task: env.oracle_action(x, t))
            assert abs(oracle - env.oracle_return(task)) < 1e-9
            still = rollout(env, task, lambda x: np.zeros(env.dim))
            assert abs(still - env.still_return(task)) < 1e-9
            assert oracle > still or np.allclose(task.target, 0)


def test_toy1d_closed_forms_match_spec():
    env = Toy1D()
    task = Task(0, np.array([7.3]))
    assert env.oracle_return(task) == pytest.approx(-sum(max(7.3 - 0.2 * t, 0) for t in range(1, 201)))
    assert env.still_return(task) == pytest.approx(-200 * 7.3)


def test_toy1d_splits():
    env = Toy1D()
    train = np.array([t.target[0] for t in env.sample_tasks(500, "train", 0)])
    ood = np.array([t.target[0] for t in env.sample_tasks(500, "ood", 0)])
    assert np.all((train > 0) & (train <= 25)) and np.all((ood < 0) & (ood >= -25))
    test = np.array([t.target[0] for t in env.sample_tasks(500, "test", 0)])
    assert not np.allclose(test, train)


def test_toy2d_sectors():
    for sym, sector in (("C4", np.pi / 2), ("D4", np.pi / 4)):
        env = Toy2D(sym)
        ang = lambda ts: np.mod(np.array([np.arctan2(t.target[1], t.target[0]) for t in ts]), 2 * np.pi)  # noqa: E731
        train = ang(env.sample_tasks(300, "train", 1))
        ood = ang(env.sample_tasks(300, "ood", 1))
        assert np.all(train < sector) and np.all(ood >= sector)
        assert all(np.linalg.norm(t.target) <= 10 for t in env.sample_tasks(300, "ood", 1))


def test_sampling_is_seeded_and_leaves_global_rngs_alone():
    env = Toy1DMulti()
    np_state, py_state = np.random.get_state(), random.getstate()
    a = env.sample_tasks(20, "train", seed=11)
    b = env.sample_tasks(20, "train", seed=11)
    c = env.sample_tasks(20, "train", seed=12)
    assert a == b and a != c
    assert {t.family for t in a} == {0, 1}
    new_np = np.random.get_state()
    assert all(np.array_equal(x, y) for x, y in zip(np_state[1:2], new_np[1:2], strict=True))
    assert np_state[2:] == new_np[2:] and random.getstate() == py_state


def test_bad_input_is_rejected():
    env = Toy1D()
    with pytest.raises(ValueError, match="split='validation'"):
        env.sample_tasks(3, "validation", 0)
    with pytest.raises(ValueError, match="outside the goal family's range"):
        env.set_task(Task(0, np.array([30.0])))
    with pytest.raises(ValueError, match="families"):
        env.set_task(Task(1, np.array([0.5])))
    env.reset()
    with pytest.raises(ValueError, match=r"action has shape \(2,\), expected \(1,\)"):
        env.step(np.zeros(2))
    with pytest.raises(ValueError, match="unknown environment"):
        make_env("toy3d")
    batched = env.batched(4)
    with pytest.raises(ValueError, match="got 2 tasks"):
        batched.set_tasks(env.sample_tasks(2, "train", 0))


@pytest.mark.parametrize("env", [Toy1D(), Toy2D("D4"), Toy1DMulti()], ids=["1d", "d4", "multi"])
def test_batched_env_matches_single_env(env):
    tasks = env.sample_tasks(6, "test", 5)
    batched = env.batched(6)
    batched.set_tasks(tasks)
    xb = batched.reset()
    rng = np.random.default_rng(0)
    actions = rng.uniform(-1.3, 1.3, size=(env.horizon, 6, env.dim))
    rewards_b = []
    for t in range(env.horizon):
        xb, rb, trunc = batched.step(actions[t])
        rewards_b.append(rb)
    assert trunc
    for i, task in enumerate(tasks):
        env.reset(options={"task": task})
        for t in range(env.horizon):
            x, r, *_ = env.step(actions[t, i])
            assert r == rewards_b[t][i]
        assert np.array_equal(x, xb[i])


def test_nonstationary_time_and_position_modes():
    env = NonStationaryEnv(Toy1D(), mode="time", period=100, horizon=300)
    sched = env.sample_tasks(1, "train", 0)[0]
    assert len(sched.tasks) == 3
    obs, info = env.reset(options={"task": sched})
    seen = []
    for _ in range(300):
        obs, r, term, trunc, info = env.step(np.array([0.0]))
        seen.append(info["task_index"])
        assert r == pytest.approx(-abs(sched.tasks[info["task_index"]].target[0]))
    assert trunc and seen[99] == 0 and seen[100] == 1 and seen[200] == 2
    assert env.oracle_return(sched) > env.still_return(sched)
    # batched form switches identically
    b = env.batched(1)
    b.set_tasks([sched])
    b.reset()
    idx = []
    for _ in range(300):
        idx.append(int(b.active_task_index()[0]))
        b.step(np.zeros((1, 1)))
    assert idx == seen
    pos = NonStationaryEnv(Toy1D(), mode="position", distance=1.99, horizon=100)
    sched = pos.sample_tasks(1, "train", 0)[0]
    pos.reset(options={"task": sched})
    changes = [pos.step(np.array([1.0]))[4]["task_index"] for _ in range(25)]
    assert changes[9] == 0 and changes[10] == 1 and changes[20] == 2  # every ~2 units = 10 steps


MUJOCO = ["cheetah-vel", "cheetah-dir", "cheetah-multi", "ant-goal"]


@pytest.mark.filterwarnings("ignore::UserWarning")
@pytest.mark.parametrize("name", MUJOCO)
def test_mujoco_envs_check_env_and_conformance(name):
    env = make_env(name)
    check_env(env, skip_render_check=True)
    report = check_symmetry(env, num_tasks=3, num_states=5, warmup_steps=30)
    assert report.ok(1e-6), report
    assert env.symmetry.group.order == (8 if name == "ant-goal" else 1)


def _ant_with_generators(state_generators=None, action_generators=None):
    """AntGoal whose declared D4 action uses other generator matrices (a negative control)."""
    from stable_metarl.envs.mujoco_tasks import AntGoal
    from stable_metarl.symmetry import Representation

    class Altered(AntGoal):
        @property
        def symmetry(self):
            sym = AntGoal.symmetry.fget(self)
            g = sym.group
            states = [sym.state_rep.matrices[g.words.index((i,))] for i in range(g.num_generators)]
            actions = [sym.action_rep.matrices[g.words.index((i,))] for i in range(g.num_generators)]
            states = state_generators(states) if state_generators else states
            actions = action_generators(actions) if action_generators else actions
            return type(sym)(
                g,
                Representation.from_generators(g, states),
                Representation.from_generators(g, actions),
                sym.act_on_task,
                task_rep=sym.task_rep,
            )

    return Altered()


@pytest.mark.filterwarnings("ignore::UserWarning")
def test_ant_d4_negative_controls_and_ood_split():
    from stable_metarl.envs.mujoco_tasks import AntGoal

    def legs_unpermuted(states):  # turns the torso but forgets the legs
        turn = states[0].copy()
        turn[12:20, 12:20] = turn[26:34, 26:34] = np.eye(8)
        return [turn, states[1]]

    def hips_kept(states):  # a mirror that forgets a mirror reverses the hips' angles
        mirror = states[1].copy()
        for block in (slice(12, 20), slice(26, 34)):
            mirror[block, block] = np.abs(mirror[block, block])
        return [states[0], mirror]

    def spin_kept(states):  # a mirror that maps the angular velocity as a plain vector
        mirror = states[1].copy()
        mirror[23:26, 23:26] = -mirror[23:26, 23:26]
        return [states[0], mirror]

    def actions_hips_kept(actions):
        return [actions[0], np.abs(actions[1])]

    for altered in (
        _ant_with_generators(legs_unpermuted),
        _ant_with_generators(hips_kept, actions_hips_kept),
        _ant_with_generators(spin_kept),
    ):
        assert not check_symmetry(altered, num_tasks=2, num_states=3).ok(1e-3)
    env = AntGoal()
    ang = [np.mod(np.arctan2(t.target[1], t.target[0]), 2 * np.pi) for t in env.sample_tasks(100, "ood", 0)]
    assert min(ang) >= np.pi / 2
    with pytest.raises(ValueError, match="within radius 3"):
        env.set_task(Task(0, np.array([3.0, 3.0])))


@pytest.mark.filterwarnings("ignore::UserWarning")
def test_ant_contact_forces_follow_their_d4_action_and_the_reward_is_the_anchors():
    from stable_metarl.envs.mujoco_tasks import AntGoal

    env = AntGoal()
    sym, rep = env.symmetry, env.contact_force_rep()
    rng = np.random.default_rng(0)
    worst = worst_wrong = largest = 0.0
    torque_as_vector = rep.matrices.copy()  # negative control: torques mapped like forces
    for b in range(env.model.nbody):
        torque_as_vector[:, 6 * b : 6 * b + 3] *= np.linalg.det(sym.task_rep.matrices)[:, None, None]
    for k in range(4):
        env.set_task(env.sample_tasks(1, "train", k)[0])
        env.reset(seed=k)
        for _ in range(int(rng.integers(10, 40))):
            env.step(rng.uniform(-1, 1, 8))
        s, a = env.get_sim_state(), rng.uniform(-1, 1, 8)
        env.set_sim_state(s)
        _, r, *_ = env.step(a)
        f = env.data.cfrc_ext.ravel().copy()
        largest = max(largest, float(np.abs(f).max()))
        xy = env.data.qpos[:2]
        contact = 5e-4 * float(np.sum(np.clip(env.data.cfrc_ext, -1, 1) ** 2))
        assert r == pytest.approx(-np.abs(xy - env.task.target).sum() - 0.1 * np.sum(a**2) - contact, abs=1e-12)
        for g in range(sym.group.order):
            env.set_sim_state(sym.state_rep.matrices[g] @ s)
            env.step(sym.action_rep.matrices[g] @ a)
            worst = max(worst, float(np.abs(env.data.cfrc_ext.ravel() - rep.matrices[g] @ f).max()))
            worst_wrong = max(worst_wrong, float(np.abs(env.data.cfrc_ext.ravel() - torque_as_vector[g] @ f).max()))
    assert largest > 1.0  # the feet touch the floor: the check is not of zeros
    assert worst < 1e-8 and worst_wrong > 1e-3


@pytest.mark.filterwarnings("ignore::UserWarning")
def test_cheetah_multi_samples_every_family():
    tasks = make_env("cheetah-multi").sample_tasks(64, "train", 0)
    assert {t.family for t in tasks} == set(range(8))


@pytest.mark.filterwarnings("ignore::UserWarning")
@pytest.mark.parametrize("threads", [1, 2])
@pytest.mark.parametrize("name", MUJOCO)
def test_batched_mujoco_env_matches_a_loop_of_single_envs(name, threads):
    from stable_metarl.envs.looped import LoopedBatchEnv

    env = make_env(name)
    tasks = env.sample_tasks(3, "train", 4)  # cheetah-multi: three different families
    batch, loop = env.batched(3, threads=threads), LoopedBatchEnv(type(env), 3, horizon=env.horizon)
    assert batch.threads == threads
    for b in (batch, loop):
        b.set_tasks(tasks)
    assert np.array_equal(batch.reset(), loop.reset())
    actions = np.random.default_rng(1).uniform(-1, 1, (40, 3, env.action_space.shape[0]))
    rewards = []
    for a in actions:
        (ob, rb, tb), (ol, rl, tl) = batch.step(a), loop.step(a)
        assert np.array_equal(ob, ol) and tb == tl
        assert np.array_equal(rb, rl), (rb, rl)
        rewards.append(rb)
    assert np.ptp(np.array(rewards)) > 0.1  # the bodies moved: the check is not of a standing start
    # a second episode: resets reseed as the loop does
    assert np.array_equal(batch.reset(), loop.reset())
    batch.close()


@pytest.mark.filterwarnings("ignore::UserWarning")
def test_batched_mujoco_env_rejects_bad_input():
    env = make_env("cheetah-vel")
    with pytest.raises(ValueError, match="threads=0: expected an integer >= 1"):
        env.batched(2, threads=0)
    batch = env.batched(2, threads=1)
    with pytest.raises(ValueError, match="got 1 tasks for num_envs=2"):
        batch.set_tasks(env.sample_tasks(1, "train", 0))
    batch.set_tasks(env.sample_tasks(2, "train", 0))
    batch.reset()
    with pytest.raises(ValueError, match=r"actions have shape \(2, 5\), expected \(2, 6\)"):
        batch.step(np.zeros((2, 5)))


@pytest.mark.filterwarnings("ignore::UserWarning")
def test_mujoco_still_returns_by_simulation():
    vel = make_env("cheetah-vel")
    for task in vel.sample_tasks(3, "test", 0):
        # the cheetah settles and stands: -|0 - v*| per step, a little more while it settles
        assert vel.still_return(task) == pytest.approx(-200 * task.target[0], rel=0.02)
    ant = make_env("ant-goal")
    ant.reset(seed=5)
    before = ant.get_sim_state()
    task = ant.sample_tasks(1, "ood", 0)[0]
    still = ant.still_return(task)
    # from the noise-free pose the unpowered ant stays on the origin: -200 |goal|_1 and a little
    # contact cost, the same for every image of the goal under D4 (from a noisy reset it would
    # settle a few tenths off the origin, nearer one quadrant's goals)
    assert -200 * np.abs(task.target).sum() - 5.0 < still < -200 * np.abs(task.target).sum()
    assert ant.still_return(task) == still and np.array_equal(ant.get_sim_state(), before)  # cached, env untouched
    x, y = task.target
    for image in ([-x, y], [y, x], [-y, -x], [x, -y]):
        assert ant.still_return(Task(0, np.array(image), "goal")) == pytest.approx(still, abs=1e-6)


def test_cached_oracle_returns_interpolate_along_the_target(tmp_path):
    from stable_metarl.envs.mujoco_references import interpolated_oracle_return, oracle_curve

    path = tmp_path / "oracle.json"
    path.write_text('{"cheetah-vel": {"targets": [2.0, 0.0, 4.0], "returns": [-40.0, -10.0, -100.0]}}')
    assert oracle_curve("cheetah-vel", path)[0].tolist() == [0.0, 2.0, 4.0]
    assert interpolated_oracle_return("cheetah-vel", np.array([1.0]), path) == pytest.approx(-25.0)
    assert interpolated_oracle_return("cheetah-vel", np.array([5.0]), path) == pytest.approx(-100.0)
    assert interpolated_oracle_return("cheetah-dir", np.array([1.0]), path) is None
    with pytest.raises(ValueError, match="1-D target"):
        interpolated_oracle_return("cheetah-vel", np.array([1.0, 2.0]), path)


def test_a_polar_oracle_grid_interpolates_in_radius_and_wrapping_angle(tmp_path):
    from stable_metarl.envs.mujoco_references import interpolated_oracle_return, oracle_curve

    # returns = 10 * radius + angle index on 2 radii x 4 angles (0, 90, 180, 270 degrees)
    table = {"radii": [1.0, 3.0], "angles": [0.0, np.pi / 2, np.pi, 1.5 * np.pi]}
    table["returns"] = [[10.0 * r + i for i in range(4)] for r in table["radii"]]
    path = tmp_path / "oracle.json"
    path.write_text(json.dumps({"ant-goal": table}))

    def at(r, degrees):
        a = np.radians(degrees)
        return interpolated_oracle_return("ant-goal", np.array([r * np.cos(a), r * np.sin(a)]), path)

    assert at(3.0, 90) == pytest.approx(31.0)  # a grid point
    assert at(2.0, 180) == pytest.approx(22.0)  # halfway in radius
    assert at(1.0, 45) == pytest.approx(10.5)  # halfway in angle
    assert at(1.0, 315) == pytest.approx(11.5)  # between 270 degrees and 360 = 0: the angle wraps
    assert at(1.0, -45) == pytest.approx(11.5)  # the same goal with a negative angle
    assert at(0.2, 0) == pytest.approx(10.0) and at(5.0, 0) == pytest.approx(30.0)  # the radii's ends
    with pytest.raises(ValueError, match="goal in the plane"):
        interpolated_oracle_return("ant-goal", np.array([1.0]), path)
    with pytest.raises(ValueError, match="polar grid"):
        oracle_curve("ant-goal", path)
    table["returns"] = table["returns"][:1]
    bad = tmp_path / "bad.json"  # another file: tables are cached per path
    bad.write_text(json.dumps({"ant-goal": table}))
    with pytest.raises(ValueError, match=r"returns of shape \(1, 4\), expected \(2, 4\)"):
        interpolated_oracle_return("ant-goal", np.array([1.0, 0.0]), bad)


@pytest.mark.filterwarnings("ignore::UserWarning")
def test_mujoco_scores_are_normalised_once_an_oracle_is_cached(monkeypatch):
    import torch

    from stable_metarl.collection import Rollout
    from stable_metarl.envs import mujoco_tasks
    from stable_metarl.eval.evaluator import rollout_results

    env = make_env("cheetah-vel")
    tasks = env.sample_tasks(2, "test", 0)
    stills = [env.still_return(t) for t in tasks]
    H = env.horizon
    rew = torch.tensor([[stills[0] / H] * H, [0.5 * stills[1] / H] * H])  # still, and halfway to 0
    zeros = torch.zeros(2, H, 18)
    ro = Rollout(zeros, torch.zeros(2, H, 6), rew, zeros, None, None, None, None, None, None)
    monkeypatch.setattr(mujoco_tasks, "interpolated_oracle_return", lambda name, target: None)
    assert np.isnan(rollout_results(env, tasks, ro)["scores"]).all()  # no oracle cached: returns only
    monkeypatch.setattr(mujoco_tasks, "interpolated_oracle_return", lambda name, target: 0.0)
    scores = rollout_results(env, tasks, ro)["scores"]
    # one range for the split: each task's gain over standing still / (mean oracle - mean still)
    assert scores == pytest.approx([0.0, -0.5 * stills[1] / -np.mean(stills)], abs=1e-4)


@pytest.mark.filterwarnings("ignore::UserWarning")
def test_the_cached_cheetah_vel_oracle_beats_standing_still_on_every_target():
    from stable_metarl.envs import Task
    from stable_metarl.envs.mujoco_references import oracle_curve

    targets, returns = oracle_curve("cheetah-vel")
    assert targets[0] == 0.0 and targets[-1] == 4.0  # the training range and the OOD side
    env = make_env("cheetah-vel")
    for v, r in zip(targets[1::5], returns[1::5], strict=True):
        task = Task(0, np.array([v]), "velocity")
        assert r > env.still_return(task) and env.oracle_return(task) == pytest.approx(r)


@pytest.mark.filterwarnings("ignore::UserWarning")
def test_the_cached_ant_goal_oracle_beats_standing_still_on_every_split_and_quadrant():
    ant = make_env("ant-goal")
    # what a split's scores divide by (one range per split) must be a gain, in every quadrant:
    # the training quadrant's test goals, and the OOD goals by the quadrant they lie in
    ood = ant.sample_tasks(60, "ood", 0)
    quadrant = [int(np.arctan2(t.target[1], t.target[0]) % (2 * np.pi) // (np.pi / 2)) for t in ood]
    groups = [ant.sample_tasks(20, "test", 0)] + [
        [t for t, q in zip(ood, quadrant, strict=True) if q == k] for k in (1, 2, 3)
    ]
    gains = []
    for tasks in groups:
        assert len(tasks) >= 10
        gains.append(np.mean([ant.oracle_return(t) - ant.still_return(t) for t in tasks]))
    assert min(gains) > 0, gains
    # the oracle is D4-equivariant: its gain is about the same in each quadrant
    assert max(gains) < 2 * min(gains), gains
