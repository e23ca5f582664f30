"""The compiled helpers of the general filter (cbf/sampled/kernels.py) against numpy's own linear algebra
and against their definitions: adjugate and determinant at every size (explicit n <= 3, LU above),
Jacobi's smallest eigenvalue, the early-stopping violation bound and the projection's optimality."""

from __future__ import annotations

import numpy as np
import pytest

from safe_energy_gym.cbf.sampled import kernels as K

RTOL = 1e-10  # float64 rounding of differently ordered small sums, conditioned SPD matrices


def _spd(rng, n):
    A = rng.normal(size=(n, n))
    return A @ A.T + 0.1 * np.eye(n)


@pytest.mark.parametrize("n", [1, 2, 3, 4, 6])
def test_adjugate_times_faces_is_det_times_inverse_at_every_size(n):
    rng = np.random.default_rng(n)
    for _ in range(20):
        D = _spd(rng, n)
        C = rng.normal(size=(n, 3))
        out = np.empty((n, 3))
        det = K.adjugate_det(D, C, out)
        np.testing.assert_allclose(det, np.linalg.det(D), rtol=RTOL)
        np.testing.assert_allclose(out, np.linalg.det(D) * np.linalg.solve(D, C), rtol=RTOL, atol=RTOL * np.abs(out).max())
        adj = np.empty((n, n))
        assert K.adjugate(D, adj) == pytest.approx(det, rel=RTOL)
        np.testing.assert_allclose(adj @ D, det * np.eye(n), atol=RTOL * abs(det) * np.abs(D).max() * n)


@pytest.mark.parametrize("n", [1, 2, 3, 5])
def test_jacobi_smallest_eigenvalue_equals_eigvalsh_including_ill_conditioned_matrices(n):
    rng = np.random.default_rng(10 + n)
    for scale in (1.0, 1e-4, 1e4):
        for _ in range(20):
            Q, _ = np.linalg.qr(rng.normal(size=(n, n)))
            lam = np.exp(rng.uniform(np.log(1e-6), 0.0, n)) * scale
            D = (Q * lam) @ Q.T
            D = 0.5 * (D + D.T)
            assert K.lambda_min(D) == pytest.approx(np.linalg.eigvalsh(D)[0], rel=1e-8, abs=1e-13 * scale)


def test_violation_stops_early_only_at_or_above_the_stop_and_is_exact_below_it():
    rng = np.random.default_rng(3)
    R, n, E, Kb = 40, 3, 4, 5
    BA = rng.normal(size=(R, n, E))
    Ba = rng.normal(size=(R, E))
    Bd = rng.uniform(0.5, 2.0, R)
    sub = np.repeat(np.arange(Kb), R // Kb)
    pos = np.arange(E)
    sg = rng.choice([-1.0, 1.0], E)
    c0 = rng.normal(size=E)
    thr = rng.normal(size=(E, Kb))
    for _ in range(50):
        u = rng.normal(size=n)
        full = K.violation(BA, Ba, Bd, sub, pos, sg, c0, thr, u)
        for stop in (full - 1.0, full, full + 1e-12, full + 1.0, np.inf):
            v = K.violation_above(BA, Ba, Bd, sub, pos, sg, c0, thr, u, stop)
            if full < stop:
                assert v == full
            else:
                assert stop <= v <= full


def test_projection_is_feasible_and_no_feasible_point_nearby_is_closer():
    rng = np.random.default_rng(4)
    for _ in range(100):
        n = int(rng.integers(2, 5))
        G = rng.normal(size=(8, n))
        h = rng.uniform(0.1, 1.0, 8)  # 0 is feasible
        u_ref = rng.normal(size=n) * 3.0
        x, ok = K.project(u_ref, G, h, 1e-12, 200)
        assert ok and np.all(G @ x <= h + 1e-9)
        d = np.linalg.norm(x - u_ref)
        for _ in range(200):  # feasible perturbations are never closer to u_ref
            y = x + rng.normal(size=n) * 1e-3
            if np.all(G @ y <= h):
                assert np.linalg.norm(y - u_ref) >= d - 1e-12
