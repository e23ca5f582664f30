"""Position RCBF (14)-(28): derivatives by finite differences, the true CBF condition for all masses."""

from __future__ import annotations

import math

import numpy as np
import pytest
from cbf_helpers import (
    ARM,
    ARM_BOX,
    PEND,
    PEND_LIMITS,
    UNLIMITED,
    arm_spec,
    pend_spec,
    position_barrier_true,
    rk4_step,
    sample_arm_inside,
    sample_masses,
    sample_pendulum_inside,
    sample_speeds,
    true_position_bdot,
)
from tolerances import CERT_RTOL, EXACT_TOL, FD_ATOL, FD_RTOL

from safe_energy_gym.cbf import (
    PaperFilter,
    composed_h,
    compute_position_rows,
    pendulum_position_law_paper,
    position_min_norm_law,
    position_rows,
    position_rows_batch,
    project_position,
    project_position_batch,
    solve_qp,
)
from safe_energy_gym.models import PAPER_PENDULUM, arm_bounds, pendulum_bounds

CASES = [(PEND, PEND_LIMITS, sample_pendulum_inside), (ARM, ARM_BOX, sample_arm_inside)]
IDS = ["pendulum", "arm"]


def _h(model, limits, q):
    return composed_h(limits, model.task_point(q).tolist(), model.task_jacobian(q).tolist())


@pytest.mark.parametrize("model,limits,sampler", CASES, ids=IDS)
def test_grad_h_of_composed_constraint_matches_finite_differences(model, limits, sampler):
    rng = np.random.default_rng(10)
    eps = 1e-6
    for q in sampler(rng, 300):
        h, gq, factors = _h(model, limits, q)
        assert h == pytest.approx(math.prod(factors))
        fd = [(_h(model, limits, q + eps * e)[0] - _h(model, limits, q - eps * e)[0]) / (2 * eps) for e in np.eye(model.n)]
        assert np.allclose(gq, fd, rtol=FD_RTOL, atol=FD_ATOL)


def test_pendulum_composition_is_the_papers_h():
    for th in np.linspace(-1.5, 1.5, 31):
        assert _h(PEND, PEND_LIMITS, np.array([th]))[0] == pytest.approx((math.pi / 2) ** 2 - th**2)


@pytest.mark.parametrize("model,limits,sampler", CASES, ids=IDS)
def test_lie_derivative_lfh_equals_time_derivative_of_h_along_motion(model, limits, sampler):
    rng = np.random.default_rng(11)
    b = pendulum_bounds() if model.n == 1 else arm_bounds()
    eps = 1e-6
    for q, dq in zip(sampler(rng, 200), sample_speeds(rng, 200, model.n, hi=3.0), strict=False):
        rows = compute_position_rows(model, limits, b, q, dq, 1.0)
        fd = (_h(model, limits, q + eps * dq)[0] - _h(model, limits, q - eps * dq)[0]) / (2 * eps)
        assert rows.lfh == pytest.approx(fd, rel=FD_RTOL, abs=FD_ATOL)


@pytest.mark.parametrize("model,limits,sampler", CASES, ids=IDS)
def test_barrier_dot_eq20_matches_finite_difference_along_true_dynamics(model, limits, sampler):
    rng = np.random.default_rng(12)
    dt = 1e-5
    qs = sampler(rng, 60)
    for q, dq, m in zip(qs, sample_speeds(rng, 60, model.n, hi=2.0), sample_masses(rng, model, 60), strict=False):
        if min(_h(model, limits, q)[2]) < 1e-2:
            continue  # keep the FD step well inside the set
        u = rng.normal(0, 20, model.n)
        qf, dqf = rk4_step(model, q, dq, u, m, dt)
        qb, dqb = rk4_step(model, q, dq, u, m, -dt)
        fd = (position_barrier_true(model, limits, qf, dqf, m) - position_barrier_true(model, limits, qb, dqb, m)) / (2 * dt)
        bdot, _, scale = true_position_bdot(model, limits, q, dq, u, m)
        assert bdot == pytest.approx(fd, rel=1e-4, abs=1e-6 * (1 + scale))


@pytest.mark.parametrize("model,limits,sampler,spec", [
    (PEND, PEND_LIMITS, sample_pendulum_inside, pend_spec(PEND_LIMITS, u_max=UNLIMITED)),
    (ARM, ARM_BOX, sample_arm_inside, arm_spec(ARM_BOX, u_max=UNLIMITED)),
], ids=IDS)
def test_filtered_torque_satisfies_true_cbf_condition_for_all_masses(model, limits, sampler, spec):
    """Derived bounds, masses log-uniform in [0.1, 10] kg (each link), random u_ref: B_p_dot <= c h exactly."""
    rng = np.random.default_rng(13)
    N = 3000
    f = PaperFilter(spec)
    qs = sampler(rng, N)
    dqs = sample_speeds(rng, N, model.n)
    ms = sample_masses(rng, model, N)
    urs = rng.uniform(-500, 500, (N, model.n)) * log_uniform_scale(rng, N)
    for q, dq, m, ur in zip(qs, dqs, ms, urs, strict=False):
        u = f.filter_tick(q.tolist(), dq.tolist(), ur.tolist())
        bdot, h, scale = true_position_bdot(model, limits, q, dq, u, m)
        assert bdot <= f.c * h + CERT_RTOL * (scale + f.c * h)


def log_uniform_scale(rng, N):
    return np.exp(rng.uniform(math.log(1e-2), math.log(1e3), (N, 1)))


