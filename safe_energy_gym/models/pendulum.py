"""Simple pendulum of the paper, eq. (59), with theta measured from upright.

    m * theta_ddot - (m g / L) * sin(theta) = T                                    (59)

so D(q) = m (kg m^2 for L = 1 m; the paper writes the inertia as m), C = 0 and G(q) = -(m g / L) sin(theta).

The model is stateless and splits in two faces (DESIGN.md section 2):
- kinematics (known to the filter): ``n``, ``length``, ``g``, ``bob_position``;
- inertial truth (known only to the simulator): every method that takes ``masses``.
Inertia and bias are linear in the mass: D = m A_1, C qdot + G = m b_1(q, qdot).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .._validate import check_nonnegative, check_positive


@dataclass(frozen=True)
class Pendulum:
    """Pendulum of eq. (59). ``length`` in m, ``g`` in m/s^2. State q = (theta,) rad, qdot rad/s."""

    length: float = 1.0
    g: float = 9.81

    n = 1  # degrees of freedom
    n_masses = 1  # one point mass at the bob
    n_params = 1  # robot-model protocol (:mod:`.protocol`): one unknown scale, the mass
    psd_basis = True

    def __post_init__(self) -> None:
        check_positive(self.length, "Pendulum.length")
        check_nonnegative(self.g, "Pendulum.g")  # g = 0 allowed (energy tests)

    # ---- kinematics (filter's view) ----
    def bob_position(self, q: np.ndarray) -> np.ndarray:
        """Bob position (x, y) in m, y up, shape (2,)."""
        return np.array([self.length * math.sin(q[0]), self.length * math.cos(q[0])])

    def task_point(self, q: np.ndarray) -> np.ndarray:
        """The constrained coordinate p = theta (rad), shape (1,)."""
        return np.array([float(q[0])])

    def task_jacobian(self, q: np.ndarray) -> np.ndarray:
        """dp/dq = [[1]], shape (1, 1)."""
        return np.ones((1, 1))

    def task_jdot_qdot(self, q: np.ndarray, dq: np.ndarray) -> np.ndarray:
        """J_dot qdot = 0, shape (1,)."""
        return np.zeros(1)

    def inertia_basis(self, q: np.ndarray) -> tuple[np.ndarray, list[np.ndarray]]:
        """Protocol (:mod:`.protocol`): D(q, m) = D0 + m A_1 with D0 = 0, A_1 = [[1]]. Returns (D0, [A_1]), (1, 1)."""
        return np.zeros((1, 1)), [np.ones((1, 1))]

    def bias_basis(self, q: np.ndarray, dq: np.ndarray) -> tuple[np.ndarray, list[np.ndarray]]:
        """Protocol: C qdot + G = b0 + m b_1 with b0 = 0, b_1 = -(g/L) sin(theta). Returns (b0, [b_1]), (1,)."""
        return np.zeros(1), [np.array([-(self.g / self.length) * math.sin(q[0])])]

    def potential_basis(self, q: np.ndarray) -> tuple[float, list[float]]:
        """(V0, [V_1]) = (0, [(g/L) cos(theta)]), J per kg (G = dV/dq)."""
        return 0.0, [self.g / self.length * math.cos(q[0])]

    def enclose(self, q_lo, q_hi, dq_lo, dq_hi):
        """Rigorous enclosures over a state box (protocol, :class:`.protocol.Enclosure`)."""
        from .interval import Interval, isin
        from .protocol import Enclosure

        th = Interval(float(q_lo[0]), float(q_hi[0]))
        sb = isin(th) * (-(self.g / self.length))
        z1, o11 = np.zeros(1), np.ones((1, 1))
        return Enclosure(
            D0=(np.zeros((1, 1)), np.zeros((1, 1))), D=[(o11, o11.copy())], b0=(z1, z1.copy()),
            b=[(np.array([sb.lo]), np.array([sb.hi]))], p=(np.array([th.lo]), np.array([th.hi])),
            J=(o11.copy(), o11.copy()), jd=(z1.copy(), z1.copy()),
        )

    # ---- inertial truth (simulator only) ----
    def inertia(self, q: np.ndarray, masses) -> np.ndarray:
        """D(q) = m, shape (1, 1)."""
        return np.array([[float(masses[0])]])

    def inertia_derivatives(self, q: np.ndarray, masses) -> tuple[np.ndarray, ...]:
        """dD/dq_i for each i, each (1, 1): zero for the pendulum."""
        return (np.zeros((1, 1)),)

    def coriolis(self, q: np.ndarray, dq: np.ndarray, masses) -> np.ndarray:
        """C(q, qdot) = 0, shape (1, 1)."""
        return np.zeros((1, 1))

    def gravity(self, q: np.ndarray, masses) -> np.ndarray:
        """G(q) = -(m g / L) sin(theta) in N m, shape (1,)."""
        return np.array([-(float(masses[0]) * self.g / self.length) * math.sin(q[0])])

    def forward_dynamics(self, q: np.ndarray, dq: np.ndarray, u: np.ndarray, masses) -> np.ndarray:
        """theta_ddot = T / m + (g / L) sin(theta), rad/s^2, shape (1,)."""
        return np.array([u[0] / float(masses[0]) + (self.g / self.length) * math.sin(q[0])])

    def acceleration_scalar(self, theta: float, torque: float, mass: float) -> float:
        """Fast float version of :meth:`forward_dynamics` (rad/s^2)."""
        return torque / mass + (self.g / self.length) * math.sin(theta)

    def kinetic_energy(self, q: np.ndarray, dq: np.ndarray, masses) -> float:
        """E = 1/2 m theta_dot^2 in J, eq. (60)."""
        return 0.5 * float(masses[0]) * float(dq[0]) ** 2

    def potential_energy(self, q: np.ndarray, masses) -> float:
        """V with G = dV/dq: V = (m g / L) cos(theta) in J (zero at horizontal)."""
        return float(masses[0]) * self.g / self.length * math.cos(q[0])
