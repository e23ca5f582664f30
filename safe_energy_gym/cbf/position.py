"""Position (relative degree two) energy RCBF of Section III, model-free rows (22)-(24), law (28), filter.

For a position constraint h(q) > 0 (h composed as h = prod_i h_i, eq. (67)) and kinetic energy E (3):

    B_p = 1/h + E/(1+E)                                                            (14), (19)
    B_p_dot = -L_f h / h^2 + qdot^T (u - G) / (1+E)^2                               (20)

With e_lo |qdot|^2 <= E <= e_hi |qdot|^2 and |G| <= g_max (eq. (21), the SEPARATED bounds of
:class:`~safe_energy_gym.models.InertiaBounds`; the paper lumps e_lo = c_l, e_hi = g_max = c_u) the true
condition B_p_dot <= alpha_3(h) = c h holds whenever both rows (22), (23) hold:

    psi00 = -L_f h/h^2 + g_max |qdot| / (1 + e_lo|qdot|^2)^2 - c h                    (24)
    psi01 = k01 qdot^T, k01 = 1/(1 + e_lo|qdot|^2)^2;  psi11 = k11 qdot^T, k11 = 1/(1 + e_hi|qdot|^2)^2

(for qdot^T u > 0 use (22), else (23): (1+E)^-2 lies in [k11, k01]). Both rows have the normal qdot, so
their intersection is the single half-space qdot^T u <= s_max = min(-psi00/k01, -psi00/k11), and the
safety-filter projection of a reference torque is closed form. At qdot = 0 the rows reduce to
psi00 = -c h < 0: every torque is admissible. Units: h in (task units)^2 per axis, u in N m, c in 1/s
times the units of B per h.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from .._validate import as_vector, check_positive
from ..errors import OutsideSafeSetError
from ..models.bounds import InertiaBounds, check_bounds
from .constraints import PositionLimits


def alpha3(h: float, c: float) -> float:
    """Class-K function alpha_3(h) = c h of (9)/(10), with the paper's c (Table II: 100, Table III: 1e4)."""
    return c * h


def composed_h(limits: PositionLimits, p, J) -> tuple[float, tuple[float, ...], tuple[float, ...]]:
    """h = prod_i h_i of (67), h_i = (upper_i - p_i)(p_i - lower_i), and grad_q h = J^T grad_p h.

    p: task point, shape (d,) (rad or m); J: task Jacobian rows, shape (d, n). Returns
    (h, grad_q h shape (n,), factors h_i shape (d,)). Plain floats; no validation (hot path).
    """
    d = len(limits.lower)
    hs = []
    dh = []
    for i in range(d):
        x = p[i]
        lo, hi = limits.lower[i], limits.upper[i]
        hs.append((hi - x) * (x - lo))
        dh.append(hi + lo - 2.0 * x)
    h = 1.0
    for v in hs:
        h *= v
    if d == 1:
        gp = [dh[0]]
    elif d == 2:
        gp = [dh[0] * hs[1], dh[1] * hs[0]]
    else:
        gp = []
        for i in range(d):
            prod = dh[i]
            for j in range(d):
                if j != i:
                    prod *= hs[j]
            gp.append(prod)
    n = len(J[0])
    gq = tuple(sum(J[i][j] * gp[i] for i in range(d)) for j in range(n))
    return h, gq, tuple(hs)


def position_barrier(h: float, E: float) -> float:
    """B_p = 1/h + E/(1+E), eqs. (14), (19). h > 0 (dimensionless per the paper), E in J."""
    return 1.0 / h + E / (1.0 + E)


def position_barrier_dot(h: float, lfh: float, E: float, dq, u, G) -> float:
    """B_p_dot of (20) along the dynamics (1): -L_f h/h^2 + qdot^T (u - G)/(1+E)^2 (needs the true E, G)."""
    s = sum(w * (ui - gi) for w, ui, gi in zip(dq, u, G, strict=False))
    return -lfh / (h * h) + s / ((1.0 + E) ** 2)


