"""The arm kernel's shortcuts never change a decision (issue 13).

The screening bound of :mod:`safe_energy_gym.cbf.kernels_arm` (each term of (A2) bounded over the mass box)
lets the kernel skip the exact worst case of rows it shows hold; the polygon projection rejects candidates in
a cheaper order. Checked here by trying to break them: the bound against the exact worst case and against
brute-force masses, on near-face states at corner, point and random mass boxes; the filter with the screen
against the filter without it, bit for bit, on >= 10,000 single ticks and on closed-loop adversarial
sequences at the corner masses; the projection against a plain enumeration of its documented candidate order
on random and degenerate polygons (parallel, duplicate and concurrent rows, empty sets).
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from test_batch_arm import _quiet, _single_ticks, _spec  # noqa: F401 (_quiet: the autouse fixture)

from safe_energy_gym.cbf import kernels_arm as K
from safe_energy_gym.cbf.qp2 import project_polygon_rows
from safe_energy_gym.cbf.sampled_arm import SampledArmBatchFilter
from safe_energy_gym.envs.vector_kernels import arm_run_batch

CORNERS = [(0.1, 0.1), (10.0, 10.0), (0.1, 10.0), (10.0, 0.1)]


def _rows_of(spec, rows_in):
    """(act rows, s^2, box) per tick of ``rows_in`` (from test_batch_arm._single_ticks), via the kernel's limits."""
    bf = SampledArmBatchFilter(spec, 1)
    cfg, _, work, *_ = bf.kernel_arrays()
    faces, act, _, _ = K.work_views(cfg, work)
    out = []
    for q, dq, _, box, _ in rows_in:
        b = np.array(box, dtype=float)
        n, s2, _ = K.limits(cfg, faces, b, q[0], q[1], dq[0], dq[1], act)
        out.extend((act[i].copy(), s2, b) for i in range(n))
    return out, cfg


def test_screening_bound_is_above_the_exact_worst_case_and_every_sampled_mass():
    spec = _spec(1000, "position")
    rng = np.random.default_rng(11)
    rows, cfg = _rows_of(spec, _single_ticks(rng, 1500, spec.tick_dt))
    lv = cfg[K.C_L]
    inv_l2 = 1.0 / (lv * lv)
    checked = screened = 0
    for a, s2, box in rows:
        fr = K.screen_ranges(s2, box)
        a[K.A_SCREEN] = K.screen_const(a, fr, inv_l2)
        m1 = rng.uniform(box[0], box[1], 16)
        m2 = rng.uniform(box[2], box[3], 16)
        for u0, u1 in rng.uniform(-1000.0, 1000.0, (3, 2)):
            ub = K.screen_bound(a, u0, u1, fr, inv_l2)
            exact = K.worst(a, u0, u1, s2, box, lv)[0]
            scale = a[7] + a[8] * abs(u0) + a[9] * abs(u1)
            assert ub >= exact - 1e-12 * (1.0 + scale), (ub, exact)
            for j in range(16):
                kx, ky, k0 = K.row_at(a, m1[j], m2[j], s2, lv)
                assert ub >= kx * u0 + ky * u1 + k0 - 1e-12 * (1.0 + scale)
            level = exact + K.drift_margin(a, u0, u1) + abs(rng.normal()) * (1.0 + abs(exact))
            if K.screened_out(a, u0, u1, fr, inv_l2, level, 0.0):
                screened += 1
                assert K.tick_lhs(a, u0, u1, s2, box, lv)[0] <= level
            checked += 1
    assert checked >= 10_000 and screened >= checked // 20, (checked, screened)


def _compare_screen(spec, q, dq, u, st0):
    """Both filters (screen on / off) from the state rows st0: outputs, flags, counters, states bit for bit."""
    outs = []
    for screen in (1.0, 0.0):
        bf = SampledArmBatchFilter(spec, q.shape[0])
        bf._cfg[K.C_SCREEN] = screen
        bf._st[:] = st0
        out = bf.filter_batch(q, dq, u)
        outs.append((out, bf.certified.copy(), bf.intervened.copy(), bf._st.copy(), bf._counts.copy()))
    for x, y in zip(*outs, strict=True):
        assert np.array_equal(x, y)
    return outs[0]


