"""Velocity (relative degree one) RCBF of Section IV: (33)-(37), the pendulum laws of VI-A, the arm's (74).

Constraint h = v_d - J_v(q) qdot (30) (pendulum: h = v_d - theta_dot (29); arm: h = v_d - x_e_dot (72)).
Splitting the (task-space) dynamics into the constrained coordinate and the rest and eliminating the rest
gives the Schur-complement inertia D_s (32); then

    h_v = 1/2 h D_s h (33),  B_v = 1/h_v = 2 / (D_s h^2),
    B_v_dot = -(1/h_v^2) (1/2 h D_s_dot h + h D_s h_dot)                               (34)
            = -(1/h_v^2) (1/2 h D_s_dot h + h (C_s qdot + G_s) - h u_1 - h psi_v u_2)   (35)

with psi_v = -D_12 D_22^-1. Since h/h_v^2 = 4/(D_s^2 h^3), B_v_dot = 4/(D_s^2 h^3) [X + u_1 + psi_v u_2]
with the drift X = -1/2 h D_s_dot - C_s qdot - G_s <= c_u (1/2 h |qdot| + |qdot|^2 + 1) (Property 2).

Rows (36), REFORMULATED: the paper prints psi01 = 1/(c_l^2 h^3), psi11 = 1/(c_u^2 h^3); the exact factor
is h/h_v^2 = 4/(D_s^2 h^3), so the printed rows certify B_v_dot <= 4 alpha_3(h) (equivalently they are the
rows for B = 1/(4 h_v)). We keep the factor 4 so the rows certify B_v_dot <= alpha_3(h) for B_v = 1/h_v:

    psi00 = 4 c_u / (s_lo^2 h^3) (1/2 h |v| + |v|^2 + 1) - c h,
    k01 = 4 / (s_lo^2 h^3),  k11 = 4 / (s_hi^2 h^3)                                   (36)

(c_l -> s_lo, c_u -> s_hi for the D_s bounds of Property 2 (a); the drift keeps the lumped c_u.) The
gamma-row (VC) of Corollary 2 is (1/gamma) psi00 + k [1, gamma psi_hat_v] u <= 0 with the NOMINAL
psi_hat_v = -D12_hat D22_hat^-1; both sign rows share the normal a = [1, gamma psi_hat_v] (times J^-T
for the arm, (74)), so the filter is again one half-space a . u <= s_max.

Arm (74): task coordinates p = (x_e, y_e), D_e = J^-T D J^-1 (70), f = J^-T u; D_s eliminates y_e_ddot.
Reformulated there: |v| = |p_dot| (task velocity) in psi00, psi_hat_v from D_e with nominal masses,
the normal in joint torques is a_u = J^-1 [1, gamma psi_hat_v]^T (since [1, g psi] J^-T u = a_u . u).
The task transformation needs det J != 0; Property 2 holds only on compact sets away from singularities,
so no constant c_u bounds the drift on the whole workspace: the row is NOT a guarantee (see tests).
"""

from __future__ import annotations

import math

from .._validate import as_vector, check_positive
from ..errors import InvalidParameterError, OutsideSafeSetError
from ..models.bounds import InertiaBounds, check_bounds
from .constraints import VelocityLimit


def velocity_barrier(h: float, D_s: float) -> float:
    """B_v = 1/h_v = 2/(D_s h^2), eq. (33). h in task velocity units, D_s in kg (m^2)."""
    return 2.0 / (D_s * h * h)


def velocity_barrier_dot(h: float, hdot: float, D_s: float, D_s_dot: float) -> float:
    """B_v_dot of (34): -(1/h_v^2) (1/2 D_s_dot h^2 + D_s h h_dot), with h_v = 1/2 D_s h^2."""
    hv = 0.5 * D_s * h * h
    return -(0.5 * D_s_dot * h * h + D_s * h * hdot) / (hv * hv)


def velocity_barrier_dot_reduced(h: float, D_s: float, D_s_dot: float, n_s: float, u_eff: float) -> float:
    """B_v_dot of (35): n_s = C_s qdot + G_s (N or N m), u_eff = u_1 - D12 D22^-1 u_2 (the reduced input)."""
    hv = 0.5 * D_s * h * h
    return -(0.5 * h * D_s_dot * h + h * n_s - h * u_eff) / (hv * hv)