def position_rows(h: float, lfh: float, dq_sq: float, bounds: InertiaBounds, c: float) -> tuple[float, float, float]:
    """(psi00, k01, k11) of (24) with the separated bounds: rows psi00 + k01 qdot^T u <= 0 (22) and
    psi00 + k11 qdot^T u <= 0 (23). dq_sq = |qdot|^2 (rad^2/s^2). Plain floats, no validation."""
    k01 = 1.0 / (1.0 + bounds.e_lo * dq_sq) ** 2
    k11 = 1.0 / (1.0 + bounds.e_hi * dq_sq) ** 2
    psi00 = -lfh / (h * h) + bounds.g_max * math.sqrt(dq_sq) * k01 - c * h
    return psi00, k01, k11


def position_s_max(psi00: float, k01: float, k11: float) -> float:
    """Largest admissible qdot^T u under both rows (22), (23): min(-psi00/k01, -psi00/k11) (N m rad/s)."""
    return min(-psi00 / k01, -psi00 / k11)


def project_position(psi00: float, k01: float, k11: float, dq, u_ref) -> tuple[float, ...]:
    """Safety-filter projection: argmin ||u - u_ref||^2 s.t. (22) and (23), closed form (plain floats).

    Equivalent to the half-space qdot^T u <= s_max; at qdot = 0 returns u_ref (the rows read psi00 <= 0).
    """
    s = 0.0
    nn = 0.0
    for w, ui in zip(dq, u_ref, strict=False):
        s += w * ui
        nn += w * w
    s_max = min(-psi00 / k01, -psi00 / k11)
    if nn == 0.0:
        if not any(dq):
            return tuple(u_ref)  # qdot = 0: the rows read psi00 <= 0
        from .qp import project_halfspace  # |qdot|^2 underflowed: rescale

        return project_halfspace(dq, s_max, u_ref)
    if s <= s_max:
        return tuple(u_ref)
    lam = (s - s_max) / nn
    return tuple(ui - lam * w for w, ui in zip(dq, u_ref, strict=False))


def position_min_norm_law(psi00: float, k11: float, dq) -> tuple[float, ...]:
    """The paper's min-norm law (28) for (PQP): 0 if psi00 < 0, else -psi00 psi11^T / (psi11 psi11^T).

    psi11 = k11 qdot^T. (With psi00 >= 0 and qdot = 0 the QP is infeasible; this cannot happen inside
    the safe set since then psi00 = -c h < 0.)
    """
    if psi00 < 0.0:
        return tuple(0.0 for _ in dq)
    nn = sum(w * w for w in dq) * k11 * k11
    if nn == 0.0:
        return tuple(0.0 for _ in dq)
    return tuple(-psi00 * k11 * w / nn for w in dq)


@dataclass(frozen=True)
class PositionRows:
    """The rows (22)-(24) at one state. psi01, psi11: shape (n,). h, lfh: see :func:`composed_h`."""

    h: float
    lfh: float
    psi00: float
    psi01: tuple[float, ...]
    psi11: tuple[float, ...]
    k01: float
    k11: float

    @property
    def s_max(self) -> float:
        return position_s_max(self.psi00, self.k01, self.k11)

    def as_matrix(self) -> tuple[tuple[tuple[float, ...], ...], tuple[float, float]]:
        """(A, b) with A u <= b equivalent to (22), (23): A = [psi01; psi11], b = [-psi00, -psi00]."""
        return (self.psi01, self.psi11), (-self.psi00, -self.psi00)


def task_kinematics(model, q) -> tuple[tuple[float, ...], tuple[tuple[float, ...], ...]]:
    """(p, J) = (model.task_point(q), model.task_jacobian(q)) as plain float tuples."""
    p = model.task_point(q)
    J = model.task_jacobian(q)
    return tuple(float(v) for v in p), tuple(tuple(float(v) for v in row) for row in J)


