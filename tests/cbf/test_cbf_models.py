"""Property 1 and the kinematics of the models, by finite differences; the derived inertia bounds."""

from __future__ import annotations

import math

import numpy as np
import pytest
from cbf_helpers import ARM, PEND, log_uniform, rk4_step, sample_arm_inside, sample_masses, schur_true
from tolerances import FD_ATOL, FD_RTOL

from safe_energy_gym.models import PAPER_PENDULUM, arm_bounds, pendulum_bounds

MODELS = [PEND, ARM]


def _random_states(rng, model, N):
    q = rng.uniform(-math.pi, math.pi, (N, model.n))
    dq = rng.normal(0, 2.0, (N, model.n))
    return q, dq, sample_masses(rng, model, N)


@pytest.mark.parametrize("model", MODELS, ids=["pendulum", "arm"])
def test_inertia_is_symmetric_positive_definite_for_all_masses(model):
    rng = np.random.default_rng(0)
    q, _, m = _random_states(rng, model, 500)
    for qi, mi in zip(q, m, strict=False):
        if model.n == 2 and abs(math.sin(qi[0])) < 1e-3:
            continue  # det D = l^4 (m1 m2 + m2^2 sin^2 q1) > 0 anyway; keep away from roundoff
        D = model.inertia(qi, mi)
        assert np.allclose(D, D.T, rtol=0, atol=1e-14)
        assert np.linalg.eigvalsh(D).min() > 0


@pytest.mark.parametrize("model", MODELS, ids=["pendulum", "arm"])
def test_ddot_minus_2c_is_skew_symmetric(model):
    rng = np.random.default_rng(1)
    q, dq, m = _random_states(rng, model, 300)
    eps = 1e-6
    for qi, dqi, mi in zip(q, dq, m, strict=False):
        Ddot = (model.inertia(qi + eps * dqi, mi) - model.inertia(qi - eps * dqi, mi)) / (2 * eps)
        N = Ddot - 2.0 * model.coriolis(qi, dqi, mi)
        assert np.allclose(N, -N.T, rtol=0, atol=FD_RTOL * (1 + np.abs(Ddot).max()))


@pytest.mark.parametrize("model", MODELS, ids=["pendulum", "arm"])
def test_forward_dynamics_solves_euler_lagrange_equation(model):
    rng = np.random.default_rng(2)
    q, dq, m = _random_states(rng, model, 200)
    for qi, dqi, mi in zip(q, dq, m, strict=False):
        u = rng.normal(0, 50, model.n)
        qdd = model.forward_dynamics(qi, dqi, u, mi)
        lhs = model.inertia(qi, mi) @ qdd + model.coriolis(qi, dqi, mi) @ dqi + model.gravity(qi, mi)
        assert np.allclose(lhs, u, rtol=1e-9, atol=1e-9 * (1 + np.abs(u).max()))


@pytest.mark.parametrize("model", MODELS, ids=["pendulum", "arm"])
def test_kinetic_energy_is_conserved_with_zero_net_torque_and_no_gravity(model):
    """u = G(q) cancels gravity exactly (same as g = 0); E must then be constant (Property 1: D_dot - 2C skew)."""
    rng = np.random.default_rng(3)
    for _ in range(3):
        q = rng.uniform(-1, 1, model.n) + (np.array([1.5, 0.0]) if model.n == 2 else 0.0)
        dq = rng.normal(0, 1.5, model.n)
        m = sample_masses(rng, model, 1)[0]
        E0 = model.kinetic_energy(q, dq, m)
        dt = 2e-4
        for _ in range(2500):
            # RK4 with the gravity-cancelling torque evaluated at each stage
            def f(x, m=m):
                n = model.n
                return np.concatenate([x[n:], model.forward_dynamics(x[:n], x[n:], model.gravity(x[:n], m), m)])

            x = np.concatenate([q, dq])
            k1 = f(x)
            k2 = f(x + 0.5 * dt * k1)
            k3 = f(x + 0.5 * dt * k2)
            k4 = f(x + dt * k3)
            x = x + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
            q, dq = x[: model.n], x[model.n:]
        E1 = model.kinetic_energy(q, dq, m)
        assert abs(E1 - E0) <= 1e-8 * max(E0, 1e-12)


@pytest.mark.parametrize("model", MODELS, ids=["pendulum", "arm"])
def test_task_jacobian_matches_finite_differences(model):
    rng = np.random.default_rng(4)
    eps = 1e-6
    for qi in rng.uniform(-math.pi, math.pi, (200, model.n)):
        J = model.task_jacobian(qi)
        Jfd = np.column_stack([
            (model.task_point(qi + eps * e) - model.task_point(qi - eps * e)) / (2 * eps) for e in np.eye(model.n)
        ])
        assert np.allclose(J, Jfd, rtol=FD_RTOL, atol=FD_ATOL)