def schur_complement(D, axis: int = 0) -> tuple[float, tuple[float, ...]]:
    """(D_s, psi_v) of (32) for an (n, n) inertia: D_s = D_kk - D_ko D_oo^-1 D_ok, psi_v = -D_ko D_oo^-1.

    n = 1: (D_00, ()). n = 2: plain floats. Larger n: numpy.
    """
    n = len(D)
    if n == 1:
        return float(D[0][0]), ()
    if n == 2:
        o = 1 - axis
        dkk, dko, doo = float(D[axis][axis]), float(D[axis][o]), float(D[o][o])
        return dkk - dko * dko / doo, (-dko / doo,)
    import numpy as np

    D = np.asarray(D, dtype=float)
    others = [i for i in range(n) if i != axis]
    Doo = D[np.ix_(others, others)]
    dko = D[axis, others]
    psi = -np.linalg.solve(Doo, dko)
    return float(D[axis, axis] + dko @ psi), tuple(float(v) for v in psi)


def task_inertia(J, D):
    """D_e = J^-T D J^-1 of (70), numpy (n, n). Raises InvalidParameterError at a singular J."""
    import numpy as np

    J = np.asarray(J, dtype=float)
    if abs(np.linalg.det(J)) < 1e-12:
        raise InvalidParameterError(f"task_inertia: got a singular Jacobian {J.tolist()}; expected det J != 0.")
    Ji = np.linalg.inv(J)
    return Ji.T @ np.asarray(D, dtype=float) @ Ji


def velocity_rows(h: float, v_sq: float, bounds: InertiaBounds, c: float) -> tuple[float, float, float]:
    """(psi00, k01, k11) of (36) with the factor 4 kept (module docstring). v_sq = |qdot|^2 or |p_dot|^2."""
    h3 = h * h * h
    k01 = 4.0 / (bounds.s_lo * bounds.s_lo * h3)
    k11 = 4.0 / (bounds.s_hi * bounds.s_hi * h3)
    psi00 = k01 * bounds.c_u * (0.5 * h * math.sqrt(v_sq) + v_sq + 1.0) - c * h
    return psi00, k01, k11


def velocity_s_max(psi00: float, k01: float, k11: float, gamma: float = 1.0) -> float:
    """Largest admissible a . u under both gamma-rows (1/gamma) psi00 + k a . u <= 0, k in {k01, k11}."""
    b = psi00 / gamma
    return min(-b / k01, -b / k11)


def vc_min_norm_law(psi10: float, psi11: float, psi_hat, gamma: float) -> tuple[float, ...]:
    """The paper's closed form (37) for (VQP): 0 if psi10 <= 0, else
    -(psi10/gamma)/(psi11 (1 + gamma^2 |psi_hat|^2)) [1, gamma psi_hat] (the paper writes 1/psi11 = c_u^2 h^3)."""
    psi_hat = tuple(float(v) for v in psi_hat)
    if psi10 <= 0.0:
        return (0.0,) * (1 + len(psi_hat))
    nn = 1.0 + gamma * gamma * sum(v * v for v in psi_hat)
    f = -(psi10 / gamma) / (psi11 * nn)
    return (f, *tuple(f * gamma * v for v in psi_hat))


# ---------------------------------------------------------------- pendulum laws of Section VI-A

def pendulum_position_law_paper(theta: float, dtheta: float, c_u: float, c: float,
                                theta_max: float = math.pi / 2) -> float:
    """The law printed after (63), verbatim: h = theta_max^2 - theta^2, h_dot = -2 theta theta_dot,
    T* = 0 if -h_dot/h^2 - c h + c_u theta_dot < 0, else h_dot/(h^2 theta_dot) + c h/theta_dot - c_u (N m).

    NOTE: (63) drops the factor 1/(1+E)^2 of (61) and bounds theta_dot m g sin(theta)/L by c_u theta_dot,
    which is an upper bound only for theta_dot >= 0; the law is not a guarantee (see tests).
    """
    h = theta_max * theta_max - theta * theta
    hdot = -2.0 * theta * dtheta
    if -hdot / (h * h) - c * h + c_u * dtheta < 0.0:
        return 0.0
    return hdot / (h * h * dtheta) + c * h / dtheta - c_u


def pendulum_velocity_barrier_paper(dtheta: float, v_d: float, m: float) -> float:
    """B of (64): 1/(m (v_d - theta_dot)^2) (= B_v/2 of (33) with D_s = m)."""
    h = v_d - dtheta
    return 1.0 / (m * h * h)


def pendulum_velocity_law_paper(dtheta: float, v_d: float, c_l: float, c_u: float, c: float) -> float:
    """The law printed after (65), verbatim: T* = 0 if 2 c_u - c c_l^2 h^4 < 0, else -c_u + c c_l^2 h^4 / 2,
    h = v_d - theta_dot. Certifies (65) when c_l <= m and m g / L <= c_u."""
    h = v_d - dtheta
    h4 = h * h * h * h
    if 2.0 * c_u - c * c_l * c_l * h4 < 0.0:
        return 0.0
    return -c_u + 0.5 * c * c_l * c_l * h4