@pytest.mark.parametrize("hz,kind", [(1000, "position"), (1000, "velocity"), (200, "position"), (500, "velocity")])
def test_screened_filter_makes_the_unscreened_filters_decisions_bit_for_bit_on_single_ticks(hz, kind):
    spec = _spec(hz, kind)
    rng = np.random.default_rng(hz + len(kind))
    rows = _single_ticks(rng, 2600, spec.tick_dt)
    st0 = SampledArmBatchFilter(spec, len(rows))._st.copy()
    st0[:, 0:4] = [r[3] for r in rows]
    for i, r in enumerate(rows):
        if r[4] is not None:
            st0[i, 4:11] = (*r[4][0], *r[4][1], *r[4][2], 1.0)
    q, dq, u = (np.array([r[k] for r in rows]) for k in range(3))
    _, cert, intv, _, _ = _compare_screen(spec, q, dq, u, st0)
    assert 0 < cert.sum() < len(rows) and intv.sum() > len(rows) // 10


@pytest.mark.parametrize("kind", ["position", "velocity"])
def test_screened_filter_equals_unscreened_in_closed_loop_at_corner_masses(kind):
    """Adversarial bang-bang torques on the true arm (the vector env's physics), corner and random masses:
    the two filters' runs stay bit-identical tick by tick while the identification narrows the box."""
    spec = _spec(1000, kind)
    rng = np.random.default_rng(5 if kind == "position" else 6)
    N, T = 24, 400
    masses = np.array(CORNERS * 3 + [tuple(np.exp(rng.uniform(math.log(0.1), math.log(10.0), 2))) for _ in range(N - 12)])
    from safe_energy_gym.envs.arm_reach import ArmReachEnv

    env = ArmReachEnv(constraint=kind)
    p = env._p.copy()
    p[2], p[3] = spec.tick_dt, 1.0
    filt = [SampledArmBatchFilter(spec, N) for _ in range(2)]
    filt[1]._cfg[K.C_SCREEN] = 0.0
    from safe_energy_gym.envs.arm_reach import ik

    q0 = np.array([ik((rng.uniform(-0.3, 0.3), rng.uniform(0.9, 1.5))) for _ in range(N)])
    states = [(q0.copy(), np.zeros((N, 2))) for _ in range(2)]
    push = rng.choice([-1.0, 1.0], (N, 2)) * 1000.0
    active = np.ones(N, dtype=bool)
    scratch = [np.zeros((N, 2)), np.zeros(N, dtype=np.int64), np.zeros(N, dtype=np.int64), np.full(N, np.inf), np.zeros(N)]
    intervened = 0
    for t in range(T):
        flip = rng.random((N, 2)) < 0.03
        push[flip] *= -1.0
        outs = []
        for f, (q, dq) in zip(filt, states, strict=True):
            u = f.filter_batch(q, dq, push)
            outs.append((u, f.certified.copy(), f._st.copy()))
            arm_run_batch(q, dq, masses, u, p, 1, active, *scratch)
        for x, y in zip(*outs, strict=True):
            assert np.array_equal(x, y), t
        assert np.array_equal(states[0][0], states[1][0]) and np.array_equal(states[0][1], states[1][1]), t
        intervened += int(filt[0].intervened.sum())
    boxes = filt[0].mass_box
    assert np.all((boxes[:, 0] <= masses[:, 0]) & (masses[:, 0] <= boxes[:, 1]))
    assert np.mean(boxes[:, 1] / boxes[:, 0]) < 2.0, "the identification hardly ran"
    assert intervened > N * T // 10, "the filter hardly acted: the run would not test the screen"


