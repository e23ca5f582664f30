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


@dataclass(frozen=True)
class TwoLinkArm:
    """The paper's 2-DOF arm. ``length`` (both links) in m, ``g`` in m/s^2; q = (q1, q2) rad."""

    length: float = 1.0
    g: float = 9.81

    n = 2
    n_masses = 2  # m1 at the elbow, m2 at the tip
    n_params = 2  # robot-model protocol (:mod:`.protocol`): the two masses
    psd_basis = True  # A1 = l^2 e2 e2^T, A2 = J^T J

    def __post_init__(self) -> None:
        check_positive(self.length, "TwoLinkArm.length")
        check_nonnegative(self.g, "TwoLinkArm.g")  # g = 0 allowed (energy tests)

    # ---- kinematics (filter's view) ----
    def end_effector(self, q: np.ndarray) -> np.ndarray:
        """(x_e, y_e) of eq. (66) in m, shape (2,)."""
        q1, q2 = float(q[0]), float(q[1])
        lv = self.length
        return np.array([lv * math.sin(q2) + lv * math.sin(q1 - q2), lv * math.cos(q2) - lv * math.cos(q1 - q2)])

    def elbow(self, q: np.ndarray) -> np.ndarray:
        """Elbow position (x, y) in m, shape (2,)."""
        return np.array([self.length * math.sin(q[1]), self.length * math.cos(q[1])])

    def jacobian(self, q: np.ndarray) -> np.ndarray:
        """J(q) of eq. (68), d(x_e, y_e)/dq, shape (2, 2), m/rad."""
        q1, q2 = float(q[0]), float(q[1])
        lv = self.length
        a = q1 - q2
        ca, sa = math.cos(a), math.sin(a)
        return np.array([[lv * ca, lv * (math.cos(q2) - ca)], [lv * sa, lv * (-math.sin(q2) - sa)]])

    def jacobian_dot_qdot(self, q: np.ndarray, dq: np.ndarray) -> np.ndarray:
        """J_dot(q, qdot) qdot in m/s^2, shape (2,): the end-effector acceleration at qddot = 0."""
        q1, q2 = float(q[0]), float(q[1])
        w2 = float(dq[1])
        wa = float(dq[0]) - w2
        a = q1 - q2
        lv = self.length
        return np.array(
            [lv * (-math.sin(q2) * w2 * w2 - math.sin(a) * wa * wa), lv * (-math.cos(q2) * w2 * w2 + math.cos(a) * wa * wa)]
        )

    def task_point(self, q: np.ndarray) -> np.ndarray:
        """The constrained coordinate p = (x_e, y_e) of (66), m, shape (2,)."""
        return self.end_effector(q)

    def task_jacobian(self, q: np.ndarray) -> np.ndarray:
        """dp/dq = J(q) of (68), shape (2, 2)."""
        return self.jacobian(q)

    def task_jdot_qdot(self, q: np.ndarray, dq: np.ndarray) -> np.ndarray:
        """J_dot qdot, m/s^2, shape (2,)."""
        return self.jacobian_dot_qdot(q, dq)

    def inertia_basis(self, q: np.ndarray) -> tuple[np.ndarray, list[np.ndarray]]:
        """Protocol (:mod:`.protocol`): (D0, [A1, A2]) with D = D0 + m1 A1 + m2 A2, D0 = 0; each (2, 2), m^2."""
        return np.zeros((2, 2)), list(self._mass_inertia_basis(q))

    def _mass_inertia_basis(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        l2 = self.length**2
        c = math.cos(q[0])
        return (np.array([[0.0, 0.0], [0.0, l2]]), np.array([[l2, l2 * (c - 1.0)], [l2 * (c - 1.0), l2 * (2.0 - 2.0 * c)]]))

    def bias_basis(self, q: np.ndarray, dq: np.ndarray) -> tuple[np.ndarray, list[np.ndarray]]:
        """Protocol: (b0, [b1, b2]) with C qdot + G = b0 + m1 b1 + m2 b2, b0 = 0; each (2,), N m per kg."""
        return np.zeros(2), list(self._mass_bias_basis(q, dq))

    def potential_basis(self, q: np.ndarray) -> tuple[float, list[float]]:
        """(V0, [V1, V2]) = (0, [g y_elbow, g y_tip]), J per kg."""
        return 0.0, [self.g * self.length * math.cos(q[1]), self.g * float(self.end_effector(q)[1])]

    def enclose(self, q_lo, q_hi, dq_lo, dq_hi):
        """Rigorous enclosures over a state box (protocol, :class:`.protocol.Enclosure`): interval
        evaluation of (66), (68) and the basis above (:mod:`.interval`)."""
        from .interval import Interval, icos, interval_pair, isin, isq
        from .protocol import Enclosure

        q1, q2 = Interval(float(q_lo[0]), float(q_hi[0])), Interval(float(q_lo[1]), float(q_hi[1]))
        w1, w2 = Interval(float(dq_lo[0]), float(dq_hi[0])), Interval(float(dq_lo[1]), float(dq_hi[1]))
        lv, g = self.length, self.g
        l2 = lv * lv
        a = q1 - q2
        wa = w1 - w2
        c, s = icos(q1), isin(q1)
        ca, sa, c2, s2 = icos(a), isin(a), icos(q2), isin(q2)
        w2s, was = isq(w2), isq(wa)
        Z = Interval(0.0)

        def pair(m):
            return interval_pair(m)

        A1 = [[Z, Z], [Z, Interval(l2)]]
        off = (c - 1.0) * l2
        A2 = [[Interval(l2), off], [off, (2.0 - 2.0 * c) * l2]]
        b1 = [Z, s2 * (-g * lv)]
        b2 = [s * (-l2) * w2s + sa * (g * lv), s * l2 * (w2s - was) + (-s2 - sa) * (g * lv)]
        p = [(s2 + sa) * lv, (c2 - ca) * lv]
        J = [[ca * lv, (c2 - ca) * lv], [sa * lv, (-s2 - sa) * lv]]
        jd = [(-s2 * w2s - sa * was) * lv, (-c2 * w2s + ca * was) * lv]
        z2 = np.zeros((2, 2))
        return Enclosure(D0=(z2, z2.copy()), D=[pair(A1), pair(A2)], b0=(np.zeros(2), np.zeros(2)),
                         b=[pair(b1), pair(b2)], p=pair(p), J=pair(J), jd=pair(jd))

    def _mass_bias_basis(self, q: np.ndarray, dq: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        q1, q2 = float(q[0]), float(q[1])
        w1, w2 = float(dq[0]), float(dq[1])
        lv, g = self.length, self.g
        s = math.sin(q1)
        sa = math.sin(q1 - q2)
        s2 = math.sin(q2)
        b1 = np.array([0.0, -g * lv * s2])
        b2 = np.array([lv * lv * s * (-w2 * w2) + g * lv * sa, lv * lv * s * (-w1 * w1 + 2.0 * w1 * w2) + g * lv * (-s2 - sa)])
        return (b1, b2)

    # ---- inertial truth (simulator only) ----
    def inertia(self, q: np.ndarray, masses) -> np.ndarray:
        """D(q) in kg m^2, shape (2, 2)."""
        a1, a2 = self._mass_inertia_basis(q)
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
        y1 = self.length * math.cos(q[1])
        y2 = self.end_effector(q)[1]
        return self.g * (float(masses[0]) * y1 + float(masses[1]) * y2)
