"""PD-CLF of Section V, (45)-(52), its task-space form (71), and the CLF-CBF QP with slack (MFQP), (53)-(58).

    V_e = 1/2 [e; e_dot]^T diag(K_p, D) [e; e_dot] + alpha(e) e^T D e_dot,  alpha(e) = k0/(1+|e|)   (45)-(48)
    CLF row (52):  psi_0 + psi_1 u <= 0,  psi_1 = alpha(e) e^T + e_dot^T,  psi_0 = psi_1 (K_p e + K_d e_dot)
    task space (71): e = p - p_d, e_dot = p_dot, psi_1 = (alpha e^T + e_dot^T) J^-T.

(MFQP): minimize ||u - u_ref||^2 + p delta^2 s.t. psi_0 + psi_1 u <= delta (53) and the CBF rows (54), (55)
(Table I). Every CBF pair of Table I shares one normal a (qdot for position, [1, gamma psi_hat] (J^-T) for
velocity), so (54) and (55) together are one half-space a . u <= s_max, and the exact solution is an
enumeration over {none, CLF, CBF, CLF + CBF} active. With u_ref = 0 these are the paper's cases: (56) CLF
active, (b) = (28)/(37) CBF active, (57)-(58) both active. (The paper says (54), (55) are simultaneously
active only if u* = 0; in fact that needs psi00 = 0 and a . u* = 0, not u* = 0.)
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from ..errors import InvalidParameterError


def clf_alpha(e, k0: float) -> float:
    """alpha(e) = k0 / (1 + |e|) of (48) (1/s)."""
    return k0 / (1.0 + math.sqrt(sum(float(v) * float(v) for v in e)))


def _gain(K, i: int) -> float:
    return float(K) if isinstance(K, (int, float)) else float(K[i])


def pd_clf_value(e, de, D, Kp, k0: float) -> float:
    """V_e of (45)-(47) (J). e, de: shape (n,); D: (n, n) inertia; Kp: scalar or diagonal (n,)."""
    n = len(e)
    a = clf_alpha(e, k0)
    Dde = [sum(float(D[i][j]) * float(de[j]) for j in range(n)) for i in range(n)]
    v0 = 0.5 * sum(_gain(Kp, i) * e[i] * e[i] for i in range(n)) + 0.5 * sum(de[i] * Dde[i] for i in range(n))
    return v0 + a * sum(e[i] * Dde[i] for i in range(n))


def clf_row(e, de, Kp, Kd, k0: float, jinv_t=None) -> tuple[float, tuple[float, ...]]:
    """(psi_0,clf, psi_1,clf) of (52), or of (71) when ``jinv_t`` = J^-T (shape (n, n)) is given.

    e, de: error and its rate, shape (n,) (rad, rad/s or m, m/s). Kp, Kd: scalar or diagonal gains.
    Returns psi_0 (N m rad/s units) and psi_1 shape (n,); the row is psi_0 + psi_1 . u <= 0.
    """
    n = len(e)
    a = clf_alpha(e, k0)
    v = [a * float(e[i]) + float(de[i]) for i in range(n)]
    pd = [_gain(Kp, i) * float(e[i]) + _gain(Kd, i) * float(de[i]) for i in range(n)]
    psi0 = sum(vi * pi for vi, pi in zip(v, pd, strict=False))
    if jinv_t is None:
        return psi0, tuple(v)
    # v^T J^-T: component j = sum_i v_i (J^-T)_{ij}
    return psi0, tuple(sum(v[i] * float(jinv_t[i][j]) for i in range(n)) for j in range(n))


@dataclass(frozen=True)
class MFQPSolution:
    """u (N m, shape (n,)), delta (CLF slack), case in {"none", "clf", "cbf", "clf+cbf", "infeasible"};
    feasible: False when the CBF row a.u <= s_max has no solution in floating point (a = 0 with
    s_max < 0, or |s_max| / |a| beyond the float range): u is then the CLF-only solution, which ignores
    the CBF row, and the caller must not treat it as safe."""

    u: tuple[float, ...]
    delta: float
    case: str
    feasible: bool = True


def solve_mfqp(psi0_clf: float, psi1_clf, a, s_max: float, p: float, u_ref=None) -> MFQPSolution:
    """Exact (MFQP) with reference torque: min ||u-u_ref||^2 + p delta^2 s.t. psi0 + psi1.u <= delta,
    a.u <= s_max (the CBF rows (54), (55) merged; a = 0 means no CBF restriction). Plain floats.

    Feasible whenever the CBF half-space is non-empty in floating point (delta is free). It is empty
    when a = 0 and s_max < 0, or when s_max < 0 and |s_max| / |a| overflows (e.g. a = [2e-308], s_max = -4:
    no float u satisfies the row), and the solution is not computable when it lies near the float range
    (e.g. a = [1e-300], s_max = -999): then the result has ``feasible=False``, case "infeasible", and the
    CLF-only u (the CBF row cannot be met by any representable torque).
    """
    if not p > 0:
        raise InvalidParameterError(f"solve_mfqp: penalty p got {p!r}; expected p > 0 (Table III: 1000).")
    n = len(psi1_clf)
    ur = [0.0] * n if u_ref is None else [float(v) for v in u_ref]
    c1 = [float(v) for v in psi1_clf]
    av = [float(v) for v in a]
    ip = 1.0 / p
    na = math.hypot(*av) if av else 0.0
    infeasible = False
    if na > 0.0 and math.isfinite(s_max / na):
        av = [v / na for v in av]  # unit normal: no under/overflow in |a|^2
        s_max = s_max / na
    else:
        infeasible = s_max < 0.0  # a.u <= s_max cannot hold for any float u: say so, solve the CLF alone
        av = [0.0] * n
    # z = (u, d), d = sqrt(p) delta; CLF normal (c1, -1/sqrt(p)), beta -psi0; CBF normal (a, 0), beta s_max
    cc = sum(v * v for v in c1) + ip
    aa = 1.0 if na > 0.0 and any(av) else 0.0
    g_c = psi0_clf + sum(x * y for x, y in zip(c1, ur, strict=False))  # CLF row value at z_ref (delta = 0)
    g_b = sum(x * y for x, y in zip(av, ur, strict=False)) - s_max
    tol = 1e-12
    if infeasible:
        lam = max(g_c, 0.0) / cc
        return MFQPSolution(tuple(ui - lam * ci for ui, ci in zip(ur, c1, strict=False)), lam / p, "infeasible",
                            False)
    if g_c <= tol * (1.0 + abs(psi0_clf)) and (aa == 0.0 or g_b <= tol * (1.0 + abs(s_max))):
        return MFQPSolution(tuple(ur), 0.0, "none")
    # (a) CLF active, eq. (56) generalised to u_ref: lambda = g_c / cc
    if g_c > 0.0:
        lam = g_c / cc
        u = [ui - lam * ci for ui, ci in zip(ur, c1, strict=False)]
        if aa == 0.0 or sum(x * y for x, y in zip(av, u, strict=False)) <= s_max + 1e-9 * (1.0 + abs(s_max)):
            return MFQPSolution(tuple(u), lam / p, "clf")
    if aa == 0.0:  # no CBF restriction: only the CLF can be active
        lam = max(g_c, 0.0) / cc
        return MFQPSolution(tuple(ui - lam * ci for ui, ci in zip(ur, c1, strict=False)), lam / p, "clf")
    # (b) CBF active ((28)/(37) generalised): u = u_ref - g_b a, delta = 0
    if g_b > 0.0:
        u = [ui - g_b * ai for ui, ai in zip(ur, av, strict=False)]
        if psi0_clf + sum(x * y for x, y in zip(c1, u, strict=False)) <= 1e-9 * (1.0 + abs(psi0_clf)):
            return MFQPSolution(tuple(u), 0.0, "cbf")
    # (c) both active, eqs. (57)-(58), solved in the null space of a (no cancellation in det(A A^T)):
    # u = u0 + y, u0 = s_max a, y in a^perp; delta = psi0 + psi1.u; min |y - P u_ref|^2 + p delta^2
    def perp(v):
        t = sum(x * y for x, y in zip(av, v, strict=False))
        return [x - t * y for x, y in zip(v, av, strict=False)]

    y_ref = perp(ur)
    cvec = perp(c1)
    if sum(abs(v) for v in cvec) <= 1e-12 * sum(abs(v) for v in c1):
        cvec = [0.0] * n  # psi1 parallel to a: what perp leaves is rounding (it would tilt u by p delta cvec)
    c0 = psi0_clf + s_max * sum(x * y for x, y in zip(c1, av, strict=False))
    delta = (c0 + sum(x * y for x, y in zip(cvec, y_ref, strict=False))) / (1.0 + p * sum(v * v for v in cvec))
    u = [s_max * ai + yi - p * delta * ci for ai, yi, ci in zip(av, y_ref, cvec, strict=False)]
    if not all(math.isfinite(v) for v in u) or not math.isfinite(delta):
        # the solution lies beyond the float range (|s_max| / |a| near 1e308): report it, do not return NaN
        lam = max(g_c, 0.0) / cc
        return MFQPSolution(tuple(ui - lam * ci for ui, ci in zip(ur, c1, strict=False)), lam / p, "infeasible",
                            False)
    # the CLF row is active: delta = psi0 + psi1.u, taken from u itself so that the row holds to rounding
    delta = max(delta, psi0_clf + sum(x * y for x, y in zip(c1, u, strict=False)))
    return MFQPSolution(tuple(u), delta, "clf+cbf")


def mfqp_case_a(psi0_clf: float, psi1_clf, p: float) -> tuple[tuple[float, ...], float]:
    """Eq. (56), verbatim: (u*, delta*) = -psi0 / (|psi1|^2 + 1/p) [psi1^T; -1/p]."""
    f = -psi0_clf / (sum(float(v) ** 2 for v in psi1_clf) + 1.0 / p)
    return tuple(f * float(v) for v in psi1_clf), -f / p


def mfqp_case_c(psi0_clf: float, psi1_clf, psi_x0: float, psi_x1, p: float) -> tuple[tuple[float, ...], float]:
    """Eqs. (57)-(58), verbatim: (u*, delta_p*) = -A^T (A A^T)^-1 b, delta* = delta_p*/sqrt(p), with
    A = [[psi1_clf, -1/sqrt(p)], [psi_X1, 0]], b = [psi0_clf, psi_X0]."""
    import numpy as np

    n = len(psi1_clf)
    A = np.zeros((2, n + 1))
    A[0, :n] = psi1_clf
    A[0, n] = -1.0 / math.sqrt(p)
    A[1, :n] = psi_x1
    b = np.array([psi0_clf, psi_x0], dtype=float)
    z = -A.T @ np.linalg.solve(A @ A.T, b)
    return tuple(float(v) for v in z[:n]), float(z[n]) / math.sqrt(p)


def mfqp_matrices(psi0_clf: float, psi1_clf, cbf_rows) -> tuple[list[list[float]], list[float]]:
    """(A, b) over x = (u, delta) for :func:`~safe_energy_gym.cbf.qp.solve_qp` with slack:
    row (53) [psi1, -1] x <= -psi0 and one row [psi_X1, 0] x <= -psi_X0 per (psi_X0, psi_X1) in cbf_rows."""
    A = [[float(v) for v in psi1_clf] + [-1.0]]
    b = [-float(psi0_clf)]
    for b0, a1 in cbf_rows:
        A.append([float(v) for v in a1] + [0.0])
        b.append(-float(b0))
    return A, b


__all__ = [
    "MFQPSolution",
    "clf_alpha",
    "clf_row",
    "mfqp_case_a",
    "mfqp_case_c",
    "mfqp_matrices",
    "pd_clf_value",
    "solve_mfqp",
]
