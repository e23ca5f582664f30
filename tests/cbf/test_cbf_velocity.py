"""Velocity RCBF (33)-(37), the pendulum law after (65), the arm's (74): derivatives and true conditions."""

from __future__ import annotations

import math

import numpy as np
import pytest
from cbf_helpers import (
    ARM,
    ARM_VEL,
    PEND,
    PEND_VEL,
    arm_spec,
    log_uniform,
    pend_spec,
    rk4_step,
    sample_arm_inside,
    sample_masses,
    schur_true,
    true_velocity_bdot,
)
from tolerances import CERT_RTOL, EXACT_TOL

from safe_energy_gym.cbf import (
    PaperFilter,
    arm_velocity_halfspace,
    pendulum_velocity_law_paper,
    project_halfspace,
    schur_complement,
    solve_qp,
    task_inertia,
    vc_min_norm_law,
    velocity_barrier,
    velocity_barrier_dot_reduced,
    velocity_rows,
    velocity_s_max,
)
from safe_energy_gym.models import PAPER_PENDULUM, arm_bounds, pendulum_bounds


def _pend_states(rng, N, v_d=0.65, h_hi=5.0):
    th = rng.uniform(-math.pi, math.pi, N)
    w = v_d - log_uniform(rng, 1e-3, h_hi, N)
    return th, w


def _bdot_64(th, w, T, m, v_d):
    """B = 1/(m h^2) of (64): B_dot = 2 (T + m g sin(theta)/L) / (m^2 h^3) (the left side of (65))."""
    h = v_d - w
    return 2.0 * (T + m * PEND.g / PEND.length * math.sin(th)) / (m * m * h**3), h


def _arm_vel_states(rng, N, v_d=0.5, workspace=False):
    qs = (np.column_stack([rng.uniform(-math.pi, math.pi, N), rng.uniform(-math.pi, math.pi, N)])
          if workspace else sample_arm_inside(rng, N))
    out = []
    for q in qs:
        J = ARM.task_jacobian(q)
        if abs(np.linalg.det(J)) < 0.05:
            continue
        v = np.array([v_d - log_uniform(rng, 1e-3, 2.0, 1)[0], rng.uniform(-1, 1)])
        out.append((q, np.linalg.solve(J, v)))
    return out


def _bv_true(model, limit, q, dq, m):
    J = model.task_jacobian(q)
    h = limit.v_max - float(J[limit.axis] @ dq)
    return velocity_barrier(h, schur_true(model, q, m, limit.axis))


@pytest.mark.parametrize("model,limit", [(PEND, PEND_VEL), (ARM, ARM_VEL)], ids=["pendulum", "arm"])
def test_velocity_barrier_dot_34_matches_finite_difference_along_true_dynamics(model, limit):
    rng = np.random.default_rng(20)
    dt = 1e-6
    states = (_arm_vel_states(rng, 60) if model.n == 2 else
              [(np.array([t]), np.array([w])) for t, w in zip(*_pend_states(rng, 60, h_hi=2.0), strict=False)])
    for (q, dq), m in zip(states, sample_masses(rng, model, len(states)), strict=False):
        u = rng.normal(0, 5, model.n)
        if limit.v_max - float(model.task_jacobian(q)[limit.axis] @ dq) < 0.05:
            continue
        qf, dqf = rk4_step(model, q, dq, u, m, dt)
        qb, dqb = rk4_step(model, q, dq, u, m, -dt)
        fd = (_bv_true(model, limit, qf, dqf, m) - _bv_true(model, limit, qb, dqb, m)) / (2 * dt)
        bdot, _, scale = true_velocity_bdot(model, limit, q, dq, u, m)
        assert bdot == pytest.approx(fd, rel=1e-4, abs=1e-6 * (1 + scale))


def test_velocity_barrier_dot_35_equals_34_in_task_coordinates():
    """(35) with the task-space Schur terms of (69)-(70): C_e p_dot + G_e = J^-T (C qdot + G) - D_e J_dot qdot."""
    rng = np.random.default_rng(21)
    for (q, dq), m in zip(_arm_vel_states(rng, 200), sample_masses(rng, ARM, 200), strict=False):
        u = rng.normal(0, 20, 2)
        J = ARM.task_jacobian(q)
        D = ARM.inertia(q, m)
        De = task_inertia(J, D)
        JiT = np.linalg.inv(J).T
        bias = JiT @ (ARM.coriolis(q, dq, m) @ dq + ARM.gravity(q, m)) - De @ ARM.task_jdot_qdot(q, dq)
        Ds, psi_v = schur_complement(De, axis=0)
        f = JiT @ u
        n_s = bias[0] + psi_v[0] * bias[1]
        u_eff = f[0] + psi_v[0] * f[1]
        eps = 1e-6
        Ds_dot = (schur_true(ARM, q + eps * dq, m, 0) - schur_true(ARM, q - eps * dq, m, 0)) / (2 * eps)
        h = ARM_VEL.v_max - float(J[0] @ dq)
        b35 = velocity_barrier_dot_reduced(h, Ds, Ds_dot, n_s, u_eff)
        b34, _, scale = true_velocity_bdot(ARM, ARM_VEL, q, dq, u, m)
        assert Ds == pytest.approx(schur_true(ARM, q, m, 0), rel=1e-9)
        assert b35 == pytest.approx(b34, rel=1e-6, abs=1e-8 * (1 + scale))