def pendulum_velocity_torque_max(dtheta: float, v_d: float, s_lo: float, g_max: float, c: float) -> float:
    """Filter form of the law after (65): (65) <=> T <= c m^2 h^4/2 - m g sin(theta)/L, which holds for every
    m >= s_lo with m g / L <= g_max whenever T <= T_max = c s_lo^2 h^4 / 2 - g_max (N m)."""
    h = v_d - dtheta
    return 0.5 * c * s_lo * s_lo * h * h * h * h - g_max


# ---------------------------------------------------------------- arm, eq. (74)

def arm_velocity_halfspace(J, dp, h: float, Dhat, bounds: InertiaBounds, c: float, gamma: float,
                           axis: int = 0) -> tuple[tuple[float, float], float, float]:
    """Row (74) in filter form for a 2-DOF arm: returns (a_u, s_max, psi00) with a_u . u <= s_max.

    J: (2, 2) task Jacobian, dp = J qdot (m/s), h = v_d - dp[axis] > 0, Dhat: (2, 2) NOMINAL joint inertia.
    a_u = J^-1 [1, gamma psi_hat_v] (ordered by axis). Raises ZeroDivisionError at det J = 0 (caller's job).
    """
    j00, j01, j10, j11 = J[0][0], J[0][1], J[1][0], J[1][1]
    det = j00 * j11 - j01 * j10
    # J^-1 = [[i00, i01], [i10, i11]]
    i00, i01, i10, i11 = j11 / det, -j01 / det, -j10 / det, j00 / det
    d00, d01, d11 = Dhat[0][0], Dhat[0][1], Dhat[1][1]
    # D_e = J^-T D J^-1 ; M = D J^-1
    m00 = d00 * i00 + d01 * i10
    m01 = d00 * i01 + d01 * i11
    m10 = d01 * i00 + d11 * i10
    m11 = d01 * i01 + d11 * i11
    e00 = i00 * m00 + i10 * m10
    e01 = i00 * m01 + i10 * m11
    e11 = i01 * m01 + i11 * m11
    if axis == 0:
        psi_hat = -e01 / e11
        at = (1.0, gamma * psi_hat)
    else:
        psi_hat = -e01 / e00
        at = (gamma * psi_hat, 1.0)
    a_u = (i00 * at[0] + i01 * at[1], i10 * at[0] + i11 * at[1])
    psi00, k01, k11 = velocity_rows(h, dp[0] * dp[0] + dp[1] * dp[1], bounds, c)
    return a_u, velocity_s_max(psi00, k01, k11, gamma), psi00


def compute_arm_velocity_halfspace(model, limit: VelocityLimit, bounds: InertiaBounds, q, dq,
                                   nominal_masses, c: float, gamma: float):
    """Validated (74): returns (h, a_u (2,), s_max). Raises OutsideSafeSetError if h <= 0 and
    InvalidParameterError at a (near) singular Jacobian (|det J| < 1e-9)."""
    qv, dqv = as_vector(q, 2, "q"), as_vector(dq, 2, "dq")
    check_bounds(bounds)
    c = check_positive(c, "c (alpha_3 gain)")
    if not 0.0 < gamma <= 1.0:
        raise InvalidParameterError(f"gamma: got {gamma!r}; expected 0 < gamma < 1 (Corollary 2), e.g. 0.9.")
    J = model.task_jacobian(qv)
    dp = J @ dqv
    h = float(limit.v_max - dp[limit.axis])
    if h <= 0.0:
        raise OutsideSafeSetError(
            f"compute_arm_velocity_halfspace: got h = v_d - p_dot[{limit.axis}] = {h:g}; expected h > 0 (task "
            f"velocity below v_d = {limit.v_max:g}). The barrier B_v = 1/h_v is undefined there."
        )
    if abs(float(J[0, 0] * J[1, 1] - J[0, 1] * J[1, 0])) < 1e-9:
        raise InvalidParameterError(
            f"compute_arm_velocity_halfspace: got a singular Jacobian at q = {qv.tolist()}; expected det J != 0 "
            f"((74) uses J^-T). Avoid the straight/folded arm (sin q1 = 0)."
        )
    Dhat = model.inertia(qv, nominal_masses)
    a_u, s_max, _ = arm_velocity_halfspace(J.tolist(), dp.tolist(), h, Dhat.tolist(), bounds, float(c),
                                           float(gamma), int(limit.axis))
    return h, a_u, s_max


__all__ = [
    "arm_velocity_halfspace",
    "compute_arm_velocity_halfspace",
    "pendulum_position_law_paper",
    "pendulum_velocity_barrier_paper",
    "pendulum_velocity_law_paper",
    "pendulum_velocity_torque_max",
    "schur_complement",
    "task_inertia",
    "vc_min_norm_law",
    "velocity_barrier",
    "velocity_barrier_dot",
    "velocity_barrier_dot_reduced",
    "velocity_rows",
    "velocity_s_max",
]
