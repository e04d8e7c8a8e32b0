"""MuJoCo meta-tasks on Gymnasium v5 models (SPEC §3): cheetah-vel, cheetah-dir, the eight-family
half-cheetah, and ant-goal with its D4 symmetry.

All episodes last ``horizon`` steps and never terminate. Observations are the full simulator
state so that ``set_sim_state`` can restore it (needed by the symmetry conformance check).

Ant-goal observation: Ant-v5's default observation carries the torso orientation as a
quaternion, and a 90° rotation about z acts on quaternions by q -> q_r * q with q_r^4 = -1: that
is a representation of C8, not of C4 (the double cover). The observation here carries the torso
rotation *matrix* instead (R -> W R W^T, a representation of D4), plus x, y (excluded by default in
Ant-v5, but goals live there) and no contact forces (they are not part of the state the next
step depends on; `AntGoal.contact_force_rep` gives their D4 action).
"""

from __future__ import annotations

import mujoco
import numpy as np
from gymnasium import spaces
from gymnasium.envs.mujoco.ant_v5 import AntEnv
from gymnasium.envs.mujoco.half_cheetah_v5 import HalfCheetahEnv

from stable_metarl.envs.mujoco_references import interpolated_oracle_return, simulated_still_return
from stable_metarl.envs.task import EnvSymmetry, Task, TaskHolder, split_rng
from stable_metarl.symmetry import Representation, dihedral, trivial_group

CTRL_COST = 0.05


def _trivial_symmetry(state_dim: int, action_dim: int) -> EnvSymmetry:
    g = trivial_group()
    t = Representation.trivial(g)
    return EnvSymmetry(g, t.copies(state_dim), t.copies(action_dim), lambda _, task: task, task_rep=t)


class _MetaMujoco(TaskHolder):
    """Shared plumbing of the MuJoCo meta-tasks: a horizon, action checks, the batch.

    Observations and rewards are written once, for a batch (``batch_obs``, ``batch_rewards``), and
    the single env's ``step`` calls them with one row, so that ``BatchedMujocoEnv`` computes exactly
    what a loop of single envs would."""

    horizon: int
    #: whether the reward reads ``data.cfrc_ext`` (the steps then run mj_rnePostConstraint, as
    #: Gymnasium's do_simulation does)
    reads_contact_forces: bool = False
    #: the key of this task's cached oracle returns (envs/mujoco_references.py); None: none cached
    reference_name: str | None = None
    #: constructor keywords of the env whose zero-action episode is the standing-still reference
    still_env_kwargs: dict = {}
    #: scores divide by the split's mean oracle-minus-still range, not each task's (the evaluator)
    score_range = "split"

    def oracle_return(self, task: Task) -> float | None:
        """The cached goal-told oracle's return on ``task``, or None (scores are then NaN and the
        suite aggregates returns)."""
        if self.reference_name is None:
            return None
        return interpolated_oracle_return(self.reference_name, task.target)

    def still_return(self, task: Task) -> float:
        """Return of the zero action, by simulation (cached per task)."""
        key = (task.family, tuple(np.asarray(task.target, dtype=np.float64).ravel()))
        if key not in self._still_returns:
            self._still_returns[key] = simulated_still_return(type(self), self.horizon, task)
        return self._still_returns[key]

    def _init_meta(self, horizon: int) -> None:
        self.horizon = int(horizon)
        self._still_returns: dict[tuple, float] = {}
        self._t = 0
        self._task = self.sample_tasks(1, "train", 0)[0]

    def _check_action(self, action) -> np.ndarray:
        action = np.asarray(action, dtype=np.float64)
        if action.shape != self.action_space.shape:
            raise ValueError(f"action has shape {action.shape}, expected {self.action_space.shape}")
        return action

    def batched(self, num_envs: int, threads: int | None = 1):
        """``num_envs`` copies stepped together (``BatchedMujocoEnv``); ``threads`` as there."""
        from stable_metarl.envs.mujoco_batch import BatchedMujocoEnv

        return BatchedMujocoEnv(type(self), num_envs, threads=threads, horizon=self.horizon)

    def _step_rows(self, action: np.ndarray) -> tuple[np.ndarray, float]:
        """Simulate one step of this env and return (obs, reward) through the batch functions."""
        action = self._check_action(action)
        qpos_before = self.data.qpos.copy()
        self.do_simulation(action, self.frame_skip)  # also fills cfrc_ext (mj_rnePostConstraint)
        self._t += 1
        cfrc = self.data.cfrc_ext[None] if self.reads_contact_forces else None
        rows = (qpos_before[None], self.data.qpos[None], self.data.qvel[None])
        task = (np.asarray(self._task.target, dtype=np.float64)[None], np.array([self._task.family]))
        reward = self.batch_rewards(*rows, action[None], *task, cfrc)[0]
        return self.batch_obs(self.data.qpos[None], self.data.qvel[None])[0], float(reward)

    def batch_obs(self, qpos: np.ndarray, qvel: np.ndarray) -> np.ndarray:
        """(B, nq), (B, nv) -> observations (B, obs dim)."""
        raise NotImplementedError

    def batch_rewards(self, qpos_before, qpos, qvel, actions, targets, families, contact_forces) -> np.ndarray:
        """Rewards (B,) of steps that went from ``qpos_before`` to (``qpos``, ``qvel``) under
        ``actions`` (B, nu), for tasks with ``targets`` (B, k) and ``families`` (B,);
        ``contact_forces`` (B, nbody, 6) where ``reads_contact_forces``, else None."""
        raise NotImplementedError


