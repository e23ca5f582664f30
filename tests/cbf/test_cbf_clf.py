"""PD-CLF (45)-(52), task-space form (71), and the MFQP (53)-(58): closed forms equal the generic solver."""

from __future__ import annotations

import math

import numpy as np
import pytest
from cbf_helpers import ARM, ARM_BOX, PEND, PEND_LIMITS, sample_arm_inside, sample_masses, sample_speeds

from safe_energy_gym.cbf import (
    clf_alpha,
    clf_row,
    compute_position_rows,
    mfqp_case_a,
    mfqp_case_c,
    mfqp_matrices,
    pd_clf_value,
    solve_mfqp,
    solve_qp,
)
from safe_energy_gym.models import arm_bounds, pendulum_bounds


def _close(a, b, scale=1.0):
    return np.allclose(a, b, rtol=1e-7, atol=1e-7 * max(1.0, scale))


def test_pd_torque_satisfies_clf_row_52_with_equality():
    rng = np.random.default_rng(30)
    for _ in range(500):
        n = int(rng.integers(1, 4))
        e, de = rng.normal(size=n), rng.normal(size=n)
        Kp, Kd = rng.uniform(1, 100, n), rng.uniform(1, 20, n)
        psi0, psi1 = clf_row(e, de, Kp, Kd, 0.5)
        u_pd = -Kp * e - Kd * de  # (51)
        assert psi0 + np.dot(psi1, u_pd) == pytest.approx(0.0, abs=1e-9 * (1 + abs(psi0)))
        assert np.allclose(psi1, clf_alpha(e, 0.5) * e + de)


def test_clf_value_is_positive_definite_when_k0_satisfies_49():
    rng = np.random.default_rng(31)
    for qi, mi in zip(rng.uniform(0.3, 2.8, (400, 2)), sample_masses(rng, ARM, 400), strict=False):
        D = ARM.inertia(qi, mi)
        kp = float(rng.uniform(1, 100))
        k0 = math.sqrt(kp * np.linalg.norm(D, 2)) / np.linalg.norm(D, 2) * 0.99  # (49)
        e, de = rng.normal(size=2), rng.normal(size=2)
        assert pd_clf_value(e, de, D, kp, k0) > 0.0


def test_task_space_clf_row_71_maps_task_forces_through_the_jacobian():
    """(71): psi_1 = (alpha e^T + e_dot^T) J^-T, so psi_1 . (J^T f) = (alpha e + e_dot) . f."""
    rng = np.random.default_rng(32)
    for q in sample_arm_inside(rng, 200):
        J = ARM.task_jacobian(q)
        e, de, f = rng.normal(size=2), rng.normal(size=2), rng.normal(size=2)
        psi0, psi1 = clf_row(e, de, 10.0, 2.0, 0.3, jinv_t=np.linalg.inv(J).T)
        assert np.dot(psi1, J.T @ f) == pytest.approx(np.dot(clf_alpha(e, 0.3) * e + de, f), rel=1e-9, abs=1e-12)
        assert psi0 == pytest.approx(np.dot(clf_alpha(e, 0.3) * e + de, 10.0 * e + 2.0 * de))


def _random_mfqp(rng, n):
    """Random CLF row and merged CBF half-space, spanning inactive/active/degenerate cases."""
    psi1 = rng.normal(0, 3, n)
    psi0 = float(rng.normal(0, 50))
    kind = rng.random()
    a = np.zeros(n) if kind < 0.05 else rng.normal(0, 3, n)
    if 0.05 <= kind < 0.1:
        a = psi1 * rng.uniform(-2, 2)  # CBF normal parallel to the CLF's u-part
    s_max = float(rng.normal(0, 50))
    if a @ a == 0:
        s_max = abs(s_max)
    p = float(np.exp(rng.uniform(-3, 8)))
    u_ref = rng.normal(0, 30, n) * (rng.random() < 0.8)
    return psi0, psi1, a, s_max, p, u_ref


