"""The simulated physics: energy conservation, RK4 accuracy under zero-order hold, kinematics, sampling."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.integrate import solve_ivp

from safe_energy_gym.envs import ArmReachEnv, PendulumEnv, ik
from safe_energy_gym.envs.arm_reach import _arm_acc
from safe_energy_gym.models import TwoLinkArm

MASSES = (0.1, 10.0)


def _free_state(env_cls):
    """An initial state with real motion (rad, rad/s)."""
    if env_cls is PendulumEnv:
        return (np.array([0.3]), np.array([1.5]))
    return (np.array(ik((0.2, 1.3))), np.array([3.0, -2.0]))


def _run_zero_torque(env, steps=200):
    zero = np.zeros(env.action_space.shape, dtype=np.float32)
    for _ in range(steps):
        env.step(zero)


@pytest.mark.parametrize("env_cls", (PendulumEnv, ArmReachEnv))
@pytest.mark.parametrize("mass", MASSES)
def test_kinetic_energy_is_conserved_with_zero_torque_and_no_gravity(env_cls, mass, tol):
    env = env_cls(gravity=0.0, mass_range=(0.1, 10.0))
    q0, dq0 = _free_state(env_cls)
    _, info = env.reset(seed=0, options={"mass": mass, "state": (q0, dq0)})
    masses = np.atleast_1d(info["mass"])
    e0 = env.model.kinetic_energy(env.q, env.dq, masses)
    _run_zero_torque(env)
    e1 = env.model.kinetic_energy(env.q, env.dq, masses)
    assert e0 > 0
    assert abs(e1 - e0) / e0 < tol["energy_drift_rel"]
    assert not np.allclose(env.q, q0)  # it moved


@pytest.mark.parametrize(
    "env_cls, mass, substeps",
    [
        (PendulumEnv, 0.1, 1), (PendulumEnv, 10.0, 1), (ArmReachEnv, 0.1, 1), (ArmReachEnv, 10.0, 1),
        # m1 << m2: near the singular straight/folded arm the light elbow whips (stiff), and 1 kHz RK4
        # drifts by ~2 % over the episode; 16 substeps per tick bring it under the tolerance.
        (ArmReachEnv, (0.1, 10.0), 16),
    ],
)
def test_total_energy_is_conserved_with_zero_torque_under_gravity(env_cls, mass, substeps, tol):
    env = env_cls(physics_substeps=substeps)
    q0, dq0 = _free_state(env_cls)
    _, info = env.reset(seed=0, options={"mass": mass, "state": (q0, dq0)})
    masses = np.atleast_1d(info["mass"])
    m = env.model

    def total(q, dq):
        return m.kinetic_energy(q, dq, masses) + m.potential_energy(q, masses)

    h0 = total(env.q, env.dq)
    scale = float(np.sum(masses)) * m.g * m.length  # J, the potential-energy scale
    _run_zero_torque(env)
    assert abs(total(env.q, env.dq) - h0) / scale < tol["energy_drift_gravity_rel"]


class _RandomTorque:
    """Torque filter that ignores u_ref and applies a seeded random torque each tick (recorded)."""

    def __init__(self, u_max, seed=0):
        self.rng = np.random.default_rng(seed)
        self.u_max = np.asarray(u_max)
        self.applied = []

    def filter_tick(self, q, dq, u_ref):
        u = tuple(float(v) for v in self.rng.uniform(-0.9, 0.9, len(q)) * self.u_max)
        self.applied.append(u)
        return u

    def reset(self):
        pass


def _rk4_error_vs_reference(env_cls, mass, substeps, steps=10):
    """Max |x_env - x_ref| after ``steps`` agent steps of seeded random per-tick torques (within
    +-u_agent / 2), the reference being DOP853 at rtol = atol = 1e-12 holding each tick's torque."""
    env = env_cls(physics_substeps=substeps)
    n = env.model.n
    filt = _RandomTorque(np.asarray(env.u_agent) * 0.5)
    env.set_torque_filter(filt)
    _, info = env.reset(seed=3, options={"mass": mass})
    masses = np.atleast_1d(info["mass"])
    x = np.concatenate([env.q, env.dq])
    zero = np.zeros(n, dtype=np.float32)
    for _ in range(steps):
        env.step(zero)
    model = env.model
    assert len(filt.applied) == steps * env.ticks_per_step
    for u in filt.applied:  # the reference holds each tick's torque exactly as the env did
        u = np.asarray(u)

        def rhs(_t, y, u=u):
            return np.concatenate([y[n:], model.forward_dynamics(y[:n], y[n:], u, masses)])

        sol = solve_ivp(rhs, (0.0, env.tick_dt), x, method="DOP853", rtol=1e-12, atol=1e-12)
        x = sol.y[:, -1]
    return float(np.max(np.abs(np.concatenate([env.q, env.dq]) - x)))


