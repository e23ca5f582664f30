"""Hypothesis properties of the projections: feasible, idempotent, unchanged when already safe, optimal."""

from __future__ import annotations

import math

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from safe_energy_gym.cbf import project_halfspace, project_position, solve_mfqp, solve_qp
from safe_energy_gym.cbf.qp import max_row_violation

fin = st.floats(-1e3, 1e3, allow_nan=False, allow_infinity=False, allow_subnormal=False)
pos = st.floats(1e-6, 1.0, allow_nan=False)
# normals: exactly 0 or of magnitude >= 1e-6 (the test's own numpy norms must not overflow)
nrm = fin.filter(lambda x: x == 0.0 or abs(x) >= 1e-6)
vec = st.integers(1, 3).flatmap(lambda n: st.tuples(st.lists(nrm, min_size=n, max_size=n),
                                                     st.lists(fin, min_size=n, max_size=n)))
SET = settings(max_examples=300, deadline=None)


def _tol(*xs):
    return 1e-9 * (1.0 + max(abs(v) for x in xs for v in (x if hasattr(x, "__len__") else [x])))


@SET
@given(vec, fin, pos, pos)
def test_position_projection_is_feasible_idempotent_and_keeps_safe_references(ab, psi00, k01, r):
    dq, u_ref = ab
    k11 = k01 * r
    u = project_position(psi00, k01, k11, dq, u_ref)
    tol = _tol(u, u_ref, [psi00 / k11]) * (1 + np.abs(dq).sum())
    # feasible for both rows (22), (23)
    for k in (k01, k11):
        assert psi00 + k * float(np.dot(dq, u)) <= tol * k + 1e-12 * abs(psi00) or not any(dq)
    # idempotent
    assert np.allclose(project_position(psi00, k01, k11, dq, list(u)), u, rtol=1e-9, atol=tol)
    # unchanged when already safe
    if not any(dq) or all(psi00 + k * float(np.dot(dq, u_ref)) <= 0 for k in (k01, k11)):
        assert tuple(u) == tuple(u_ref)
    # the change is along qdot only (the projection onto a half-space with normal qdot)
    d = np.subtract(u, u_ref)
    if any(dq) and np.linalg.norm(d) > 0 and np.linalg.norm(dq) > 0:
        cos = abs(np.dot(d, dq)) / (np.linalg.norm(d) * np.linalg.norm(dq))
        assert cos > 1 - 1e-9


@SET
@given(vec, fin)
def test_halfspace_projection_is_no_farther_than_any_feasible_point(ab, s_max):
    a, u_ref = ab
    u = project_halfspace(a, s_max, u_ref)
    if any(a):
        assert np.dot(a, u) <= s_max + _tol(u, [s_max]) * (1 + np.abs(a).sum())
        # any other feasible point (here: u shifted along a feasible direction) is not closer
        rng = np.random.default_rng(abs(hash((tuple(a), s_max))) % 2**32)
        for _ in range(5):
            v = np.asarray(u) + rng.normal(size=len(a))
            if np.dot(a, v) <= s_max:
                assert np.linalg.norm(v - u_ref) >= np.linalg.norm(np.subtract(u, u_ref)) - _tol(u, u_ref)


rows = st.integers(1, 3).flatmap(
    lambda n: st.tuples(
        st.lists(st.lists(nrm.map(lambda x: x / 100.0), min_size=n, max_size=n), min_size=1, max_size=4),
        st.lists(st.floats(-100, 100, allow_nan=False), min_size=4, max_size=4),
        st.lists(st.floats(-300, 300, allow_nan=False), min_size=n, max_size=n),
        st.booleans(),
    )
)


@SET
@given(rows)
def test_generic_qp_is_feasible_or_flagged_idempotent_and_never_nan(data):
    A, b, u_ref, boxed = data
    b = b[: len(A)]
    u_max = [200.0] * len(u_ref) if boxed else None
    sol = solve_qp(A, b, u_ref, u_max=u_max)
    assert all(np.isfinite(sol.x))
    viol = max_row_violation(A, b, sol.x, u_max)
    if sol.feasible:
        scale = 1 + max(abs(v) for v in b + u_ref) + max(abs(v) for v in sol.x) * max(abs(v) for r in A for v in r)
        assert viol <= 1e-9 * scale
        again = solve_qp(A, b, sol.x, u_max=u_max)
        assert np.allclose(again.x, sol.x, rtol=1e-8, atol=1e-7)
        if max_row_violation(A, b, u_ref, u_max) <= 0:
            assert np.allclose(sol.x, u_ref, rtol=0, atol=1e-9 * (1 + np.abs(u_ref).max()))
    else:
        assert sol.max_violation > 0
        if u_max is not None:
            assert all(abs(v) <= m * (1 + 1e-9) for v, m in zip(sol.x, u_max, strict=False))


