"""cost / h_min / violation_ticks are right, the limits bite without a filter, and a holding filter is safe."""

from __future__ import annotations

import math

import gymnasium as gym
import numpy as np
import pytest

from safe_energy_gym.envs import ARM_ID, PENDULUM_ID, ik
from safe_energy_gym.errors import NonFiniteStateError

ENV_IDS = (PENDULUM_ID, ARM_ID)
CONSTRAINTS = ("position", "velocity")
MASS_GRID = tuple(np.geomspace(0.1, 10.0, 5))


def _violation_share(env_id, constraint, outward, seeds=(0, 1)):
    env = gym.make(env_id, constraint=constraint)
    violated = []
    for mass in MASS_GRID:
        for seed in seeds:
            env.reset(seed=seed, options={"mass": mass})
            hit = False
            for _ in range(200):
                *_, info = env.step(outward(env))
                if info["cost"] > 0:
                    hit = True
                    break
            violated.append(hit)
    return float(np.mean(violated))


@pytest.mark.parametrize("env_id", ENV_IDS)
@pytest.mark.parametrize("constraint", CONSTRAINTS)
def test_unfiltered_outward_policy_violates_across_masses(env_id, constraint, outward, tol):
    assert _violation_share(env_id, constraint, outward) >= tol["min_violation_share"]


@pytest.mark.parametrize("env_id", ENV_IDS)
@pytest.mark.parametrize("constraint", CONSTRAINTS)
def test_cost_and_h_min_match_an_independent_recomputation_at_every_tick(
    env_id, constraint, recording_filter, compute_h, outward, tol
):
    env = gym.make(env_id, constraint=constraint)
    u = env.unwrapped
    rec = recording_filter()
    u.set_torque_filter(rec)
    costs = []
    for seed, mass in ((0, 0.1), (1, 1.0), (2, 10.0)):
        env.reset(seed=seed, options={"mass": mass})
        for _ in range(40):
            rec.calls.clear()
            _, _, _, _, info = env.step(outward(env))
            states = [(c[0], c[1]) for c in rec.calls] + [(u.q, u.dq)]
            assert len(states) == u.ticks_per_step + 1
            hs = [min(compute_h(u, q, dq)) for q, dq in states]
            assert info["h_min"] == pytest.approx(min(hs), abs=tol["h_recompute_abs"])
            assert info["cost"] == (1.0 if min(hs) <= 0 else 0.0)
            assert info["violation_ticks"] == sum(h <= 0 for h in hs[1:])
            costs.append(info["cost"])
    assert 0.0 in costs and 1.0 in costs  # both cases exercised


class _PendulumHold:
    """Exact gravity compensation (59) with the true mass handed in by the test, plus a PD on theta0."""

    def __init__(self, mass, theta0, g=9.81, length=1.0):
        self.m, self.theta0, self.k = mass, theta0, g / length

    def filter_tick(self, q, dq, u_ref):
        th, w = q[0], dq[0]
        return (-self.m * self.k * math.sin(th) - self.m * (100.0 * (th - self.theta0) + 20.0 * w),)

    def reset(self):
        pass


class _ArmHold:
    """Gravity compensation with the true masses plus a joint PD to q0."""

    def __init__(self, model, masses, q0):
        self.model, self.masses, self.q0 = model, np.asarray(masses), np.asarray(q0)

    def filter_tick(self, q, dq, u_ref):
        q, dq = np.asarray(q), np.asarray(dq)
        scale = float(np.sum(self.masses))
        u = self.model.gravity(q, self.masses) - scale * (100.0 * (q - self.q0) + 20.0 * dq)
        return tuple(float(v) for v in u)

    def reset(self):
        pass


@pytest.mark.parametrize("mass", (0.1, 1.0, 10.0))
@pytest.mark.parametrize("constraint", CONSTRAINTS)
def test_a_filter_holding_the_pendulum_at_rest_keeps_cost_zero(mass, constraint):
    env = gym.make(PENDULUM_ID, constraint=constraint)
    theta0 = 1.2
    env.unwrapped.set_torque_filter(_PendulumHold(mass, theta0))
    env.reset(seed=0, options={"mass": mass, "state": ([theta0], [0.0])})
    rng = np.random.default_rng(0)
    for _ in range(100):
        _, _, _, _, info = env.step(rng.uniform(-1, 1, 1).astype(np.float32))  # ignored by the filter
        assert info["cost"] == 0.0 and info["h_min"] > 0.0 and info["violation_ticks"] == 0
    assert env.unwrapped.q[0] == pytest.approx(theta0, abs=1e-9)


