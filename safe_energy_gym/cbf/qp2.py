"""Exact projection onto a polygon in the plane: min |u - u_ref|^2 s.t. a_i . u <= b_i (closed form).

Active-set enumeration specialised to two variables (plain Python floats). The optimum of a strictly
convex QP in R^2 has at most two active rows; a single active row must be violated by u_ref, and an
active pair must contain a row violated by u_ref (otherwise u_ref itself would solve the pair's
problem) and have non-negative KKT multipliers. Candidates are checked in order of their distance, so
most are discarded before the feasibility test. Used by the sampled-data arm filter, whose rows change
every tick (cuts at worst-case masses plus the torque box).
"""

from __future__ import annotations

import math


def _feasible(x: float, y: float, rows, tol: float) -> bool:
    for ax, ay, b in rows:
        if ax * x + ay * y - b > tol:
            return False
    return True


def _worst_violation(x: float, y: float, rows) -> float:
    worst = 0.0
    for ax, ay, b in rows:
        v = ax * x + ay * y - b
        worst = max(worst, v)
    return worst


def project_polygon(ux: float, uy: float, rows, tol: float = 1e-9):
    """Return (x, y, feasible): the projection of (ux, uy) onto {u : ax*x + ay*y <= b for (ax, ay, b)}.

    If the set is empty, returns the candidate with the smallest worst row violation and feasible=False.
    """
    violated = [r for r in rows if r[0] * ux + r[1] * uy - r[2] > tol]
    if not violated:
        return ux, uy, True
    best = None
    best_d = math.inf
    for ax, ay, b in violated:
        n2 = ax * ax + ay * ay
        if n2 <= 0.0:
            continue
        s = (ax * ux + ay * uy - b) / n2
        d = s * s * n2
        if d < best_d:
            x, y = ux - s * ax, uy - s * ay
            if _feasible(x, y, rows, tol):
                best, best_d = (x, y), d
    if best is not None:
        return best[0], best[1], True
    for ax, ay, b in violated:
        for cx, cy, c in rows:
            det = ax * cy - ay * cx
            if abs(det) < 1e-12 * (abs(ax) + abs(ay)) * (abs(cx) + abs(cy)) + 1e-300:
                continue
            x = (b * cy - ay * c) / det
            y = (ax * c - b * cx) / det
            rx, ry = ux - x, uy - y
            d = rx * rx + ry * ry
            if d >= best_d:
                continue
            # KKT multipliers: u_ref - u = li a_i + lj a_j
            li = (rx * cy - ry * cx) / det
            lj = (ax * ry - ay * rx) / det
            if li >= -tol and lj >= -tol and _feasible(x, y, rows, tol):
                best, best_d = (x, y), d
    if best is not None:
        return best[0], best[1], True
    # Empty set: the least-violating vertex or single projection.
    cands = [(ux, uy)]
    for ax, ay, b in rows:
        n2 = ax * ax + ay * ay
        if n2 > 0.0:
            s = (ax * ux + ay * uy - b) / n2
            if s > 0.0:
                cands.append((ux - s * ax, uy - s * ay))
    m = len(rows)
    for i in range(m):
        ax, ay, b = rows[i]
        for j in range(i + 1, m):
            cx, cy, c = rows[j]
            det = ax * cy - ay * cx
            if abs(det) > 1e-300:
                cands.append(((b * cy - ay * c) / det, (ax * c - b * cx) / det))
    x, y = min(cands, key=lambda p: _worst_violation(p[0], p[1], rows))
    return x, y, False
