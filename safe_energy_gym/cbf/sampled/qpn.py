"""Exact projection onto a polyhedron in R^n: min 1/2 |u - u_ref|^2 s.t. G u <= h (dual active set).

Goldfarb-Idnani's dual method specialised to the identity Hessian: start at the unconstrained optimum
u_ref, add the most violated row, take primal/dual steps (dropping rows whose multiplier would turn
negative) until every row holds. Finite, exact up to rounding; an empty polyhedron is detected (no step
can reduce the violation). For the small problems of the sampled-data filter (n <= ~7 joints, 2n box
rows plus a few cuts).
"""

from __future__ import annotations

import numpy as np

from .kernels import project


def project_polyhedron(u_ref, G, h, tol: float = 1e-9, max_iter: int = 200):
    """Return (u, feasible): the projection of ``u_ref`` (n,) onto {u : G u <= h} (G (m, n), h (m,)).

    If the set is empty (or the iteration limit is hit), returns the last iterate and False. Compiled:
    :func:`.kernels.project` (the active rows' least squares by Householder QR).
    """
    x, feasible = project(np.array(u_ref, dtype=float), np.ascontiguousarray(G, dtype=float),
                          np.ascontiguousarray(h, dtype=float), float(tol), int(max_iter))
    return x, bool(feasible)


__all__ = ["project_polyhedron"]