def test_mfqp_closed_form_equals_generic_solver_with_reference_torque():
    rng = np.random.default_rng(33)
    seen = set()
    for _ in range(4000):
        n = int(rng.integers(1, 3))
        psi0, psi1, a, s_max, p, u_ref = _random_mfqp(rng, n)
        sol = solve_mfqp(psi0, psi1, a, s_max, p, u_ref)
        A, b = mfqp_matrices(psi0, psi1, [(-s_max, a)])
        ref = solve_qp(A, b, u_ref, slack_penalty=p)
        assert ref.feasible
        scale = np.abs(ref.x).max()
        assert _close(sol.u, ref.x[:n], scale), (sol, ref)
        assert sol.delta == pytest.approx(ref.x[n], rel=1e-7, abs=1e-7 * max(1.0, scale))
        seen.add(sol.case)
    assert seen == {"none", "clf", "cbf", "clf+cbf"}


def test_paper_cases_56_57_58_equal_the_generic_min_norm_solver():
    """u_ref = 0: case (a) is (56), case (c) is (57)-(58) with the ACTIVE original row (22) or (23)."""
    rng = np.random.default_rng(34)
    counts = {"clf": 0, "clf+cbf": 0, "cbf": 0}
    for q, dq in zip(sample_arm_inside(rng, 1500), sample_speeds(rng, 1500, 2, lo=0.05, hi=5.0, zero_frac=0), strict=False):
        rows = compute_position_rows(ARM, ARM_BOX, arm_bounds(), q, dq, float(np.exp(rng.uniform(0, 9))))
        e, de = ARM.task_point(q) - rng.uniform(-1, 1, 2) - [0, 1.2], ARM.task_jacobian(q) @ dq
        psi0, psi1 = clf_row(e, de, 50.0, 10.0, 0.3, jinv_t=np.linalg.inv(ARM.task_jacobian(q)).T)
        p = 1000.0  # Table III
        A, b = mfqp_matrices(psi0, psi1, [(rows.psi00, rows.psi01), (rows.psi00, rows.psi11)])
        ref = solve_qp(A, b, [0.0, 0.0], slack_penalty=p)
        sol = solve_mfqp(psi0, psi1, dq, rows.s_max, p)
        scale = np.abs(ref.x).max()
        assert _close((*sol.u, sol.delta), ref.x, scale)
        # the active row of (54)/(55): (23) when psi00 >= 0, else (22)
        x1 = rows.psi11 if rows.psi00 >= 0 else rows.psi01
        if sol.case == "clf":
            u, d = mfqp_case_a(psi0, psi1, p)
            assert _close((*u, d), ref.x, scale)
        elif sol.case == "clf+cbf":
            u, d = mfqp_case_c(psi0, psi1, rows.psi00, x1, p)
            assert _close((*u, d), ref.x, scale)
        elif sol.case == "cbf":
            nn = float(np.dot(x1, x1))
            u28 = -rows.psi00 * np.asarray(x1) / nn  # (b): (28)/(37) form, delta = 0
            assert _close(u28, ref.x[:2], scale) and abs(ref.x[2]) <= 1e-7 * max(1, scale)
        if sol.case in counts:
            counts[sol.case] += 1
    assert all(v > 0 for v in counts.values()), counts


def test_pendulum_mfqp_cases_equal_generic_solver():
    rng = np.random.default_rng(35)
    b = pendulum_bounds()
    for th, w in zip(rng.uniform(-1.5, 1.5, 1000), rng.normal(0, 3, 1000), strict=False):
        if w == 0:
            continue
        rows = compute_position_rows(PEND, PEND_LIMITS, b, [th], [w], 100.0)
        psi0, psi1 = clf_row([th - 1.4], [w], 100.0, 20.0, 0.5)
        sol = solve_mfqp(psi0, psi1, [w], rows.s_max, 1000.0)
        A, bb = mfqp_matrices(psi0, psi1, [(rows.psi00, rows.psi01), (rows.psi00, rows.psi11)])
        ref = solve_qp(A, bb, [0.0], slack_penalty=1000.0)
        assert _close((*sol.u, sol.delta), ref.x, np.abs(ref.x).max())


def test_mfqp_rejects_nonpositive_penalty():
    from safe_energy_gym.errors import InvalidParameterError

    with pytest.raises(InvalidParameterError, match="p > 0"):
        solve_mfqp(1.0, [1.0], [1.0], 0.0, 0.0)