@pytest.mark.parametrize("model,limits,sampler", CASES, ids=IDS)
def test_projection_satisfies_both_rows_22_23_and_is_closest(model, limits, sampler):
    rng = np.random.default_rng(14)
    b = pendulum_bounds() if model.n == 1 else arm_bounds()
    for q, dq in zip(sampler(rng, 500), sample_speeds(rng, 500, model.n), strict=False):
        rows = compute_position_rows(model, limits, b, q, dq, 100.0)
        ur = rng.normal(0, 200, model.n).tolist()
        u = project_position(rows.psi00, rows.k01, rows.k11, dq.tolist(), ur)
        A, bb = rows.as_matrix()
        for a, bi in zip(A, bb, strict=False):
            assert np.dot(a, u) <= bi + CERT_RTOL * (abs(bi) + np.abs(a) @ np.abs(u))
        ref = solve_qp([list(a) for a in A], list(bb), ur)
        assert np.allclose(u, ref.x, rtol=1e-7, atol=1e-7)


def test_zero_velocity_leaves_reference_unchanged_because_rows_reduce_to_minus_c_h():
    b = pendulum_bounds()
    rows = compute_position_rows(PEND, PEND_LIMITS, b, [1.2], [0.0], 100.0)
    h = (math.pi / 2) ** 2 - 1.2**2
    assert rows.psi00 == pytest.approx(-100.0 * h)
    assert project_position(rows.psi00, rows.k01, rows.k11, [0.0], [1e6]) == (1e6,)


@pytest.mark.parametrize("model,limits,sampler", CASES, ids=IDS)
def test_min_norm_law_28_equals_generic_solver_and_satisfies_both_rows(model, limits, sampler):
    rng = np.random.default_rng(15)
    b = pendulum_bounds() if model.n == 1 else arm_bounds()
    active = 0
    for q, dq in zip(sampler(rng, 600), sample_speeds(rng, 600, model.n, zero_frac=0.0), strict=False):
        rows = compute_position_rows(model, limits, b, q, dq, 100.0)
        u28 = position_min_norm_law(rows.psi00, rows.k11, dq.tolist())
        # (PQP): min |u|^2 s.t. (PC) only
        ref = solve_qp([list(rows.psi11)], [-rows.psi00], [0.0] * model.n)
        assert np.allclose(u28, ref.x, rtol=EXACT_TOL * 1e2, atol=EXACT_TOL * (1 + np.abs(ref.x).max()))
        A, bb = rows.as_matrix()  # Corollary 1: (22) holds too
        for a, bi in zip(A, bb, strict=False):
            assert np.dot(a, u28) <= bi + CERT_RTOL * (abs(bi) + np.abs(a) @ np.abs(u28))
        active += rows.psi00 >= 0
    assert 0 < active < 600  # both branches of (28) were exercised


def test_batched_projection_equals_scalar_projection():
    rng = np.random.default_rng(16)
    N = 1024
    b = arm_bounds()
    h = np.exp(rng.uniform(-6, 0, N))
    lfh = rng.normal(0, 1, N)
    dq = sample_speeds(rng, N, 2)
    ur = rng.normal(0, 300, (N, 2))
    p00, k01, k11 = position_rows_batch(h, lfh, np.einsum("ij,ij->i", dq, dq), b, 1e4)
    out = project_position_batch(p00, k01, k11, dq, ur)
    for i in range(N):
        s = position_rows(h[i], lfh[i], float(dq[i] @ dq[i]), b, 1e4)
        assert np.allclose(s, (p00[i], k01[i], k11[i]), rtol=1e-12)
        assert np.allclose(out[i], project_position(*s, dq[i].tolist(), ur[i].tolist()), rtol=1e-10, atol=1e-9)


def test_table_ii_constants_violate_true_condition_at_10kg_near_the_boundary():
    """Table II's lumped c_u = 90 < m g / L = 98.1 N m: at 10 kg the rows (22)-(23) are not a guarantee.
    Measured ~0.4 % of states sampled near the boundary at small speed violate; derived bounds: none."""
    rng = np.random.default_rng(18)
    N = 4000
    th = sample_pendulum_inside(rng, N)
    w = sample_speeds(rng, N, 1, lo=1e-4, hi=0.05)
    counts = []
    for bounds in (PAPER_PENDULUM, pendulum_bounds()):
        f = PaperFilter(pend_spec(PEND_LIMITS, u_max=UNLIMITED), bounds=bounds)
        bad = 0
        for i in range(N):
            u = f.filter_tick(th[i].tolist(), w[i].tolist(), [0.0])
            bdot, h, scale = true_position_bdot(PEND, PEND_LIMITS, th[i], w[i], u, [10.0])
            bad += bdot > f.c * h + CERT_RTOL * (scale + f.c * h)
        counts.append(bad)
    assert counts[0] > 0 and counts[1] == 0


def test_paper_law_after_63_violates_true_condition_measured_failure_rate():
    """The law printed after (63) drops (1+E)^-2 of (61) and bounds theta_dot m g sin/L by c_u theta_dot (wrong
    for theta_dot < 0). Measured: ~19 % of sampled states (masses 0.1-10 kg, c = 100) violate (62), with the
    paper's c_u = 90 and with the derived c_u = 98.1 alike."""
    rng = np.random.default_rng(17)
    N = 3000
    th = sample_pendulum_inside(rng, N)[:, 0]
    w = sample_speeds(rng, N, 1)[:, 0]
    m = sample_masses(rng, PEND, N)[:, 0]
    for c_u in (90.0, pendulum_bounds().c_u):
        bad = 0
        for i in range(N):
            T = pendulum_position_law_paper(th[i], w[i], c_u, 100.0)
            bdot, h, scale = true_position_bdot(PEND, PEND_LIMITS, th[i:i + 1], w[i:i + 1], [T], m[i:i + 1])
            bad += bdot > 100.0 * h + CERT_RTOL * (scale + 100.0 * h)
        assert 0.10 < bad / N < 0.30