def check_inside(factors, where: str, what: str = "h_i") -> None:
    """Raise :class:`OutsideSafeSetError` unless every factor h_i > 0."""
    if not all(f > 0.0 for f in factors):
        raise OutsideSafeSetError(
            f"{where}: got {what} = {tuple(float(f) for f in factors)}; expected all > 0 (state strictly inside "
            f"the safe set, where the reciprocal barrier is defined). Reset the state inside the limits, or use "
            f"the filter's filter_tick(), which returns a braking torque outside the set."
        )


def compute_position_rows(model, limits: PositionLimits, bounds: InertiaBounds, q, dq, c: float) -> PositionRows:
    """Validated rows (22)-(24) for ``limits`` on ``model.task_point`` at state (q, dq) (rad, rad/s).

    Raises InvalidInputError (shape/NaN), OutsideSafeSetError (some h_i <= 0). Every factor must be positive
    (the product (67) is also positive in the box's outer corner regions, where both factors are negative).
    """
    n = int(model.n)
    qv = as_vector(q, n, "q")
    dqv = as_vector(dq, n, "dq")
    check_bounds(bounds)
    c = check_positive(c, "c (alpha_3 gain)")
    p, J = task_kinematics(model, qv)
    h, gq, factors = composed_h(limits, p, J)
    check_inside(factors, "compute_position_rows")
    dql = dqv.tolist()
    lfh = sum(g * w for g, w in zip(gq, dql, strict=False))
    psi00, k01, k11 = position_rows(h, lfh, sum(w * w for w in dql), bounds, c)
    return PositionRows(h, lfh, psi00, tuple(k01 * w for w in dql), tuple(k11 * w for w in dql), k01, k11)


def filter_position(model, limits: PositionLimits, bounds: InertiaBounds, q, dq, u_ref, c: float):
    """Validated safety-filter projection of ``u_ref`` (N m, shape (n,)) through rows (22), (23). Returns
    a numpy array (n,). Raises OutsideSafeSetError outside the safe set."""
    import numpy as np

    rows = compute_position_rows(model, limits, bounds, q, dq, c)
    u = as_vector(u_ref, int(model.n), "u_ref").tolist()
    dqv = as_vector(dq, int(model.n), "dq").tolist()
    return np.array(project_position(rows.psi00, rows.k01, rows.k11, dqv, u))


def project_position_batch(psi00, k01, k11, dq, u_ref):
    """Vectorised projection for N problems: psi00, k01, k11 shape (N,); dq, u_ref shape (N, n). Returns (N, n)."""
    import numpy as np

    dq = np.asarray(dq, dtype=float)
    u_ref = np.asarray(u_ref, dtype=float)
    s = np.einsum("ij,ij->i", dq, u_ref)
    nn = np.einsum("ij,ij->i", dq, dq)
    s_max = np.minimum(-psi00 / k01, -psi00 / k11)
    excess = np.where((nn > 0) & (s > s_max), s - s_max, 0.0)
    lam = np.divide(excess, nn, out=np.zeros_like(excess), where=nn > 0)
    return u_ref - lam[:, None] * dq


def position_rows_batch(h, lfh, dq_sq, bounds: InertiaBounds, c: float):
    """Vectorised :func:`position_rows`: arrays (N,) in, (psi00, k01, k11) arrays (N,) out."""
    import numpy as np

    k01 = 1.0 / (1.0 + bounds.e_lo * dq_sq) ** 2
    k11 = 1.0 / (1.0 + bounds.e_hi * dq_sq) ** 2
    psi00 = -lfh / (h * h) + bounds.g_max * np.sqrt(dq_sq) * k01 - c * h
    return psi00, k01, k11


__all__ = [
    "PositionRows",
    "alpha3",
    "check_inside",
    "composed_h",
    "compute_position_rows",
    "filter_position",
    "position_barrier",
    "position_barrier_dot",
    "position_min_norm_law",
    "position_rows",
    "position_rows_batch",
    "position_s_max",
    "project_position",
    "project_position_batch",
    "task_kinematics",
]