def test_schur_complement_is_inverse_of_the_inverse_inertia_entry():
    rng = np.random.default_rng(22)
    for _ in range(200):
        M = rng.normal(size=(3, 3))
        D = M @ M.T + 0.1 * np.eye(3)
        for axis in range(3):
            Ds, _ = schur_complement(D, axis)
            assert Ds == pytest.approx(1.0 / np.linalg.inv(D)[axis, axis], rel=1e-9)
        Ds2, psi = schur_complement(D[:2, :2], 0)
        assert Ds2 == pytest.approx(1.0 / np.linalg.inv(D[:2, :2])[0, 0], rel=1e-9)
        assert psi[0] == pytest.approx(-D[0, 1] / D[1, 1])


def test_pendulum_velocity_filter_satisfies_true_condition_65_for_all_masses():
    rng = np.random.default_rng(23)
    f = PaperFilter(pend_spec(PEND_VEL))
    th, w = _pend_states(rng, 3000)
    ms = sample_masses(rng, PEND, 3000)[:, 0]
    urs = rng.uniform(-500, 500, 3000)
    for t, wi, m, ur in zip(th, w, ms, urs, strict=False):
        (T,) = f.filter_tick([t], [wi], [ur])
        bdot, h = _bdot_64(t, wi, T, m, PEND_VEL.v_max)
        assert bdot <= f.c * h + CERT_RTOL * (abs(bdot) + f.c * h)


def test_rows_36_with_the_factor_4_certify_true_condition_for_the_pendulum():
    """(36) as implemented (factor h/h_v^2 = 4/(D_s^2 h^3) kept): B_v_dot <= c h for B_v = 1/h_v, all masses.
    (The rows as printed, factor 1, only certify B_v_dot <= 4 c h; on samples they happen to hold too because
    the drift bound c_u (h|v|/2 + |v|^2 + 1) is very loose for the pendulum.)"""
    rng = np.random.default_rng(24)
    b = pendulum_bounds()
    c = 100.0
    th, w = _pend_states(rng, 3000)
    ms = sample_masses(rng, PEND, 3000)
    active = 0
    for t, wi, m in zip(th, w, ms, strict=False):
        h = PEND_VEL.v_max - wi
        ur = [float(rng.uniform(-500, 500))]
        p00, k01, k11 = velocity_rows(h, wi * wi, b, c)
        u = project_halfspace([1.0], velocity_s_max(p00, k01, k11), ur)
        active += u[0] != ur[0]
        bdot, hh, scale = true_velocity_bdot(PEND, PEND_VEL, np.array([t]), np.array([wi]), np.array(u), m)
        assert bdot <= c * hh + CERT_RTOL * (scale + c * hh)
    assert active > 100


def test_law_after_65_verbatim_holds_with_derived_constants_and_fails_with_table_ii_at_10kg():
    rng = np.random.default_rng(25)
    N = 3000
    th = math.pi / 2 + rng.normal(0, 0.2, N)  # gravity pulls hardest near the horizontal
    w = PEND_VEL.v_max - log_uniform(rng, 1e-2, 1.0, N)
    b = pendulum_bounds()
    bad_paper = bad_derived = 0
    for t, wi in zip(th, w, strict=False):
        for m in (0.1, 1.0, 10.0):
            T = pendulum_velocity_law_paper(wi, PEND_VEL.v_max, b.c_l, b.c_u, 100.0)
            bdot, h = _bdot_64(t, wi, T, m, PEND_VEL.v_max)
            bad_derived += bdot > 100.0 * h + CERT_RTOL * (abs(bdot) + 100 * h)
        T = pendulum_velocity_law_paper(wi, PEND_VEL.v_max, PAPER_PENDULUM.c_l, PAPER_PENDULUM.c_u, 100.0)
        bdot, h = _bdot_64(t, wi, T, 10.0, PEND_VEL.v_max)
        bad_paper += bdot > 100.0 * h + CERT_RTOL * (abs(bdot) + 100 * h)
    assert bad_derived == 0
    assert bad_paper > 0.2 * N


