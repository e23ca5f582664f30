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


@njit(error_model="numpy")
def _feasible(x: float, y: float, rows, m: int, tol: float) -> bool:
    for i in range(m):
        if rows[i, 0] * x + rows[i, 1] * y - rows[i, 2] > tol:
            return False
    return True


@njit(error_model="numpy")
def _worst_violation(x: float, y: float, rows, m: int) -> float:
    worst = 0.0
    for i in range(m):
        v = rows[i, 0] * x + rows[i, 1] * y - rows[i, 2]
        if v > worst:
            worst = v
    return worst


@njit(error_model="numpy")
def project_polygon_rows(ux: float, uy: float, rows, m: int, tol: float = 1e-9):
    """(x, y, feasible): the projection of (ux, uy) onto {u : rows[i, 0] x + rows[i, 1] y <= rows[i, 2],
    i < m}; rows: float64 array of shape (>= m, 3). If the set is empty: the candidate (u_ref, single-row
    projections, pairwise vertices) with the smallest worst row violation (the first such), and False."""
    any_violated = False
    for i in range(m):
        if rows[i, 0] * ux + rows[i, 1] * uy - rows[i, 2] > tol:
            any_violated = True
            break
    if not any_violated:
        return ux, uy, True
    for i in range(m):
        ax, ay, b = rows[i, 0], rows[i, 1], rows[i, 2]
        if not ax * ux + ay * uy - b > tol:
            continue
        n2 = ax * ax + ay * ay
        if n2 <= 0.0:
            continue
        s = (ax * ux + ay * uy - b) / n2
        x, y = ux - s * ax, uy - s * ay
        if _feasible(x, y, rows, m, tol):
            return x, y, True  # KKT holds (multiplier s > 0): the optimum
    for i in range(m):
        ax, ay, b = rows[i, 0], rows[i, 1], rows[i, 2]
        if not ax * ux + ay * uy - b > tol:
            continue
        for j in range(m):
            cx, cy, c = rows[j, 0], rows[j, 1], rows[j, 2]
            det = ax * cy - ay * cx
            if abs(det) < 1e-12 * (abs(ax) + abs(ay)) * (abs(cx) + abs(cy)) + 1e-300:
                continue
            x = (b * cy - ay * c) / det
            y = (ax * c - b * cx) / det
            rx, ry = ux - x, uy - y
            # KKT multipliers: u_ref - u = li a_i + lj a_j
            li = (rx * cy - ry * cx) / det
            lj = (ax * ry - ay * rx) / det
            if li >= -tol and lj >= -tol and _feasible(x, y, rows, m, tol):
                return x, y, True
    # Empty set: the least-violating of u_ref, the single projections and the vertices (first minimum).
    bx, by = ux, uy
    bv = _worst_violation(ux, uy, rows, m)
    for i in range(m):
        ax, ay, b = rows[i, 0], rows[i, 1], rows[i, 2]
        n2 = ax * ax + ay * ay
        if n2 > 0.0:
            s = (ax * ux + ay * uy - b) / n2
            if s > 0.0:
                x, y = ux - s * ax, uy - s * ay
                v = _worst_violation(x, y, rows, m)
                if v < bv:
                    bx, by, bv = x, y, v
    for i in range(m):
        ax, ay, b = rows[i, 0], rows[i, 1], rows[i, 2]
        for j in range(i + 1, m):
            cx, cy, c = rows[j, 0], rows[j, 1], rows[j, 2]
            det = ax * cy - ay * cx
            if abs(det) > 1e-300:
                x, y = (b * cy - ay * c) / det, (ax * c - b * cx) / det
                v = _worst_violation(x, y, rows, m)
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