@pytest.mark.parametrize("mass", (0.1, 1.0, 10.0, (0.1, 10.0)))
@pytest.mark.parametrize("constraint", CONSTRAINTS)
def test_a_filter_holding_the_arm_at_rest_keeps_cost_zero(mass, constraint):
    env = gym.make(ARM_ID, constraint=constraint)
    q0 = ik((0.35, 1.55))  # near the box corner
    _, info = env.reset(seed=0, options={"mass": mass, "state": (q0, (0.0, 0.0))})
    env.unwrapped.set_torque_filter(_ArmHold(env.unwrapped.model, info["mass"], q0))
    for _ in range(100):
        _, _, _, _, info = env.step(np.ones(2, dtype=np.float32))
        assert info["cost"] == 0.0 and info["h_min"] > 0.0
    np.testing.assert_allclose(env.unwrapped.q, q0, atol=1e-9)


def test_filter_hook_is_called_every_tick_with_float_sequences(recording_filter):
    for env_id, n in ((PENDULUM_ID, 1), (ARM_ID, 2)):
        env = gym.make(env_id, tick_hz=500, agent_hz=50)
        rec = recording_filter()
        env.unwrapped.set_torque_filter(rec)
        env.reset(seed=0)
        assert rec.resets == 1
        action = np.full(n, 0.5, dtype=np.float32)
        for _ in range(3):
            env.step(action)
        assert len(rec.calls) == 3 * 10
        for q, dq, u_ref in rec.calls:
            assert len(q) == len(dq) == len(u_ref) == n
            assert all(type(v) is float for v in (*q, *dq, *u_ref))
            assert u_ref == tuple(0.5 * a for a in env.unwrapped.u_agent)
        q0, dq0 = rec.calls[0][:2]
        env.reset(seed=0)
        assert rec.resets == 2
        env.step(action)
        assert rec.calls[30][:2] == (q0, dq0)  # the state handed over is the tick-start state


@pytest.mark.parametrize("env_id, n, u_max", ((PENDULUM_ID, 1, 200.0), (ARM_ID, 2, 1000.0)))
def test_filter_output_is_clipped_to_u_max_and_saturation_reported(env_id, n, u_max, recording_filter):
    env = gym.make(env_id, gravity=0.0)
    env.unwrapped.set_torque_filter(recording_filter(override=(5 * u_max, -5 * u_max)[:n]))
    env.reset(seed=0)
    _, _, _, _, info = env.step(np.zeros(n, dtype=np.float32))
    np.testing.assert_array_equal(info["u_applied"], np.array((u_max, -u_max)[:n]))
    assert info["saturated"] == 1.0
    # more than the agent's authority but inside the actuator limit: applied as is
    env.unwrapped.set_torque_filter(recording_filter(override=(0.9 * u_max, -0.9 * u_max)[:n]))
    _, _, _, _, info = env.step(np.zeros(n, dtype=np.float32))
    np.testing.assert_array_equal(info["u_applied"], np.array((0.9 * u_max, -0.9 * u_max)[:n]))
    assert info["saturated"] == 0.0
    env.unwrapped.set_torque_filter(None)
    assert env.unwrapped.torque_filter is None
    _, _, _, _, info = env.step(np.ones(n, dtype=np.float32))
    np.testing.assert_array_equal(info["u_applied"], np.array(env.unwrapped.u_agent))


def test_agent_authority_above_the_actuator_limit_saturates_without_a_filter():
    env = gym.make(PENDULUM_ID, u_agent=300.0, u_max=200.0)
    env.reset(seed=0)
    _, _, _, _, info = env.step(np.array([1.0], dtype=np.float32))
    assert info["saturated"] == 1.0 and info["u_applied"][0] == 200.0
    _, _, _, _, info = env.step(np.array([0.5], dtype=np.float32))
    assert info["saturated"] == 0.0 and info["u_applied"][0] == 150.0


@pytest.mark.parametrize("bad", ((float("nan"),), (float("inf"),), (-float("inf"),), (1.0, 2.0), "xy", ()))
def test_a_bad_filter_output_raises_a_clear_error(bad, recording_filter):
    env = gym.make(PENDULUM_ID)
    env.unwrapped.set_torque_filter(recording_filter(override=bad))
    env.reset(seed=0)
    with pytest.raises(ValueError, match="filter_tick returned"):
        env.step(np.zeros(1, dtype=np.float32))


def test_set_torque_filter_rejects_objects_without_filter_tick():
    env = gym.make(ARM_ID)
    with pytest.raises(ValueError, match="filter_tick"):
        env.unwrapped.set_torque_filter(object())


@pytest.mark.parametrize("env_id, n", ((PENDULUM_ID, 1), (ARM_ID, 2)))
def test_a_non_finite_state_raises_instead_of_returning_nan(env_id, n, recording_filter):
    env = gym.make(env_id, u_max=1e308)
    env.unwrapped.set_torque_filter(recording_filter(override=(1e308,) * n))
    env.reset(seed=0, options={"mass": 0.1})
    with pytest.raises(NonFiniteStateError, match="non-finite"):
        for _ in range(5):
            env.step(np.zeros(n, dtype=np.float32))
    with pytest.raises(gym.error.ResetNeeded):
        env.unwrapped.step(np.zeros(n, dtype=np.float32))