@SET
@given(st.integers(1, 2).flatmap(lambda n: st.tuples(
    fin, st.lists(fin, min_size=n, max_size=n), st.lists(fin, min_size=n, max_size=n), fin,
    st.floats(1e-2, 1e4), st.lists(fin, min_size=n, max_size=n))))
def test_mfqp_solution_is_feasible_and_a_fixed_point(data):
    psi0, psi1, a, s_max, p, u_ref = data
    if not any(a):
        s_max = abs(s_max)
    sol = solve_mfqp(psi0, psi1, a, s_max, p, u_ref)
    assert all(np.isfinite(sol.u)) and np.isfinite(sol.delta)
    tol = 1e-7 * (1 + abs(psi0) + abs(s_max) + np.abs(u_ref).max() + np.abs(sol.u).max())
    assert psi0 + np.dot(psi1, sol.u) <= sol.delta * (1 + 1e-9) + tol * (1 + np.abs(psi1).sum())
    assert sol.delta >= -tol
    if not sol.feasible:  # honest: the CBF row has no float solution (|s_max| / |a| overflows)
        assert sol.case == "infeasible" and s_max < 0 and abs(s_max / math.hypot(*a)) > 1e250
        return
    assert np.dot(a, sol.u) <= s_max + tol * (1 + np.abs(a).sum())


def test_mfqp_clf_row_holds_when_psi1_is_parallel_to_a_tiny_cbf_normal():
    """Found by hypothesis (whole tests/cbf run): psi1 || a with |a| ~ 1e-222 puts u near 1e221; the
    rounding left by projecting psi1 off a tilted u by 1e-7 relative and broke psi0 + psi1.u <= delta."""
    sol = solve_mfqp(0.0, [876.0, 876.0], [-1.937352112110121e-222] * 2, -1.0, 508.0, [0.0, 0.0])
    assert sol.feasible and sol.case == "clf+cbf"
    lhs = float(np.dot([876.0, 876.0], sol.u))
    assert lhs <= sol.delta * (1 + 1e-12)
    assert float(np.dot([-1.937352112110121e-222] * 2, sol.u)) <= -1.0 * (1 - 1e-12)


def test_mfqp_reports_a_numerically_infeasible_cbf_row_instead_of_ignoring_it():
    """Found by hypothesis on a fresh clone: a = [2.2e-308], s_max = -4 needs u <= -1.8e308."""
    sol = solve_mfqp(0.0, [0.0], [2.2e-308], -4.0, 1.0, [0.0])
    assert not sol.feasible and sol.case == "infeasible" and np.isfinite(sol.u).all()
    sol = solve_mfqp(0.0, [1.0], [0.0], -1.0, 1.0, [0.0])  # a = 0, s_max < 0: empty half-space
    assert not sol.feasible
    assert solve_mfqp(0.0, [1.0], [0.0], 1.0, 1.0, [0.0]).feasible  # a = 0, s_max >= 0: no restriction


def test_projections_rescale_normals_whose_square_underflows():
    """|a|^2 underflows to 0 for a ~ 1e-200, yet the row is a real constraint: it must still be enforced."""
    u = project_halfspace([1e-200, 0.0], -1.0, [0.0, 0.0])
    assert u[0] * 1e-200 <= -1.0 * (1 - 1e-12) and np.isfinite(u).all()
    u = project_position(1.0, 1.0, 0.5, [1e-200], [0.0])
    assert 1.0 + 0.5 * u[0] * 1e-200 <= 1e-12
    sol = solve_mfqp(0.0, [0.0], [1e-200], -1.0, 1.0, [0.0])
    assert np.isfinite(sol.u).all() and sol.u[0] * 1e-200 <= -1.0 * (1 - 1e-12)
