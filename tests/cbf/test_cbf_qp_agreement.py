"""Closed form and OSQP agree to 1e-6 on >= 10,000 random problems of every kind (incl. degenerate cases)."""

from __future__ import annotations

import numpy as np
import pytest
from tolerances import AGREE_TOL

from safe_energy_gym.cbf import OSQPProjector, project_position, solve_mfqp, solve_qp
from safe_energy_gym.cbf.qp import max_row_violation

N = 10_000


def _agree(u_cf, u_os):
    u_cf, u_os = np.asarray(u_cf), np.asarray(u_os)
    return np.abs(u_cf - u_os).max() <= AGREE_TOL * max(1.0, np.abs(u_cf).max())


def _position_problem(rng, n):
    """Rows (22), (23): psi00 + k01 qdot.u <= 0, psi00 + k11 qdot.u <= 0 (k01 >= k11 > 0)."""
    kind = rng.random()
    dq = rng.normal(0, 2, n)
    if kind < 0.05:
        dq[:] = 0.0  # qdot = 0: rows read psi00 <= 0
    k01 = float(np.exp(rng.uniform(-6, 0)))
    k11 = k01 * float(np.exp(rng.uniform(-6, 0)))
    psi00 = float(rng.normal(0, 100))
    if kind < 0.05:
        psi00 = -abs(psi00)
    elif kind < 0.10:
        psi00 = 0.0  # both rows active at the same point (identical normalised rows)
    u_ref = rng.normal(0, 100, n)
    if 0.10 <= kind < 0.15 and dq @ dq > 0:  # u_ref exactly on the binding boundary
        s_max = min(-psi00 / k01, -psi00 / k11)
        u_ref = u_ref - (dq @ u_ref - s_max) / (dq @ dq) * dq
    return psi00, k01, k11, dq, u_ref


@pytest.mark.parametrize("n", [1, 2])
def test_position_projection_closed_form_and_osqp_agree(n):
    rng = np.random.default_rng(40 + n)
    proj = OSQPProjector(n, 2)
    bad = 0
    for _ in range(N // 2):
        psi00, k01, k11, dq, u_ref = _position_problem(rng, n)
        u_cf = project_position(psi00, k01, k11, dq.tolist(), u_ref.tolist())
        sol, _ = proj.solve([k01 * dq, k11 * dq], [-psi00, -psi00], u_ref)
        bad += not _agree(u_cf, sol.x)
    assert bad == 0
    assert proj.fallbacks <= 0.01 * proj.solves, (proj.fallbacks, proj.last_status)


def test_velocity_projection_closed_form_and_osqp_agree():
    """(VC)-type rows: (1/gamma) psi00 + k a.u <= 0 for k in (k01, k11), a = J^-1 [1, gamma psi_hat]."""
    rng = np.random.default_rng(43)
    proj = OSQPProjector(2, 2)
    bad = 0
    for _ in range(N):
        a = rng.normal(0, 2, 2)
        gamma = float(rng.uniform(0.1, 1.0))
        k01 = float(np.exp(rng.uniform(-3, 6)))
        k11 = k01 * float(np.exp(rng.uniform(-8, 0)))
        psi00 = float(rng.normal(0, 1e3)) if rng.random() > 0.05 else 0.0
        u_ref = rng.normal(0, 200, 2)
        s_max = min(-psi00 / gamma / k01, -psi00 / gamma / k11)
        from safe_energy_gym.cbf import project_halfspace

        u_cf = project_halfspace(a.tolist(), s_max, u_ref.tolist())
        sol, _ = proj.solve([k01 * a, k11 * a], [-psi00 / gamma] * 2, u_ref)
        bad += not _agree(u_cf, sol.x)
    assert bad == 0
    assert proj.fallbacks <= 0.01 * proj.solves, proj.fallbacks


@pytest.mark.parametrize("n", [1, 2])
def test_mfqp_closed_form_and_osqp_agree(n):
    """(MFQP) with slack: CLF row (53) + both CBF rows (54), (55); u and delta compared."""
    rng = np.random.default_rng(44 + n)
    p = 1000.0
    proj = OSQPProjector(n, 3, slack_penalty=p)
    bad = 0
    cases = set()
    for _ in range(N // 2):
        psi1 = rng.normal(0, 3, n)
        psi0 = float(rng.normal(0, 50))
        dq = rng.normal(0, 2, n) if rng.random() > 0.05 else np.zeros(n)
        k01 = float(np.exp(rng.uniform(-4, 0)))
        k11 = k01 * float(np.exp(rng.uniform(-4, 0)))
        psi00 = float(rng.normal(0, 30))
        if not dq.any():
            psi00 = -abs(psi00)
        u_ref = rng.normal(0, 30, n) * (rng.random() < 0.7)
        s_max = min(-psi00 / k01, -psi00 / k11)
        cf = solve_mfqp(psi0, psi1, dq, s_max, p, u_ref)
        cases.add(cf.case)
        A = [[*list(psi1), -1.0], [*list(k01 * dq), 0.0], [*list(k11 * dq), 0.0]]
        sol, _ = proj.solve(A, [-psi0, -psi00, -psi00], u_ref)
        bad += not _agree((*cf.u, cf.delta), sol.x)
    assert bad == 0
    assert cases == {"none", "clf", "cbf", "clf+cbf"}
    assert proj.fallbacks <= 0.01 * proj.solves, proj.fallbacks


def test_multi_row_qp_with_torque_box_closed_form_and_osqp_agree():
    """Baseline-like: four rows (one HOCBF per face) plus |u_i| <= u_max_i; infeasible ones fall back (counted)."""
    rng = np.random.default_rng(47)
    u_max = [300.0, 300.0]
    proj = OSQPProjector(2, 4, u_max=u_max)
    bad = 0
    infeasible = 0
    for _ in range(N):
        A = rng.normal(0, 1, (4, 2))
        if rng.random() < 0.1:
            A[1] = -A[0]  # opposite faces of one axis: parallel rows (a slab)
        b = rng.normal(200, 150, 4)
        u_ref = rng.normal(0, 300, 2)
        cf = solve_qp(A, b, u_ref, u_max=u_max)
        before = proj.fallbacks
        sol, fb = proj.solve(A, b, u_ref)
        if not cf.feasible:
            infeasible += 1
            assert fb and proj.fallbacks == before + 1  # an infeasible QP is never silently accepted
            continue
        bad += not _agree(cf.x, sol.x)
        assert max_row_violation(A, b, sol.x, u_max) <= 1e-6 * (1 + np.abs(b).max())
    assert bad == 0
    assert 0 < infeasible < 0.2 * N
    assert proj.fallbacks - infeasible <= 0.01 * N, (proj.fallbacks, infeasible)


def test_osqp_extension_fast_path_equals_the_public_api_path():
    rng = np.random.default_rng(48)
    fast, public = OSQPProjector(2, 2), OSQPProjector(2, 2)
    public._core = None
    assert fast._core is not None
    for _ in range(500):
        psi00, k01, k11, dq, u_ref = _position_problem(rng, 2)
        a, _ = fast.solve([k01 * dq, k11 * dq], [-psi00, -psi00], u_ref)
        b, _ = public.solve([k01 * dq, k11 * dq], [-psi00, -psi00], u_ref)
        assert np.allclose(a.x, b.x, rtol=1e-9, atol=1e-9)