@pytest.mark.parametrize("model", MODELS, ids=["pendulum", "arm"])
def test_jdot_qdot_matches_finite_differences(model):
    rng = np.random.default_rng(5)
    eps = 1e-6
    for qi, dqi in zip(rng.uniform(-3, 3, (200, model.n)), rng.normal(0, 2, (200, model.n)), strict=False):
        fd = (model.task_jacobian(qi + eps * dqi) - model.task_jacobian(qi - eps * dqi)) / (2 * eps) @ dqi
        assert np.allclose(model.task_jdot_qdot(qi, dqi), fd, rtol=FD_RTOL, atol=FD_ATOL * (1 + dqi @ dqi))


@pytest.mark.parametrize("model", MODELS, ids=["pendulum", "arm"])
def test_gravity_is_gradient_of_potential_energy(model):
    rng = np.random.default_rng(6)
    eps = 1e-6
    for qi, mi in zip(rng.uniform(-3, 3, (200, model.n)), sample_masses(rng, model, 200), strict=False):
        fd = np.array([
            (model.potential_energy(qi + eps * e, mi) - model.potential_energy(qi - eps * e, mi)) / (2 * eps)
            for e in np.eye(model.n)
        ])
        assert np.allclose(model.gravity(qi, mi), fd, rtol=FD_RTOL, atol=FD_ATOL * (1 + np.abs(fd).max()))


def test_rk4_helper_matches_energy_balance_with_torque():
    """dE_total/dt = qdot^T u: the integrator used by the tests is accurate to the step."""
    rng = np.random.default_rng(7)
    q, dq, m = np.array([1.5, 0.2]), np.array([0.3, -0.4]), np.array([2.0, 0.5])
    u = np.array([3.0, -1.0])
    dt = 1e-4
    W = 0.0
    Et0 = ARM.kinetic_energy(q, dq, m) + ARM.potential_energy(q, m)
    for _ in range(2000):
        q1, dq1 = rk4_step(ARM, q, dq, u, m, dt)
        W += 0.5 * dt * (dq @ u + dq1 @ u)
        q, dq = q1, dq1
    Et1 = ARM.kinetic_energy(q, dq, m) + ARM.potential_energy(q, m)
    assert abs((Et1 - Et0) - W) < 1e-6
    assert rng is not None


def test_derived_pendulum_bounds_cover_every_mass_in_range():
    b = pendulum_bounds((0.1, 10.0), PEND)
    rng = np.random.default_rng(8)
    for m in log_uniform(rng, 0.1, 10.0, 2000):
        th, w = rng.uniform(-math.pi, math.pi), rng.normal(0, 3)
        E = PEND.kinetic_energy([th], [w], [m])
        assert b.e_lo * w * w <= E * (1 + 1e-12) and E <= b.e_hi * w * w * (1 + 1e-12)
        assert abs(PEND.gravity([th], [m])[0]) <= b.g_max * (1 + 1e-12)
        assert b.s_lo <= m <= b.s_hi
    # extremes of the range are attained (the bounds are tight)
    assert b.g_max == pytest.approx(10.0 * PEND.g / PEND.length)


def test_derived_arm_bounds_cover_every_mass_in_range_and_schur_bound_holds_in_the_box():
    b = arm_bounds((0.1, 10.0), ARM)
    rng = np.random.default_rng(9)
    qs = sample_arm_inside(rng, 1500)
    masses = sample_masses(rng, ARM, 1500)
    masses[:4] = [[0.1, 0.1], [0.1, 10.0], [10.0, 0.1], [10.0, 10.0]]
    for qi, mi in zip(qs, masses, strict=False):
        lam = np.linalg.eigvalsh(ARM.inertia(qi, mi))
        assert b.e_lo <= lam[0] / 2 * (1 + 1e-12) and lam[1] / 2 <= b.e_hi * (1 + 1e-12)
        assert np.linalg.norm(ARM.gravity(qi, mi)) <= b.g_max * (1 + 1e-12)
        Ds = schur_true(ARM, qi, mi, 0)
        assert b.s_lo <= Ds * (1 + 1e-12) and Ds <= b.s_hi


def test_paper_table_ii_constants_do_not_cover_the_paper_mass_range():
    """Table II: c_u = 90 < m g / L = 98.1 N m at 10 kg and c_l = 0.1 > E/theta_dot^2 = 0.05 at 0.1 kg."""
    assert PAPER_PENDULUM.g_max < 10.0 * PEND.g / PEND.length
    assert PAPER_PENDULUM.e_lo > 0.1 / 2
