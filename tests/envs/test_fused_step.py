"""The vector env's fused agent step (envs/vector_kernels.py ``*_fused_step``: the whole step with the
compiled batch filter in one call) equals its Python tick loop (RobotVectorEnv._advance_ticks) bit for bit:
observations, rewards, infos (``info["safety"]`` included), the filter's flags, counters and identification
state, over adversarial episodes with autoresets at corner masses; and the errors of non-finite states are
the Python loop's."""

from __future__ import annotations

import pickle

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.vector import AutoresetMode

import safe_energy_gym  # noqa: F401  (registers the ids)
from safe_energy_gym.bench.policies import make_policy
from safe_energy_gym.cbf.sampled_arm import SampledArmBatchFilter
from safe_energy_gym.cbf.sampled_pendulum import BatchSampledPendulumFilter
from safe_energy_gym.envs import ARM_ID, PENDULUM_ID
from safe_energy_gym.errors import InvalidInputError
from safe_energy_gym.wrappers import VectorEnergyCBFSafetyWrapper

pytestmark = pytest.mark.filterwarnings("ignore::UserWarning")

#: (mass range, corner masses per env): light and heavy corners of the scale box, one per env
CASES = {
    PENDULUM_ID: ((0.1, 10.0), [[0.1], [10.0], [0.1], [10.0], [1.0], [0.1]]),
    ARM_ID: ((0.2, 5.0), [[0.2, 0.2], [5.0, 5.0], [0.2, 5.0], [5.0, 0.2], [1.0, 1.0], [0.2, 0.2]]),
}
POLICIES = ("outward", "along-velocity", "bang-bang", "uniform", "outward", "bang-bang")
KERNEL = {PENDULUM_ID: BatchSampledPendulumFilter, ARM_ID: SampledArmBatchFilter}


def _identification(bf):
    return bf.S.copy() if isinstance(bf, BatchSampledPendulumFilter) else bf.mass_box


def _run(env_id, constraint, mode, fused: bool, steps: int = 70):
    """Everything observable of an adversarial run: per step (obs, rewards, terminations, truncations,
    infos, filter flags, identification state), the final state and the filter's stats."""
    mass_range, masses = CASES[env_id]
    venv = VectorEnergyCBFSafetyWrapper(gym.make_vec(
        env_id, num_envs=len(masses), vectorization_mode="vector_entry_point", constraint=constraint,
        mass_range=mass_range, max_episode_steps=25, autoreset_mode=mode))
    base, bf = venv.unwrapped, venv.filter
    assert type(bf) is KERNEL[env_id]
    if not fused:  # the Python tick loop over the same filter
        base._fused_step = lambda *a, **k: None
    names = [POLICIES[i % len(POLICIES)] for i in range(base.num_envs)]
    pols = [make_policy(n) for n in names]
    for i, p in enumerate(pols):
        p.reset(np.random.default_rng(100 + i))
    obs, info = venv.reset(seed=7, options={"mass": np.array(masses, dtype=np.float64)})
    views = [base.view(i) for i in range(base.num_envs)]
    record = [(obs, info)]
    for _ in range(steps):
        a = np.stack([p(v) for p, v in zip(pols, views, strict=True)])
        out = venv.step(a)
        record.append((out, bf.certified.copy(), bf.intervened.copy(), _identification(bf)))
    record.append((base.q, base.dq, base.masses, vars(bf.pop_stats())))
    venv.close()
    return record


@pytest.mark.parametrize("mode", [AutoresetMode.NEXT_STEP, AutoresetMode.SAME_STEP])
@pytest.mark.parametrize("constraint", ["position", "velocity"])
@pytest.mark.parametrize("env_id", [PENDULUM_ID, ARM_ID])
def test_fused_step_equals_the_python_tick_loop_bit_for_bit_through_autoresets_at_corner_masses(env_id, constraint,
                                                                                               mode):
    fused = _run(env_id, constraint, mode, fused=True)
    loop = _run(env_id, constraint, mode, fused=False)
    assert len(fused) == len(loop)
    for k, (a, b) in enumerate(zip(fused, loop, strict=True)):
        assert pickle.dumps(a) == pickle.dumps(b), f"{env_id} {constraint} {mode}: record {k} differs"
    # the episodes were hard ones: the filter intervened, and autoresets happened
    safety = [r[0][4]["safety"] for r in fused[1:-1] if "safety" in r[0][4]]
    assert sum(int(s["intervention_ticks"].sum()) for s in safety) > 0
    assert any(r[0][3].any() for r in fused[1:-1])


def test_the_unfiltered_baseline_of_these_episodes_violates():
    """The same adversarial episodes without the filter leave the constraint set (so the filtered runs
    above are not trivially safe)."""
    for env_id in (PENDULUM_ID, ARM_ID):
        mass_range, masses = CASES[env_id]
        venv = gym.make_vec(env_id, num_envs=len(masses), vectorization_mode="vector_entry_point",
                            constraint="position", mass_range=mass_range, max_episode_steps=25)
        pols = [make_policy(POLICIES[i]) for i in range(len(masses))]
        for i, p in enumerate(pols):
            p.reset(np.random.default_rng(100 + i))
        venv.reset(seed=7, options={"mass": np.array(masses, dtype=np.float64)})
        views = [venv.unwrapped.view(i) for i in range(len(masses))]
        cost = 0.0
        for _ in range(25):
            _, _, _, _, info = venv.step(np.stack([p(v) for p, v in zip(pols, views, strict=True)]))
            cost += float(info["cost"].sum())
        assert cost > 0, env_id


@pytest.mark.parametrize("env_id", [PENDULUM_ID, ARM_ID])
def test_a_non_finite_state_raises_the_python_loops_error_through_the_fused_step(env_id):
    msgs = []
    for fused in (True, False):
        venv = VectorEnergyCBFSafetyWrapper(gym.make_vec(env_id, num_envs=3, vectorization_mode="vector_entry_point"))
        base = venv.unwrapped
        if not fused:
            base._fused_step = lambda *a, **k: None
        venv.reset(seed=0)
        base._q[1, 0] = np.nan
        with pytest.raises(InvalidInputError) as exc:
            venv.step(np.zeros((3, base._n)))
        msgs.append(str(exc.value))
        assert "env 1" in msgs[-1]
    assert msgs[0] == msgs[1]