def test_law_after_65_equals_generic_min_norm_solver():
    rng = np.random.default_rng(26)
    for _ in range(2000):
        wi = 0.65 - float(log_uniform(rng, 1e-3, 8.0, 1)[0])
        c_l, c_u, c = float(rng.uniform(0.01, 1)), float(rng.uniform(1, 100)), float(rng.uniform(1, 1e3))
        T = pendulum_velocity_law_paper(wi, 0.65, c_l, c_u, c)
        h = 0.65 - wi
        ref = solve_qp([[1.0]], [-c_u + 0.5 * c * c_l**2 * h**4], [0.0])
        assert T == pytest.approx(ref.x[0], rel=EXACT_TOL, abs=EXACT_TOL)


def test_vc_min_norm_law_37_equals_generic_solver():
    rng = np.random.default_rng(27)
    for _ in range(3000):
        k = int(rng.integers(0, 3))
        psi_hat = rng.normal(0, 2, k)
        gamma = float(rng.uniform(0.05, 1.0))
        psi10 = float(rng.normal(0, 10))
        psi11 = float(np.exp(rng.uniform(-5, 5)))
        u = vc_min_norm_law(psi10, psi11, psi_hat, gamma)
        row = [psi11] + [psi11 * gamma * v for v in psi_hat]
        ref = solve_qp([row], [-psi10 / gamma], [0.0] * (1 + k))
        assert np.allclose(u, ref.x, rtol=1e-9, atol=1e-9 * (1 + np.abs(ref.x).max()))


def test_arm_halfspace_float_formulas_match_numpy_task_inertia():
    rng = np.random.default_rng(28)
    b = arm_bounds()
    for q, dq in _arm_vel_states(rng, 300):
        J = ARM.task_jacobian(q)
        Dh = ARM.inertia(q, (1.0, 1.0))
        dp = J @ dq
        h = 0.5 - dp[0]
        a_u, s_max, _ = arm_velocity_halfspace(J.tolist(), dp.tolist(), h, Dh.tolist(), b, 1e8, 0.9, 0)
        De = task_inertia(J, Dh)
        _, psi_hat = schur_complement(De, 0)
        a_ref = np.linalg.inv(J) @ np.array([1.0, 0.9 * psi_hat[0]])
        assert np.allclose(a_u, a_ref, rtol=1e-9, atol=1e-12)
        p00, k01, k11 = velocity_rows(h, float(dp @ dp), b, 1e8)
        assert s_max == pytest.approx(min(-p00 / 0.9 / k01, -p00 / 0.9 / k11))


def test_arm_velocity_row_74_is_not_a_guarantee_measured_failure_rate():
    """MEASURED, not hidden: the paper's (74) (derived s_lo, s_hi, lumped c_u = 310 N m, c = 1e8, gamma = 0.9,
    nominal 1 kg links) violates B_v_dot <= c h along the true dynamics. Over the whole workspace (|det J| >=
    0.05) the min-norm law (u_ref = 0, i.e. (37) with J^-T) fails on ~2 % of states (masses 0.1-10 kg per link),
    the filter form with u_ref ~ U(-500, 500) N m on ~1.5 %; inside the ArmReach box ~0.03-0.15 %. Failures
    concentrate where m1/m2 is far from the nominal 1 (psi_v != psi_hat_v) and near singularities (D_s, G_s
    unbounded: Property 2 holds only on compact sets away from det J = 0)."""
    rng = np.random.default_rng(29)
    f = PaperFilter(arm_spec(ARM_VEL))
    states = _arm_vel_states(rng, 3000, workspace=True)
    ms = sample_masses(rng, ARM, len(states))
    bad = {"min-norm": 0, "filter": 0}
    for (q, dq), m in zip(states, ms, strict=False):
        for mode in bad:
            ur = [0.0, 0.0] if mode == "min-norm" else rng.uniform(-500, 500, 2).tolist()
            u = f.filter_tick(q.tolist(), dq.tolist(), ur)
            bdot, h, scale = true_velocity_bdot(ARM, ARM_VEL, q, dq, np.array(u), m)
            bad[mode] += bdot > f.c * h + 1e-6 * (scale + f.c * h)
    rates = {k: v / len(states) for k, v in bad.items()}
    assert 0.002 < rates["min-norm"] < 0.08, rates
    assert 0.002 < rates["filter"] < 0.08, rates