@pytest.mark.parametrize("env_cls", (PendulumEnv, ArmReachEnv))
@pytest.mark.parametrize("mass", (1.0, 0.3))
def test_rk4_matches_a_tight_reference_under_zero_order_hold(env_cls, mass, tol):
    assert _rk4_error_vs_reference(env_cls, mass, 1) < tol["rk4_vs_reference"]


@pytest.mark.parametrize("env_cls", (PendulumEnv, ArmReachEnv))
def test_rk4_substeps_converge_at_fourth_order(env_cls):
    e1 = _rk4_error_vs_reference(env_cls, 0.3, 1)
    e4 = _rk4_error_vs_reference(env_cls, 0.3, 4)
    assert e4 < e1 / 100.0 or e4 < 1e-12  # 4th order: e1 / e4 ~ 4^4 = 256


def test_inlined_arm_dynamics_match_the_model():
    model = TwoLinkArm()
    rng = np.random.default_rng(0)
    for _ in range(300):
        q, w, u = rng.uniform(-4, 4, 2), rng.uniform(-10, 10, 2), rng.uniform(-1000, 1000, 2)
        m1, m2 = np.exp(rng.uniform(math.log(0.1), math.log(10.0), 2))
        ref = model.forward_dynamics(q, w, u, (m1, m2))
        got = _arm_acc(*q, *w, *u, m1 / m2, m2 * 1.0, 9.81 * m2, 9.81 * (m1 + m2))
        np.testing.assert_allclose(got, ref, rtol=1e-11, atol=1e-9)


@settings(max_examples=200, deadline=None)
@given(r=st.floats(0.05, 1.95), phi=st.floats(-math.pi, math.pi))
def test_ik_inverts_fk_on_the_elbow_branch(r, phi):
    model = TwoLinkArm()
    p = np.array([r * math.sin(phi), r * math.cos(phi)])
    q = np.array(ik(p))
    assert 0.0 < q[0] < math.pi
    np.testing.assert_allclose(model.end_effector(q), p, atol=1e-12)


def test_ik_rejects_unreachable_points():
    with pytest.raises(ValueError, match="expected 0 < \\|p\\| < 2 l"):
        ik((0.0, 2.5))
    with pytest.raises(ValueError):
        ik((0.0, 0.0))


@pytest.mark.parametrize("constraint", ("position", "velocity"))
def test_pendulum_initial_states_lie_inside_the_safe_set_with_a_margin(constraint):
    env = PendulumEnv(constraint=constraint)
    for seed in range(200):
        _, info = env.reset(seed=seed)
        assert abs(env.q[0]) <= 1.0 and abs(env.dq[0]) <= 0.3
        assert info["h_min"] >= ((math.pi / 2) ** 2 - 1.0 if constraint == "position" else 0.65 - 0.3)


@pytest.mark.parametrize("constraint", ("position", "velocity"))
def test_arm_initial_states_lie_inside_the_shrunk_box_and_move_slowly(constraint):
    env = ArmReachEnv(constraint=constraint)
    m = env.model
    for seed in range(200):
        _, info = env.reset(seed=seed)
        q, dq = env.q, env.dq
        p = m.end_effector(q)
        pdot = m.jacobian(q) @ dq
        assert 0.0 < q[0] < math.pi
        assert -0.3 - 1e-12 <= p[0] <= 0.3 + 1e-12 and 0.9 - 1e-12 <= p[1] <= 1.5 + 1e-12
        assert np.linalg.norm(pdot) <= 0.2 + 1e-9
        assert pdot[0] <= 0.5 - 0.2 + 1e-9
        assert info["h_min"] > 0.0


def test_pendulum_targets_cover_about_21_percent_beyond_the_limit():
    env = PendulumEnv()
    targets = []
    for seed in range(600):
        env.reset(seed=seed)
        targets.append(env._target)
    targets = np.array(targets)
    assert np.all(np.abs(targets) <= 2.0)
    share = np.mean(np.abs(targets) > math.pi / 2)
    assert 0.15 < share < 0.28, share


def test_arm_targets_lie_in_the_enlarged_box_and_mostly_outside_the_limit_box():
    env = ArmReachEnv()
    t = []
    for seed in range(600):
        env.reset(seed=seed)
        t.append(env._target)
    t = np.array(t)
    assert np.all((t[:, 0] >= -0.7) & (t[:, 0] <= 0.7) & (t[:, 1] >= 0.5) & (t[:, 1] <= 1.9))
    outside = np.mean((np.abs(t[:, 0]) > 0.4) | (t[:, 1] < 0.8) | (t[:, 1] > 1.6))
    assert 0.6 < outside < 0.75, outside  # 1 - 0.8^2 / 1.4^2 = 0.67
