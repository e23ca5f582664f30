"""The general filter's worst case over the scale box (Bernstein form, cbf/sampled/bernstein.py) against a
dense grid, its rows' sufficiency, the old branch-and-bound bound, and the exact polyhedral projection."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from safe_energy_gym.cbf.qp2 import project_polygon
from safe_energy_gym.cbf.sampled.bernstein import BernsteinGrid, ScalePartition, face_coefficients, max_value
from safe_energy_gym.cbf.sampled.qpn import project_polyhedron
from safe_energy_gym.cbf.sampled.worst_case import ScaleContext, upper_bound
from safe_energy_gym.models import PlanarChain, TwoLinkArm

MODELS = {"arm": TwoLinkArm(), "chain3-rod": PlanarChain((0.5, 0.4, 0.3), link="rod", armature=0.01),
          "chain3-point": PlanarChain((0.5, 0.4, 0.3), link="point")}


def _L(model, q, dq, u, c, c0, s):
    D0, Ds = model.inertia_basis(q)
    b0, bs = model.bias_basis(q, dq)
    D = D0 + sum(si * Di for si, Di in zip(s, Ds, strict=True))
    b = b0 + sum(si * bi for si, bi in zip(s, bs, strict=True))
    return float(c @ np.linalg.solve(D, u - b)) + c0


def _case(model, rng, splits):
    n, p = model.n, model.n_params
    q, dq, u = rng.uniform(-3, 3, n), rng.normal(0, 2, n), rng.uniform(-300, 300, n)
    c, c0 = rng.normal(size=n), float(rng.normal())
    D0, Ds = model.inertia_basis(q)
    b0, bs = model.bias_basis(q, dq)
    part = ScalePartition([0.1] * p, [10.0] * p, splits)
    grid = BernsteinGrid(p, n)
    BA, Ba, Bd, sub, _ = face_coefficients(grid, D0, np.array(Ds), b0, np.array(bs), c[:, None], part.lo, part.hi)
    return q, dq, u, c, c0, (BA[:, :, 0], Ba[:, 0], Bd, sub)


@pytest.mark.parametrize("name", list(MODELS))
def test_bernstein_bound_is_above_a_dense_grid_and_tight(name):
    model = MODELS[name]
    rng = np.random.default_rng(11)
    p = model.n_params
    g = np.geomspace(0.1, 10.0, 21 if p == 2 else 9)
    gaps = []
    for _ in range(12):
        q, dq, u, c, c0, (BA, Ba, Bd, _) = _case(model, rng, 2)
        ub = max_value(BA, Ba, Bd, c0, u)
        grid_max = max(_L(model, q, dq, u, c, c0, s) for s in itertools.product(g, repeat=p))
        assert ub >= grid_max - 1e-9 * (1 + abs(grid_max))
        gaps.append((ub - grid_max) / (1 + abs(grid_max)))
    assert np.median(gaps) < 0.05  # exact whenever the worst case sits at a sub-box corner


@pytest.mark.parametrize("name", list(MODELS))
def test_torques_satisfying_the_bernstein_rows_satisfy_the_face_condition_on_a_dense_grid(name):
    model = MODELS[name]
    rng = np.random.default_rng(12)
    p = model.n_params
    g = np.geomspace(0.1, 10.0, 15 if p == 2 else 7)
    for _ in range(10):
        q, dq, u, c, c0, (BA, Ba, Bd, _) = _case(model, rng, 2)
        thr = max_value(BA, Ba, Bd, c0, u)  # the smallest threshold the rows certify for this u
        rows_ok = np.all(BA @ u - Ba - (thr - c0) * Bd <= 1e-9 * (np.abs(BA) @ np.abs(u) + np.abs(Ba) + abs(thr) * Bd))
        assert rows_ok
        assert all(_L(model, q, dq, u, c, c0, s) <= thr + 1e-9 * (1 + abs(thr)) for s in itertools.product(g, repeat=p))


def test_branch_and_bound_upper_bound_is_rigorous_against_a_grid():
    model = TwoLinkArm()
    rng = np.random.default_rng(13)
    g = np.geomspace(0.1, 10.0, 25)
    for _ in range(10):
        q, dq, u = rng.uniform(-3, 3, 2), rng.normal(0, 2, 2), rng.uniform(-300, 300, 2)
        D0, Ds = model.inertia_basis(q)
        b0, bs = model.bias_basis(q, dq)
        ctx = ScaleContext(D0, Ds, b0, bs, [0.1, 0.1], [10.0, 10.0])
        c = rng.normal(size=2)
        vmax = max(ctx.value(c, 0.0, u, np.array(s)) for s in itertools.product(g, repeat=2))
        assert upper_bound(ctx, c, 0.0, u, tol=1e-3 * (1 + abs(vmax))) >= vmax - 1e-9


def test_polyhedral_projection_matches_the_exact_planar_one_and_kkt_in_3d():
    rng = np.random.default_rng(14)
    for _ in range(300):
        m = int(rng.integers(1, 9))
        G, h, u = rng.normal(size=(m, 2)), rng.normal(size=m) + 0.5, rng.normal(size=2) * 3
        x, feas = project_polyhedron(u, G, h)
        a, b, feas2 = project_polygon(u[0], u[1], [(G[i, 0], G[i, 1], h[i]) for i in range(m)])
        assert feas == feas2
        if feas:
            assert np.allclose(x, [a, b], atol=1e-6)
    for _ in range(200):
        G = rng.normal(size=(8, 3))
        h = rng.uniform(0.1, 1.0, 8)  # 0 is feasible
        u = rng.normal(size=3) * 4
        x, feas = project_polyhedron(u, G, h)
        assert feas and np.all(G @ x <= h + 1e-8)
        act = np.abs(G @ x - h) < 1e-7
        if act.any():  # u - x = G_act^T lam with lam >= 0
            lam = np.linalg.lstsq(G[act].T, u - x, rcond=None)[0]
            assert np.allclose(G[act].T @ lam, u - x, atol=1e-6) and np.all(lam >= -1e-6)
        else:
            assert np.allclose(x, u)


def test_projection_reports_an_empty_polyhedron():
    G = np.array([[1.0, 0.0], [-1.0, 0.0]])
    h = np.array([-1.0, -1.0])  # x <= -1 and x >= 1
    _, feas = project_polyhedron(np.zeros(2), G, h)
    assert not feas