class CheetahMeta(_MetaMujoco, HalfCheetahEnv):
    """Half-cheetah with x in the observation: obs = qpos (9) + qvel (9)."""

    family_names: tuple[str, ...] = ()

    def __init__(self, horizon: int = 200, **kwargs) -> None:
        HalfCheetahEnv.__init__(self, exclude_current_positions_from_observation=False, **kwargs)
        self._init_meta(horizon)

    def reset(self, *, seed=None, options=None):
        obs, info = HalfCheetahEnv.reset(self, seed=seed, options=options)
        if options and "task" in options:
            self.set_task(options["task"])
        self._t = 0
        return obs, {"task": self._task}

    def reset_model(self):
        return HalfCheetahEnv.reset_model(self)

    def step(self, action):
        obs, reward = self._step_rows(action)
        return obs, reward, False, self._t >= self.horizon, {"task": self._task}

    def batch_obs(self, qpos, qvel):
        return np.concatenate([qpos, qvel], axis=-1)

    def batch_rewards(self, qpos_before, qpos, qvel, actions, targets, families, contact_forces):
        vx = (qpos[:, 0] - qpos_before[:, 0]) / self.dt
        return self._task_rewards(vx, qpos, qvel, targets, families) - CTRL_COST * np.sum(actions**2, axis=-1)

    def get_sim_state(self) -> np.ndarray:
        return np.concatenate([self.data.qpos, self.data.qvel]).copy()

    def set_sim_state(self, state: np.ndarray) -> None:
        nq = self.model.nq
        self.set_state(np.asarray(state[:nq]), np.asarray(state[nq:]))

    @property
    def symmetry(self) -> EnvSymmetry:
        return _trivial_symmetry(self.observation_space.shape[0], self.action_space.shape[0])

    def _task_rewards(self, vx, qpos, qvel, targets, families) -> np.ndarray:
        """The task's part of the reward (B,), before the control cost."""
        raise NotImplementedError


class CheetahVel(CheetahMeta):
    """Target velocity v in [0, 3] (OOD: (3, 4]); reward -|v_x - v| - 0.05 |a|^2."""

    family_names = ("velocity",)
    reference_name = "cheetah-vel"

    def sample_tasks(self, n, split, seed):
        rng = split_rng(seed, split)
        v = 3.0 + rng.random(n) if split == "ood" else 3.0 * rng.random(n)
        return [Task(0, np.array([x]), "velocity") for x in v]

    def validate_task(self, task):
        if task.family != 0 or np.shape(task.target) != (1,) or not 0.0 <= task.target[0] <= 4.0:
            raise ValueError(f"cheetah-vel task {task}: expected family 0 and target velocity in [0, 4]")

    def _task_rewards(self, vx, qpos, qvel, targets, families):
        return -np.abs(vx - targets[:, 0])


