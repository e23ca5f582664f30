"""Exact projection onto a polyhedron in R^n: min 1/2 |u - u_ref|^2 s.t. G u <= h (dual active set).

Goldfarb-Idnani's dual method specialised to the identity Hessian: start at the unconstrained optimum
u_ref, add the most violated row, take primal/dual steps (dropping rows whose multiplier would turn
negative) until every row holds. Finite, exact up to rounding; an empty polyhedron is detected (no step
can reduce the violation). For the small problems of the sampled-data filter (n <= ~7 joints, 2n box
rows plus a few cuts).
"""

from __future__ import annotations

import numpy as np


def project_polyhedron(u_ref, G, h, tol: float = 1e-9, max_iter: int = 200):
    """Return (u, feasible): the projection of ``u_ref`` (n,) onto {u : G u <= h} (G (m, n), h (m,)).

    If the set is empty (or the iteration limit is hit), returns the last iterate and False.
    """
    x = np.array(u_ref, dtype=float)
    G = np.asarray(G, dtype=float)
    h = np.asarray(h, dtype=float)
    scale = np.maximum(np.linalg.norm(G, axis=1), 1e-300)
    active: list[int] = []
    lam: list[float] = []
    for _ in range(max_iter):
        viol = (G @ x - h) / scale
        p = int(np.argmax(viol))
        if viol[p] <= tol:
            return x, True
        a_p = G[p]
        lam_p = 0.0
        while True:
            if active:
                N = G[active].T  # (n, k)
                r = np.linalg.lstsq(N, a_p, rcond=None)[0]
                z = a_p - N @ r
            else:
                r = np.zeros(0)
                z = a_p.copy()
            zz = float(z @ z)
            t1, k = np.inf, -1
            for j, rj in enumerate(r):
                if rj > 1e-14 and lam[j] / rj < t1:
                    t1, k = lam[j] / rj, j
            s_p = float(a_p @ x - h[p])  # > 0: violated
            t2 = s_p / zz if zz > 1e-18 * float(a_p @ a_p) else np.inf
            t = min(t1, t2)
            if not np.isfinite(t):
                return x, False  # the rows are inconsistent
            if np.isfinite(t2):
                x = x - t * z
            lam = [lj - t * rj for lj, rj in zip(lam, r, strict=True)]
            lam_p += t
            if t2 <= t1:
                active.append(p)
                lam.append(lam_p)
                break
            del active[k]
            del lam[k]
    return x, False


__all__ = ["project_polyhedron"]
