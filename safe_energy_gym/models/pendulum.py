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
from ..cbf._jit import njit
from .interval import iv_mul_f, iv_sin
from .kernels import KIND_PENDULUM, CompiledTerms, ModelKernels

# ---- compiled terms (P = (L, g), :mod:`.kernels` for the layouts) ----


@njit
def _fill_bias(P, q, dq, b0, bs):
    """b0 = 0, b_1 = -(g/L) sin(theta) of (59), N m per kg."""
    b0[0] = 0.0
    bs[0, 0] = -(P[1] / P[0]) * math.sin(q[0])


@njit
def pendulum_inertia(P, q):
    """(D0 (1, 1), Ds (1, 1, 1)) = (0, [[1]]): D = m of (59)."""
    return np.zeros((1, 1)), np.ones((1, 1, 1))


@njit
def pendulum_bias(P, q, dq):
    """(b0 (1,), bs (1, 1))."""
    b0, bs = np.empty(1), np.empty((1, 1))
    _fill_bias(P, q, dq, b0, bs)
    return b0, bs


@njit
def pendulum_task(P, q, dq):
    """(p (1,), J (1, 1), jd (1,)) = (theta, [[1]], 0)."""
    p = np.empty(1)
    p[0] = q[0]
    return p, np.ones((1, 1)), np.zeros(1)


@njit
def pendulum_tick_terms(P, q, dq):
    """(D0, Ds, b0, bs, p, J, jd) at (q, dq) (:mod:`.kernels`)."""
    D0, Ds = pendulum_inertia(P, q)
    b0, bs = pendulum_bias(P, q, dq)
    p, J, jd = pendulum_task(P, q, dq)
    return D0, Ds, b0, bs, p, J, jd


@njit
def pendulum_potential(P, q):
    """(V0, Vs (1,)) = (0, [(g/L) cos(theta)]), J per kg (G = dV/dq)."""
    Vs = np.empty(1)
    Vs[0] = P[1] / P[0] * math.cos(q[0])
    return 0.0, Vs


@njit
def pendulum_energies(P, q, dq):
    """(e0, es (1,)) = (0, [theta_dot^2 / 2 + (g/L) cos(theta)]), J per kg (eq. (60) plus V)."""
    V0, es = pendulum_potential(P, q)
    es[0] += 0.5 * dq[0] * dq[0]
    return V0, es


@njit
def pendulum_enclose(P, q_lo, q_hi, dq_lo, dq_hi):
    """Enclosures over the state box (:mod:`.kernels`): b_1 = -(g/L) sin(theta) by interval evaluation."""
    sl, sh = iv_sin(q_lo[0], q_hi[0])
    bl, bh = iv_mul_f(sl, sh, -(P[1] / P[0]))
    bs_lo, bs_hi = np.empty((1, 1)), np.empty((1, 1))
    bs_lo[0, 0], bs_hi[0, 0] = bl, bh
    p_lo, p_hi = np.empty(1), np.empty(1)
    p_lo[0], p_hi[0] = q_lo[0], q_hi[0]
    return (np.zeros((1, 1)), np.zeros((1, 1)), np.ones((1, 1, 1)), np.ones((1, 1, 1)), np.zeros(1), np.zeros(1),
            bs_lo, bs_hi, p_lo, p_hi, np.ones((1, 1)), np.ones((1, 1)), np.zeros(1), np.zeros(1))


PENDULUM_KERNELS = ModelKernels(pendulum_tick_terms, pendulum_inertia, pendulum_bias, pendulum_task,
                                pendulum_potential, pendulum_energies, pendulum_enclose)


@dataclass(frozen=True)
class Pendulum(CompiledTerms):
    """Pendulum of eq. (59). ``length`` in m, ``g`` in m/s^2. State q = (theta,) rad, qdot rad/s."""

    length: float = 1.0
    g: float = 9.81

    n = 1  # degrees of freedom
    n_masses = 1  # one point mass at the bob
    n_params = 1  # robot-model protocol (:mod:`.protocol`): one unknown scale, the mass
    psd_basis = True
    kernels = PENDULUM_KERNELS  # compiled terms (:mod:`.kernels`); kernel_params = (L, g)
    kernel_kind = KIND_PENDULUM

    def __post_init__(self) -> None:
        check_positive(self.length, "Pendulum.length")
        check_nonnegative(self.g, "Pendulum.g")  # g = 0 allowed (energy tests)
        object.__setattr__(self, "kernel_params", np.array([float(self.length), float(self.g)]))

    # ---- kinematics (filter's view) ----
    def bob_position(self, q: np.ndarray) -> np.ndarray:
        """Bob position (x, y) in m, y up, shape (2,)."""
        return np.array([self.length * math.sin(q[0]), self.length * math.cos(q[0])])

    # The protocol (:mod:`.protocol`) comes from :class:`.kernels.CompiledTerms` over the kernels above:
    # p = theta (rad), J = [[1]], J_dot qdot = 0; D = D0 + m A_1 with D0 = 0, A_1 = [[1]];
    # C qdot + G = b0 + m b_1 with b0 = 0, b_1 = -(g/L) sin(theta); (V0, [V_1]) = (0, [(g/L) cos(theta)]).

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
