"""Exact projection onto a polygon in the plane: min |u - u_ref|^2 s.t. a_i . u <= b_i (closed form).

Active-set enumeration specialised to two variables, compiled (:mod:`._jit`). The optimum of a strictly
convex QP in R^2 has at most two active rows; a single active row must be violated by u_ref, and an
active pair must contain a row violated by u_ref (otherwise u_ref itself would solve the pair's
problem) and have non-negative KKT multipliers. A candidate that is feasible and satisfies the KKT
conditions (the projection onto one violated row: multiplier > 0; a vertex: both multipliers >= 0)
is the unique optimum, so the enumeration stops at the first one. Used by the sampled-data arm filter, whose rows change
every tick (cuts at worst-case masses plus the torque box): its compiled kernel calls
:func:`project_polygon_rows` directly; :func:`project_polygon` is the same function for a Python list
of rows.
"""

from __future__ import annotations

import numpy as np

from ._jit import njit


@njit(error_model="numpy", inline="always")
def _feasible(x: float, y: float, rows, m: int, tol: float, first: int):
    """(every row i < m holds at (x, y) within tol, a row that fails or ``first``). Row ``first`` (the last
    failing row, a likely witness) is tested before the others: the answer is the same in any order."""
    if rows[first, 0] * x + rows[first, 1] * y - rows[first, 2] > tol:
        return False, first
    for i in range(m):
        if rows[i, 0] * x + rows[i, 1] * y - rows[i, 2] > tol:
            return False, i
    return True, first


@njit(error_model="numpy", inline="always")
def _worst_violation(x: float, y: float, rows, m: int, stop: float) -> float:
    """max(0, max_i rows[i] . (x, y, -1)); the scan ends as soon as the running max reaches ``stop`` (the
    caller only asks whether the result is < stop, which the early end cannot change)."""
    worst = 0.0
    for i in range(m):
        v = rows[i, 0] * x + rows[i, 1] * y - rows[i, 2]
        if v > worst:
            worst = v
            if worst >= stop:
                return worst
    return worst


@njit(error_model="numpy")
def project_polygon_rows(ux: float, uy: float, rows, m: int, tol: float = 1e-9):
    """(x, y, feasible): the projection of (ux, uy) onto {u : rows[i, 0] x + rows[i, 1] y <= rows[i, 2],
    i < m}; rows: float64 array of shape (>= m, 3). If the set is empty: the candidate (u_ref, single-row
    projections, pairwise vertices) with the smallest worst row violation (the first such), and False.

    Candidates in a fixed order (single-row projections of the violated rows, then the vertices of (violated
    row i, row j)); the first that passes the tests is returned. Only the cost of rejecting one changes with
    the order of the tests (a conjunction, no side effects): the vertex's feasibility against the row that
    rejected the last candidate comes first, then its KKT multipliers, then every row. A vertex (i, j) with
    j < i and row j also violated was already tried as (j, i): the same point and multipliers bit for bit
    (every product and difference only swaps operands or signs), so it is skipped unless its near-parallel
    test, whose product order differs, could decide otherwise."""
    any_violated = False
    for i in range(m):
        if rows[i, 0] * ux + rows[i, 1] * uy - rows[i, 2] > tol:
            any_violated = True
            break
    if not any_violated:
        return ux, uy, True
    wit = 0  # the row that rejected the last candidate
    for i in range(m):
        ax, ay, b = rows[i, 0], rows[i, 1], rows[i, 2]
        if not ax * ux + ay * uy - b > tol:
            continue
        n2 = ax * ax + ay * ay
        if n2 <= 0.0:
            continue
        s = (ax * ux + ay * uy - b) / n2
        x, y = ux - s * ax, uy - s * ay
        ok, wit = _feasible(x, y, rows, m, tol, wit)
        if ok:
            return x, y, True  # KKT holds (multiplier s > 0): the optimum
    for i in range(m):
        ax, ay, b = rows[i, 0], rows[i, 1], rows[i, 2]
        if not ax * ux + ay * uy - b > tol:
            continue
        na = abs(ax) + abs(ay)
        for j in range(m):
            cx, cy, c = rows[j, 0], rows[j, 1], rows[j, 2]
            det = ax * cy - ay * cx
            nc = abs(cx) + abs(cy)
            thr = 1e-12 * na * nc + 1e-300
            if abs(det) < thr:
                continue
            if j < i and cx * ux + cy * uy - c > tol and (abs(det) < 1e-12 * nc * na + 1e-300) == (abs(det) < thr):
                continue  # tried as (j, i), with the same outcome
            x = (b * cy - ay * c) / det
            y = (ax * c - b * cx) / det
            if rows[wit, 0] * x + rows[wit, 1] * y - rows[wit, 2] > tol:
                continue
            rx, ry = ux - x, uy - y
            # KKT multipliers: u_ref - u = li a_i + lj a_j
            li = (rx * cy - ry * cx) / det
            if not li >= -tol:
                continue
            lj = (ax * ry - ay * rx) / det
            if not lj >= -tol:
                continue
            ok, wit = _feasible(x, y, rows, m, tol, wit)
            if ok:
                return x, y, True
    # Empty set: the least-violating of u_ref, the single projections and the vertices (first minimum).
    bx, by = ux, uy
    bv = _worst_violation(ux, uy, rows, m, np.inf)
    for i in range(m):
        ax, ay, b = rows[i, 0], rows[i, 1], rows[i, 2]
        n2 = ax * ax + ay * ay
        if n2 > 0.0:
            s = (ax * ux + ay * uy - b) / n2
            if s > 0.0:
                x, y = ux - s * ax, uy - s * ay
                v = _worst_violation(x, y, rows, m, bv)
                if v < bv:
                    bx, by, bv = x, y, v
    for i in range(m):
        ax, ay, b = rows[i, 0], rows[i, 1], rows[i, 2]
        for j in range(i + 1, m):
            cx, cy, c = rows[j, 0], rows[j, 1], rows[j, 2]
            det = ax * cy - ay * cx
            if abs(det) > 1e-300:
                x, y = (b * cy - ay * c) / det, (ax * c - b * cx) / det
                v = _worst_violation(x, y, rows, m, bv)
                if v < bv:
                    bx, by, bv = x, y, v
    return bx, by, False


def project_polygon(ux: float, uy: float, rows, tol: float = 1e-9):
    """Return (x, y, feasible): the projection of (ux, uy) onto {u : ax*x + ay*y <= b for (ax, ay, b)}.

    rows: a sequence of (ax, ay, b) triples. If the set is empty, returns the candidate with the smallest
    worst row violation and feasible=False (see :func:`project_polygon_rows`).
    """
    arr = np.ascontiguousarray(np.asarray(rows, dtype=np.float64).reshape(-1, 3))
    x, y, feas = project_polygon_rows(float(ux), float(uy), arr, arr.shape[0], float(tol))
    return float(x), float(y), bool(feas)
