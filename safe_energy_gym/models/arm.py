"""Two-link planar arm of the paper, Section VI-B, with point masses at the elbow and at the tip.

Kinematics (66): with link length l,

    x_e = l sin(q2) + l sin(q1 - q2),    y_e = l cos(q2) - l cos(q1 - q2),                 (66)

so q2 is link 1's absolute angle from the vertical (y up) and q1 the interior elbow angle (q1 = pi is a
straight arm); det J = -l^2 sin(q1). The end-effector Jacobian J(q) of (68) maps qdot to (x_e_dot, y_e_dot).

Inertial truth (the paper gives none; we choose point masses m1 at the elbow, m2 at the tip and massless
links, which makes the dynamics linear in the masses):

    D(q) = m1 A1 + m2 A2,  A1 = l^2 [[0, 0], [0, 1]],  A2 = J^T J = l^2 [[1, c - 1], [c - 1, 2 - 2c]],
    C(q, qdot) qdot = m2 l^2 s [-q2_dot^2, -q1_dot^2 + 2 q1_dot q2_dot],
    G(q) = g l [m2 sin(q1 - q2), -(m1 + m2) sin(q2) - m2 sin(q1 - q2)],

with c = cos q1, s = sin q1. Since the tip mass sits at the end effector, the task-space inertia is
D_e = J^-T D J^-1 = m2 I + m1 J^-T A1 J^-1.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .._validate import check_nonnegative, check_positive
from ..cbf._jit import njit
from .interval import iv_add, iv_cos, iv_mul, iv_mul_f, iv_rsub_f, iv_sin, iv_sq, iv_sub, iv_sub_f
from .kernels import (
    KIND_ARM,
    CompiledTerms,
    ModelKernels,
    enclosure_views,
    term_offsets,
    term_views,
)

# ---- compiled terms (P = (l, g), :mod:`.kernels` for the layouts) ----


@njit
def _fill_inertia(P, q, buf, oD0, oDs):
    """D0 = 0, Ds = [A1, A2] of the module docstring, m^2 (per kg), into the flat buffer at the offsets
    (:func:`.kernels.term_offsets`; Ds[k, j, i] at oDs + 4 k + 2 j + i)."""
    l2 = P[0] * P[0]
    c = math.cos(q[0])
    for i in range(4):
        buf[oDs + i] = buf[oD0 + i] = 0.0
    buf[oDs + 3] = l2
    buf[oDs + 4] = l2
    buf[oDs + 5] = buf[oDs + 6] = l2 * (c - 1.0)
    buf[oDs + 7] = l2 * (2.0 - 2.0 * c)


@njit
def _fill_bias(P, q, dq, buf, ob0, obs):
    """b0 = 0, bs = [b1, b2]: C qdot + G per kg (module docstring), N m per kg (bs[k, j] at obs + 2 k + j)."""
    lv, g = P[0], P[1]
    q1, q2, w1, w2 = q[0], q[1], dq[0], dq[1]
    s, sa, s2 = math.sin(q1), math.sin(q1 - q2), math.sin(q2)
    buf[ob0] = buf[ob0 + 1] = 0.0
    buf[obs] = 0.0
    buf[obs + 1] = -g * lv * s2
    buf[obs + 2] = lv * lv * s * (-w2 * w2) + g * lv * sa
    buf[obs + 3] = lv * lv * s * (-w1 * w1 + 2.0 * w1 * w2) + g * lv * (-s2 - sa)


@njit
def _fill_task(P, q, dq, buf, op, oJ, ojd):
    """(x_e, y_e) of (66), J of (68) (J[r, j] at oJ + 2 r + j) and J_dot qdot, m, m/rad, m/s^2."""
    lv, q2, w2 = P[0], q[1], dq[1]
    a, wa = q[0] - q2, dq[0] - w2
    ca, sa, c2, s2 = math.cos(a), math.sin(a), math.cos(q2), math.sin(q2)
    buf[op] = lv * s2 + lv * sa
    buf[op + 1] = lv * c2 - lv * ca
    buf[oJ], buf[oJ + 1] = lv * ca, lv * (c2 - ca)
    buf[oJ + 2], buf[oJ + 3] = lv * sa, lv * (-s2 - sa)
    buf[ojd] = lv * (-s2 * w2 * w2 - sa * wa * wa)
    buf[ojd + 1] = lv * (-c2 * w2 * w2 + ca * wa * wa)


@njit
def arm_tick_terms_into(P, q, dq, out):
    """The seven terms at (q, dq) into the flat buffer ``out`` (:func:`.kernels.term_size` (2, 2, 2) = 26)."""
    o1, o2, o3, o4, o5, o6 = term_offsets(2, 2, 2)
    _fill_inertia(P, q, out, 0, o1)
    _fill_bias(P, q, dq, out, o2, o3)
    _fill_task(P, q, dq, out, o4, o5, o6)


@njit
def arm_tick_terms(P, q, dq):
    """(D0, Ds, b0, bs, p, J, jd) at (q, dq) (:mod:`.kernels`)."""
    out = np.empty(26)
    arm_tick_terms_into(P, q, dq, out)
    return term_views(out, 2, 2, 2)


@njit
def arm_potential(P, q):
    """(V0, Vs (2,)) = (0, [g y_elbow, g y_tip]), J per kg (G = dV/dq)."""
    lv, g = P[0], P[1]
    Vs = np.empty(2)
    Vs[0] = g * lv * math.cos(q[1])
    tip = np.empty(8)
    _fill_task(P, q, q, tip, 0, 2, 6)
    Vs[1] = g * tip[1]
    return 0.0, Vs


@njit
def arm_energies(P, q, dq):
    """(e0, es (2,)) = (0, [qdot^T A_i qdot / 2 + V_i]), J per kg (eq. (3) plus V)."""
    Ds = arm_tick_terms(P, q, dq)[1]
    V0, es = arm_potential(P, q)
    for i in range(2):
        es[i] += 0.5 * (dq[0] * (Ds[i, 0, 0] * dq[0] + Ds[i, 0, 1] * dq[1]) + dq[1] * (Ds[i, 1, 0] * dq[0] + Ds[i, 1, 1] * dq[1]))
    return V0, es


@njit
def arm_enclose_into(P, q_lo, q_hi, dq_lo, dq_hi, lo, hi):
    """Enclosures over the state box into the flat buffers lo, hi (:mod:`.kernels`): interval evaluation of
    (66), (68) and the basis above, in the same order of operations."""
    lo[:] = 0.0
    hi[:] = 0.0
    oD, _, ob, op, oJ, oj = term_offsets(2, 2, 2)
    lv, g = P[0], P[1]
    l2 = lv * lv
    q1l, q1h, q2l, q2h = q_lo[0], q_hi[0], q_lo[1], q_hi[1]
    al, ah = iv_sub(q1l, q1h, q2l, q2h)
    wal, wah = iv_sub(dq_lo[0], dq_hi[0], dq_lo[1], dq_hi[1])
    cl, ch = iv_cos(q1l, q1h)
    sl, sh = iv_sin(q1l, q1h)
    cal, cah = iv_cos(al, ah)
    sal, sah = iv_sin(al, ah)
    c2l, c2h = iv_cos(q2l, q2h)
    s2l, s2h = iv_sin(q2l, q2h)
    w2sl, w2sh = iv_sq(dq_lo[1], dq_hi[1])
    wasl, wash = iv_sq(wal, wah)
    glv = g * lv
    lo[oD + 3] = hi[oD + 3] = l2  # Ds[0, 1, 1]
    lo[oD + 4] = hi[oD + 4] = l2  # Ds[1, 0, 0]
    x, y = iv_sub_f(cl, ch, 1.0)
    lo[oD + 5], hi[oD + 5] = iv_mul_f(x, y, l2)  # Ds[1, 0, 1] = Ds[1, 1, 0]
    lo[oD + 6], hi[oD + 6] = lo[oD + 5], hi[oD + 5]
    x, y = iv_mul_f(cl, ch, 2.0)
    x, y = iv_rsub_f(2.0, x, y)
    lo[oD + 7], hi[oD + 7] = iv_mul_f(x, y, l2)  # Ds[1, 1, 1]
    lo[ob + 1], hi[ob + 1] = iv_mul_f(s2l, s2h, -g * lv)  # bs[0, 1]
    x, y = iv_mul_f(sl, sh, -l2)
    x, y = iv_mul(x, y, w2sl, w2sh)
    u, v = iv_mul_f(sal, sah, glv)
    lo[ob + 2], hi[ob + 2] = iv_add(x, y, u, v)  # bs[1, 0]
    x, y = iv_mul_f(sl, sh, l2)
    u, v = iv_sub(w2sl, w2sh, wasl, wash)
    x, y = iv_mul(x, y, u, v)
    u, v = iv_sub(-s2h, -s2l, sal, sah)
    u, v = iv_mul_f(u, v, glv)
    lo[ob + 3], hi[ob + 3] = iv_add(x, y, u, v)  # bs[1, 1]
    x, y = iv_add(s2l, s2h, sal, sah)
    lo[op], hi[op] = iv_mul_f(x, y, lv)
    x, y = iv_sub(c2l, c2h, cal, cah)
    lo[op + 1], hi[op + 1] = iv_mul_f(x, y, lv)
    lo[oJ], hi[oJ] = iv_mul_f(cal, cah, lv)
    lo[oJ + 1], hi[oJ + 1] = lo[op + 1], hi[op + 1]  # (c2 - ca) l, the same interval as y_e
    lo[oJ + 2], hi[oJ + 2] = iv_mul_f(sal, sah, lv)
    x, y = iv_sub(-s2h, -s2l, sal, sah)
    lo[oJ + 3], hi[oJ + 3] = iv_mul_f(x, y, lv)
    x, y = iv_mul(-s2h, -s2l, w2sl, w2sh)
    u, v = iv_mul(sal, sah, wasl, wash)
    x, y = iv_sub(x, y, u, v)
    lo[oj], hi[oj] = iv_mul_f(x, y, lv)
    x, y = iv_mul(-c2h, -c2l, w2sl, w2sh)
    u, v = iv_mul(cal, cah, wasl, wash)
    x, y = iv_add(x, y, u, v)
    lo[oj + 1], hi[oj + 1] = iv_mul_f(x, y, lv)


@njit
def arm_enclose(P, q_lo, q_hi, dq_lo, dq_hi):
    """The 14 enclosure arrays (:mod:`.kernels`)."""
    lo, hi = np.empty(26), np.empty(26)
    arm_enclose_into(P, q_lo, q_hi, dq_lo, dq_hi, lo, hi)
    return enclosure_views(lo, hi, 2, 2, 2)


ARM_KERNELS = ModelKernels(arm_tick_terms, arm_tick_terms_into, arm_potential, arm_energies, arm_enclose, arm_enclose_into)


@dataclass(frozen=True)
class TwoLinkArm(CompiledTerms):
    """The paper's 2-DOF arm. ``length`` (both links) in m, ``g`` in m/s^2; q = (q1, q2) rad."""

    length: float = 1.0
    g: float = 9.81

    n = 2
    n_masses = 2  # m1 at the elbow, m2 at the tip
    n_params = 2  # robot-model protocol (:mod:`.protocol`): the two masses
    psd_basis = True  # A1 = l^2 e2 e2^T, A2 = J^T J
    kernels = ARM_KERNELS  # compiled terms (:mod:`.kernels`); kernel_params = (l, g)
    kernel_kind = KIND_ARM
    kernel_task_dim = 2

    def __post_init__(self) -> None:
        check_positive(self.length, "TwoLinkArm.length")
        check_nonnegative(self.g, "TwoLinkArm.g")  # g = 0 allowed (energy tests)
        object.__setattr__(self, "kernel_params", np.array([float(self.length), float(self.g)]))

    # ---- kinematics (filter's view) ----
    # The protocol (:mod:`.protocol`: task_point = (x_e, y_e) of (66), task_jacobian = J of (68),
    # task_jdot_qdot, inertia_basis = (0, [A1, A2]), bias_basis = (0, [b1, b2]), potential_basis =
    # (0, [g y_elbow, g y_tip]), enclose) comes from :class:`.kernels.CompiledTerms` over the kernels above.
    def end_effector(self, q: np.ndarray) -> np.ndarray:
        """(x_e, y_e) of eq. (66) in m, shape (2,)."""
        return self.task_point(q)

    def elbow(self, q: np.ndarray) -> np.ndarray:
        """Elbow position (x, y) in m, shape (2,)."""
        return np.array([self.length * math.sin(q[1]), self.length * math.cos(q[1])])

    def jacobian(self, q: np.ndarray) -> np.ndarray:
        """J(q) of eq. (68), d(x_e, y_e)/dq, shape (2, 2), m/rad."""
        return self.task_jacobian(q)

    def jacobian_dot_qdot(self, q: np.ndarray, dq: np.ndarray) -> np.ndarray:
        """J_dot(q, qdot) qdot in m/s^2, shape (2,): the end-effector acceleration at qddot = 0."""
        return self.task_jdot_qdot(q, dq)

    # ---- inertial truth (simulator only) ----
    def inertia(self, q: np.ndarray, masses) -> np.ndarray:
        """D(q) in kg m^2, shape (2, 2)."""
        _, (a1, a2) = self.inertia_basis(q)
        return float(masses[0]) * a1 + float(masses[1]) * a2

    def inertia_derivatives(self, q: np.ndarray, masses) -> tuple[np.ndarray, ...]:
        """(dD/dq1, dD/dq2), each (2, 2)."""
        s = math.sin(q[0])
        k = float(masses[1]) * self.length**2
        return (k * np.array([[0.0, -s], [-s, 2.0 * s]]), np.zeros((2, 2)))

    def coriolis(self, q: np.ndarray, dq: np.ndarray, masses) -> np.ndarray:
        """Christoffel-form C(q, qdot), shape (2, 2), so that D_dot - 2C is skew-symmetric (Property 1)."""
        dD = self.inertia_derivatives(q, masses)
        n = 2
        C = np.zeros((n, n))
        for k in range(n):
            for j in range(n):
                C[k, j] = sum(0.5 * (dD[i][k, j] + dD[j][k, i] - dD[k][i, j]) * dq[i] for i in range(n))
        return C

    def gravity(self, q: np.ndarray, masses) -> np.ndarray:
        """G(q) in N m, shape (2,)."""
        q1, q2 = float(q[0]), float(q[1])
        m1, m2 = float(masses[0]), float(masses[1])
        sa = math.sin(q1 - q2)
        gl = self.g * self.length
        return np.array([gl * m2 * sa, gl * (-(m1 + m2) * math.sin(q2) - m2 * sa)])

    def forward_dynamics(self, q: np.ndarray, dq: np.ndarray, u: np.ndarray, masses) -> np.ndarray:
        """qddot = D^-1 (u - C qdot - G), rad/s^2, shape (2,)."""
        return np.array(self.acceleration_scalar(q[0], q[1], dq[0], dq[1], u[0], u[1], masses[0], masses[1]))

    def acceleration_scalar(self, q1, q2, w1, w2, u1, u2, m1, m2) -> tuple[float, float]:
        """Fast float version of :meth:`forward_dynamics`."""
        lv, g = self.length, self.g
        l2 = lv * lv
        c, s = math.cos(q1), math.sin(q1)
        sa = math.sin(q1 - q2)
        s2 = math.sin(q2)
        r1 = u1 - (m2 * l2 * s * (-w2 * w2) + g * lv * m2 * sa)
        r2 = u2 - (m2 * l2 * s * (-w1 * w1 + 2.0 * w1 * w2) + g * lv * (-(m1 + m2) * s2 - m2 * sa))
        d11 = m2 * l2
        d12 = m2 * l2 * (c - 1.0)
        d22 = m1 * l2 + m2 * l2 * (2.0 - 2.0 * c)
        det = d11 * d22 - d12 * d12
        return ((d22 * r1 - d12 * r2) / det, (d11 * r2 - d12 * r1) / det)

    def kinetic_energy(self, q: np.ndarray, dq: np.ndarray, masses) -> float:
        """E = 1/2 qdot^T D qdot in J, eq. (3)."""
        dq = np.asarray(dq, dtype=float)
        return 0.5 * float(dq @ self.inertia(q, masses) @ dq)

    def potential_energy(self, q: np.ndarray, masses) -> float:
        """V = g (m1 y_elbow + m2 y_tip) in J, so that G = dV/dq."""
        _, (v1, v2) = self.potential_basis(q)
        return float(masses[0]) * v1 + float(masses[1]) * v2