class CheetahDir(CheetahMeta):
    """Run forward (+1) or backward (-1); reward dir * v_x - 0.05 |a|^2. No OOD side exists."""

    family_names = ("direction",)
    reference_name = "cheetah-dir"

    def sample_tasks(self, n, split, seed):
        rng = split_rng(seed, split)
        return [Task(0, np.array([d]), "direction") for d in rng.choice([-1.0, 1.0], size=n)]

    def validate_task(self, task):
        if task.family != 0 or np.shape(task.target) != (1,) or task.target[0] not in (-1.0, 1.0):
            raise ValueError(f"cheetah-dir task {task}: expected family 0 and direction -1 or +1")

    def _task_rewards(self, vx, qpos, qvel, targets, families):
        return targets[:, 0] * vx


# Eight TIGR-style families: (name, quantity, target range); quantity is read from the state.
CHEETAH_FAMILIES = (
    ("velocity_forward", "vx", (1.0, 3.0)),
    ("velocity_backward", "vx", (-3.0, -1.0)),
    ("goal_front", "x", (5.0, 20.0)),
    ("goal_back", "x", (-20.0, -5.0)),
    ("stand_front", "pitch", (-1.2, -0.6)),
    ("stand_back", "pitch", (0.6, 1.2)),
    ("jump", "vz_abs", (1.0, 2.5)),
    ("flip", "pitch_rate", (3.0, 6.0)),
)


class CheetahMulti(CheetahMeta):
    """Reward -|quantity - target| / |target| - 0.05 |a|^2; the channel c should find the family.
    OOD targets are the family's range stretched by 25 % beyond its far end."""

    family_names = tuple(f[0] for f in CHEETAH_FAMILIES)

    def sample_tasks(self, n, split, seed):
        rng = split_rng(seed, split)
        fams = rng.integers(0, len(CHEETAH_FAMILIES), n)
        tasks = []
        for f in fams:
            lo, hi = CHEETAH_FAMILIES[f][2]
            if split == "ood":  # beyond the end farther from zero
                far, span = (hi, hi - lo) if abs(hi) >= abs(lo) else (lo, lo - hi)
                value = far + 0.25 * span * rng.random()
            else:
                value = lo + (hi - lo) * rng.random()
            tasks.append(Task(int(f), np.array([value]), CHEETAH_FAMILIES[f][0]))
        return tasks

    def validate_task(self, task):
        if not 0 <= task.family < len(CHEETAH_FAMILIES) or np.shape(task.target) != (1,):
            raise ValueError(f"cheetah-multi task {task}: expected family in 0..7 and a target of shape (1,)")
        lo, hi = CHEETAH_FAMILIES[task.family][2]
        span = hi - lo
        if not lo - 0.25 * span - 1e-9 <= task.target[0] <= hi + 0.25 * span + 1e-9:
            raise ValueError(
                f"cheetah-multi task target {task.target[0]} is outside the family's range [{lo}, {hi}] (+25 %)"
            )

    def _task_rewards(self, vx, qpos, qvel, targets, families):
        quantities = {
            "vx": vx,
            "x": qpos[:, 0],
            "pitch": qpos[:, 2],
            "vz_abs": np.abs(qvel[:, 1]),
            "pitch_rate": qvel[:, 2],
        }
        value = np.stack([quantities[CHEETAH_FAMILIES[f][1]][i] for i, f in enumerate(families)])
        target = targets[:, 0]
        return -np.abs(value - target) / np.abs(target)