# ---------------------------------------------------------------------------------------------------- projection
def _reference_projection(ux, uy, rows, tol=1e-9):
    """The documented candidate order of project_polygon_rows, written plainly: u_ref; each violated row's
    projection; each vertex (violated i, any j) with non-negative multipliers; else the least-violating."""
    m = len(rows)

    def val(r, x, y):
        return r[0] * x + r[1] * y - r[2]

    def feasible(x, y):
        return all(not val(r, x, y) > tol for r in rows)

    violated = [val(r, ux, uy) > tol for r in rows]
    if not any(violated):
        return ux, uy, True
    for i, (ax, ay, b) in enumerate(rows):
        n2 = ax * ax + ay * ay
        if violated[i] and n2 > 0.0:
            s = (ax * ux + ay * uy - b) / n2
            if feasible(ux - s * ax, uy - s * ay):
                return ux - s * ax, uy - s * ay, True
    for i, (ax, ay, b) in enumerate(rows):
        if not violated[i]:
            continue
        for cx, cy, c in rows:
            det = ax * cy - ay * cx
            if abs(det) < 1e-12 * (abs(ax) + abs(ay)) * (abs(cx) + abs(cy)) + 1e-300:
                continue
            x, y = (b * cy - ay * c) / det, (ax * c - b * cx) / det
            li, lj = ((ux - x) * cy - (uy - y) * cx) / det, (ax * (uy - y) - ay * (ux - x)) / det
            if li >= -tol and lj >= -tol and feasible(x, y):
                return x, y, True

    def worst(x, y):
        return max([0.0] + [val(r, x, y) for r in rows])

    best = (ux, uy, worst(ux, uy))
    cands = []
    for ax, ay, b in rows:
        n2 = ax * ax + ay * ay
        if n2 > 0.0 and (ax * ux + ay * uy - b) / n2 > 0.0:
            s = (ax * ux + ay * uy - b) / n2
            cands.append((ux - s * ax, uy - s * ay))
    for i in range(m):
        for j in range(i + 1, m):
            (ax, ay, b), (cx, cy, c) = rows[i], rows[j]
            det = ax * cy - ay * cx
            if abs(det) > 1e-300:
                cands.append(((b * cy - ay * c) / det, (ax * c - b * cx) / det))
    for x, y in cands:
        v = worst(x, y)
        if v < best[2]:
            best = (x, y, v)
    return best[0], best[1], False


def _polygon(rng):
    """Rows: the torque box and random cuts, with parallel, duplicate and concurrent rows mixed in."""
    U = rng.choice([1.0, 1000.0])
    rows = [(1.0, 0.0, U), (-1.0, 0.0, U), (0.0, 1.0, U), (0.0, -1.0, U)]
    for _ in range(rng.integers(1, 9)):
        r = rng.random()
        n = rng.normal(size=2)
        if r < 0.15 and len(rows) > 4:  # a duplicate or a scaled copy
            ax, ay, b = rows[rng.integers(len(rows))]
            k = rng.choice([1.0, 2.0, 1e-3])
            rows.append((ax * k, ay * k, b * k))
        elif r < 0.3:  # parallel to the last row, shifted
            ax, ay, b = rows[-1]
            rows.append((ax, ay, b + rng.normal() * U * 0.1))
        elif r < 0.45:  # through the vertex of two earlier rows
            (ax, ay, b), (cx, cy, c) = rows[rng.integers(len(rows))], rows[-1]
            det = ax * cy - ay * cx
            if abs(det) > 1e-9:
                x, y = (b * cy - ay * c) / det, (ax * c - b * cx) / det
                rows.append((n[0], n[1], n[0] * x + n[1] * y))
        else:
            rows.append((n[0], n[1], rng.normal() * U * (1.5 if rng.random() < 0.8 else -2.0)))
    u = rng.uniform(-2.0, 2.0, 2) * U
    return float(u[0]), float(u[1]), rows


def test_projection_returns_the_candidate_of_the_plain_enumeration_bit_for_bit():
    rng = np.random.default_rng(2)
    kinds = {"inside": 0, "single": 0, "vertex": 0, "empty": 0}
    for _ in range(3000):
        ux, uy, rows = _polygon(rng)
        arr = np.array(rows, dtype=np.float64)
        got = project_polygon_rows(ux, uy, arr, arr.shape[0], 1e-9)
        ref = _reference_projection(ux, uy, rows)
        assert (got[0], got[1], bool(got[2])) == ref, (ux, uy, rows)
        if not ref[2]:
            kinds["empty"] += 1
        elif (ref[0], ref[1]) == (ux, uy):
            kinds["inside"] += 1
        elif any(abs(r[0] * ref[0] + r[1] * ref[1] - r[2]) <= 1e-9 for r in rows[4:]) and kinds["single"] < 10**9:
            kinds["vertex" if sum(abs(r[0] * ref[0] + r[1] * ref[1] - r[2]) <= 1e-7 for r in rows) >= 2 else "single"] += 1
    assert min(kinds.values()) >= 50, kinds
