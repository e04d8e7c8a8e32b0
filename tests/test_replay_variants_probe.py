"""The Toy1D replay probe (benchmarks/probes) re-simulates exactly what the env does."""

import importlib.util
from pathlib import Path

import numpy as np

from stable_metarl.envs import Task, Toy1D

PROBE = Path(__file__).parents[1] / "benchmarks" / "probes" / "toy1d_replay_variants.py"
spec = importlib.util.spec_from_file_location("toy1d_replay_variants", PROBE)
probe = importlib.util.module_from_spec(spec)
spec.loader.exec_module(probe)


def test_simulate_matches_the_env():
    rng = np.random.default_rng(0)
    actions = rng.uniform(-1.5, 1.5, 50)  # beyond the bounds too: the env clips
    goal = 1.24
    env = Toy1D()
    env.reset(options={"task": Task(family=0, target=np.array([goal]))})
    xs, rs = [0.0], []
    for a in actions:
        x, r, *_ = env.step(np.array([a]))
        xs.append(float(x[0]))
        rs.append(r)
    x_probe, r_probe = probe.simulate(actions, goal)
    np.testing.assert_allclose(x_probe, xs, atol=1e-12)
    np.testing.assert_allclose(r_probe, rs, atol=1e-12)


def test_variants_edit_only_what_they_name():
    actions = np.linspace(0.9, -0.05, 200)
    v = probe.variants(actions)
    np.testing.assert_array_equal(v["the agent's actions"], actions)
    assert v["first action 0"][0] == 0 and np.array_equal(v["first action 0"][1:], actions[1:])
    assert v["first action mirrored"][0] == -actions[0]
    sized = v["actions 1-39 at least 0.3 in size"]
    assert np.all(np.abs(sized[1:40]) >= 0.3) and np.array_equal(sized[40:], actions[40:])
    assert np.all(v["-0.1 until step 60"][:60] == -0.1) and np.all(v["-0.1 until step 60"][60:] == 0)