# ------------------------------------------------------------------------------------- ant-goal
# Legs in body order: 1 front-left (0.2, 0.2), 2 front-right (-0.2, 0.2), 3 back (-0.2, -0.2),
# 4 right-back (0.2, -0.2). The body and the task distribution are symmetric under D4, generated
# by the 90° turn about z and the mirror y -> -y. Each generator W maps the world by W, leg i onto
# leg LEG[i], and each hinge angle of leg i to sign * the same hinge of leg LEG[i]:
# - the turn: hip axes are z (kept); ankle axes alternate (-1, 1, 0) and (1, 1, 0), and R_z maps
#   leg 1's and leg 3's ankle axis to minus the next leg's, so those ankle angles change sign;
# - the mirror: it reverses the sense of every rotation, so the hips' angles (about z, a kept
#   axis) change sign; an ankle axis goes to minus the mirrored leg's, which cancels that:
#   ankle angles keep their sign.
# Axial vectors (the torso's angular velocity, contact torques) also take det(W).
_ANT_TURN = np.array([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])
_ANT_MIRROR = np.diag([1.0, -1.0, 1.0])
_ANT_GENERATORS = (  # (W, leg map, hip sign, ankle sign per leg), in dihedral(4)'s generator order
    (_ANT_TURN, {1: 2, 2: 3, 3: 4, 4: 1}, {1: 1.0, 2: 1.0, 3: 1.0, 4: 1.0}, {1: -1.0, 2: 1.0, 3: -1.0, 4: 1.0}),
    (_ANT_MIRROR, {1: 4, 4: 1, 2: 3, 3: 2}, {1: -1.0, 2: -1.0, 3: -1.0, 4: -1.0}, {1: 1.0, 2: 1.0, 3: 1.0, 4: 1.0}),
)
_ANT_QPOS_HIP = {1: 7, 2: 9, 3: 11, 4: 13}  # ankle = hip + 1
_ANT_ACT_HIP = {4: 0, 1: 2, 2: 4, 3: 6}  # actuator order: hip_4, ankle_4, hip_1, ankle_1, ...
_ANT_LEG_BODIES = {leg: 2 + 3 * (leg - 1) for leg in (1, 2, 3, 4)}  # leg root, its hip body, its ankle body
ANT_CTRL_COST = 0.1


def _quat_to_matrix(q: np.ndarray) -> np.ndarray:
    """Unit quaternions (B, 4) -> rotation matrices (B, 9), row-major, by MuJoCo's own
    mju_quat2Mat (a NumPy formula differs from it in the last bit)."""
    out = np.zeros((q.shape[0], 9))
    for row, quat in zip(out, q, strict=True):
        mujoco.mju_quat2Mat(row, quat)
    return out


def _ant_hinges(hip_of: dict[int, int], legs: dict[int, int], hip: dict[int, float], ankle: dict[int, float]):
    """The signed permutation of the 8 hinges (hip, ankle of each leg) at the offsets ``hip_of``."""
    m = np.zeros((8, 8))
    for leg, image in legs.items():
        h, hi = hip_of[leg], hip_of[image]
        m[hi, h], m[hi + 1, h + 1] = hip[leg], ankle[leg]
    return m


