"""Check a declared symmetry by simulation (SPEC §3): the reusable conformance test.

For random reachable states s, random actions a, random tasks and every group element g:
stepping (L_g s, K_g a) in task g.task must give L_g s' and the same reward. The env needs
``get_sim_state()``/``set_sim_state(state)`` over its observation vector, ``set_task`` and
``sample_tasks``, and a ``symmetry`` (EnvSymmetry).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass
class ConformanceReport:
    max_state_error: float
    max_reward_error: float
    checks: int

    def ok(self, tol: float) -> bool:
        return self.max_state_error <= tol and self.max_reward_error <= tol


def check_symmetry(
    env, *, num_tasks: int = 5, num_states: int = 10, warmup_steps: int = 20, seed: int = 0, split: str = "train"
) -> ConformanceReport:
    sym = env.symmetry
    rng = np.random.default_rng(seed)
    tasks = env.sample_tasks(num_tasks, split, seed)
    low, high = env.action_space.low, env.action_space.high
    worst_s = worst_r = 0.0
    checks = 0
    for task in tasks:
        env.set_task(task)
        env.reset(seed=int(rng.integers(1 << 31)))
        for _ in range(num_states):
            for _ in range(int(rng.integers(0, warmup_steps + 1))):
                env.step(rng.uniform(low, high))
            s = env.get_sim_state()
            a = rng.uniform(low, high)
            env.set_sim_state(s)
            s1, r1, *_ = env.step(a)
            for g in range(sym.group.order):
                env.set_task(sym.act_on_task(g, task))
                env.set_sim_state(sym.state_rep.matrices[g] @ s)
                s2, r2, *_ = env.step(sym.action_rep.matrices[g] @ a)
                worst_s = max(worst_s, float(np.max(np.abs(s2 - sym.state_rep.matrices[g] @ s1))))
                worst_r = max(worst_r, abs(float(r2) - float(r1)))
                checks += 1
            env.set_task(task)
            env.set_sim_state(s1)
    return ConformanceReport(worst_s, worst_r, checks)