class AntGoal(_MetaMujoco, AntEnv):
    """Reach a goal in the disc of radius 3; D4 symmetry (turns by 90° about z and mirrors, legs permuted).

    Observation (34): x, y, z, torso rotation matrix (9, row-major), 8 joint angles, world
    linear velocity (3), local angular velocity (3), 8 joint velocities. Train/test goals lie in
    the first quadrant, OOD goals in the other three. Reward, as the PEARL and CEMRL codes define
    it: -|xy - goal|_1 - 0.1 |a|^2 - the contact cost (5e-4 |clip(cfrc_ext, -1, 1)|^2). The L1
    distance is what makes the task D4- and not O(2)-symmetric.
    """

    OBS_DIM = 34
    reads_contact_forces = True
    reference_name = "ant-goal"
    #: standing still from the noise-free pose: the unpowered ant then stays on the origin, where
    #: from a noisy reset it settles a few tenths off it (seed 0: (0.21, 0.18)), which favours one
    #: quadrant's goals over the opposite one's by about 150 of return
    still_env_kwargs = {"reset_noise_scale": 0.0}

    def __init__(self, horizon: int = 200, **kwargs) -> None:
        AntEnv.__init__(
            self,
            exclude_current_positions_from_observation=False,
            include_cfrc_ext_in_observation=False,
            terminate_when_unhealthy=False,
            **kwargs,
        )
        self.observation_space = spaces.Box(-np.inf, np.inf, shape=(self.OBS_DIM,), dtype=np.float64)
        self._init_meta(horizon)

    # tasks
    def sample_tasks(self, n, split, seed):
        rng = split_rng(seed, split)
        r = 3.0 * np.sqrt(1.0 - rng.random(n))
        if split == "ood":
            a = np.pi / 2 + 1.5 * np.pi * rng.random(n)
        else:
            a = 0.5 * np.pi * rng.random(n)
        return [Task(0, np.array([ri * np.cos(ai), ri * np.sin(ai)]), "goal") for ri, ai in zip(r, a, strict=True)]

    def validate_task(self, task):
        if task.family != 0 or np.shape(task.target) != (2,) or np.linalg.norm(task.target) > 3.0 + 1e-9:
            raise ValueError(f"ant-goal task {task}: expected family 0 and a goal of shape (2,) within radius 3")

    # Gymnasium API
    def reset(self, *, seed=None, options=None):
        _, info = AntEnv.reset(self, seed=seed, options=options)
        if options and "task" in options:
            self.set_task(options["task"])
        self._t = 0
        return self._get_obs(), {"task": self._task}

    def _get_obs(self):
        return self.get_sim_state()

    def step(self, action):
        obs, reward = self._step_rows(action)
        return obs, reward, False, self._t >= self.horizon, {"task": self._task}

    def batch_obs(self, qpos, qvel):
        return np.concatenate([qpos[:, :3], _quat_to_matrix(qpos[:, 3:7]), qpos[:, 7:15], qvel], axis=-1)

    def batch_rewards(self, qpos_before, qpos, qvel, actions, targets, families, contact_forces):
        dist = np.sum(np.abs(qpos[:, :2] - targets), axis=-1)
        low, high = self._contact_force_range
        contact = self._contact_cost_weight * np.sum(np.square(np.clip(contact_forces, low, high)), axis=(1, 2))
        return -dist - ANT_CTRL_COST * np.sum(actions**2, axis=-1) - contact

    def get_sim_state(self) -> np.ndarray:
        return self.batch_obs(self.data.qpos[None], self.data.qvel[None])[0]

    def set_sim_state(self, state: np.ndarray) -> None:
        state = np.asarray(state, dtype=np.float64)
        quat = np.zeros(4)
        mujoco.mju_mat2Quat(quat, state[3:12])
        qpos = np.concatenate([state[:3], quat, state[12:20]])
        self.set_state(qpos, state[20:34])

    @property
    def symmetry(self) -> EnvSymmetry:
        group = dihedral(4)
        states, actions = [], []
        for w, legs, hip, ankle in _ANT_GENERATORS:
            L = np.zeros((self.OBS_DIM, self.OBS_DIM))
            L[0:3, 0:3] = w  # x, y, z
            # the body maps onto itself under its own S = W with legs relabelled, so the mapped
            # ant is (W R S^-1, permuted joints): R -> W R W^T, row-major kron(W, W)
            L[3:12, 3:12] = np.kron(w, w)
            joints = _ant_hinges({leg: q - 7 for leg, q in _ANT_QPOS_HIP.items()}, legs, hip, ankle)
            L[12:20, 12:20] = joints
            L[20:23, 20:23] = w  # world-frame linear velocity
            L[23:26, 23:26] = np.linalg.det(w) * w  # angular velocity in the torso frame, which turns by S = W
            L[26:34, 26:34] = joints
            states.append(L)
            actions.append(_ant_hinges(_ANT_ACT_HIP, legs, hip, ankle))
        goal_rep = Representation.defining(group)
        return EnvSymmetry(
            group,
            Representation.from_generators(group, states, name="ant_state"),
            Representation.from_generators(group, actions, name="ant_action"),
            lambda g, task: Task(task.family, goal_rep.matrices[g] @ task.target, "goal"),
            task_rep=goal_rep,
        )

    def contact_force_rep(self) -> Representation:
        """How D4 acts on ``data.cfrc_ext`` flattened, (body, [torque (3), force (3)]): the world and
        the torso stay, each leg's three bodies go to the mapped leg's; a force maps by W and a
        torque, an axial vector, by det(W) W. Not part of the observation: the conformance test
        checks it so that the contact cost is known to be invariant for the right reason."""
        nb = self.model.nbody
        gens = []
        for w, legs, _, _ in _ANT_GENERATORS:
            block = np.zeros((6, 6))
            block[:3, :3], block[3:, 3:] = np.linalg.det(w) * w, w
            perm = np.arange(nb)
            for leg, image in legs.items():
                for k in range(3):
                    perm[_ANT_LEG_BODIES[leg] + k] = _ANT_LEG_BODIES[image] + k
            m = np.zeros((6 * nb, 6 * nb))
            for b in range(nb):
                m[6 * perm[b] : 6 * perm[b] + 6, 6 * b : 6 * b + 6] = block
            gens.append(m)
        return Representation.from_generators(dihedral(4), gens, name="ant_contact_forces")
