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
from .kernels import (
    KIND_PENDULUM,
    CompiledTerms,
    ModelKernels,
    enclosure_views,
    term_views,
)

# ---- compiled terms (P = (L, g), :mod:`.kernels` for the layouts) ----


@njit
def _fill_inertia(P, q, buf, oD0, oDs):
    """D0 = 0, A_1 = [[1]]: D = m of (59) (flat buffer at offsets, :func:`.kernels.term_offsets`)."""
    buf[oD0] = 0.0
    buf[oDs] = 1.0


@njit
def _fill_bias(P, q, dq, buf, ob0, obs):
    """b0 = 0, b_1 = -(g/L) sin(theta) of (59), N m per kg."""
    buf[ob0] = 0.0
    buf[obs] = -(P[1] / P[0]) * math.sin(q[0])


@njit
def _fill_task(P, q, dq, buf, op, oJ, ojd):
    """p = theta (rad), J = [[1]], J_dot qdot = 0."""
    buf[op] = q[0]
    buf[oJ] = 1.0
    buf[ojd] = 0.0


@njit
def pendulum_tick_terms_into(P, q, dq, out):
    """The seven terms at (q, dq) into the flat buffer ``out`` (:func:`.kernels.term_size` (1, 1, 1) = 7)."""
    _fill_inertia(P, q, out, 0, 1)
    _fill_bias(P, q, dq, out, 2, 3)
    _fill_task(P, q, dq, out, 4, 5, 6)


@njit
def pendulum_tick_terms(P, q, dq):
    """(D0, Ds, b0, bs, p, J, jd) at (q, dq) (:mod:`.kernels`)."""
    out = np.empty(7)
    pendulum_tick_terms_into(P, q, dq, out)
    return term_views(out, 1, 1, 1)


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
def pendulum_enclose_into(P, q_lo, q_hi, dq_lo, dq_hi, lo, hi):
    """Enclosures over the state box into the flat buffers lo, hi (:mod:`.kernels`): b_1 = -(g/L) sin(theta)
    by interval evaluation, p = theta the box itself, the other terms constant."""
    pendulum_tick_terms_into(P, q_lo, dq_lo, lo)
    pendulum_tick_terms_into(P, q_hi, dq_hi, hi)  # D0, Ds, b0, p (theta), J, jd are exact
    sl, sh = iv_sin(q_lo[0], q_hi[0])
    lo[3], hi[3] = iv_mul_f(sl, sh, -(P[1] / P[0]))  # bs[0, 0]


@njit
def pendulum_enclose(P, q_lo, q_hi, dq_lo, dq_hi):
    """The 14 enclosure arrays (:mod:`.kernels`)."""
    lo, hi = np.empty(7), np.empty(7)
    pendulum_enclose_into(P, q_lo, q_hi, dq_lo, dq_hi, lo, hi)
    return enclosure_views(lo, hi, 1, 1, 1)


PENDULUM_KERNELS = ModelKernels(pendulum_tick_terms, pendulum_tick_terms_into, pendulum_potential, pendulum_energies,
                                pendulum_enclose, pendulum_enclose_into)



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
    kernel_task_dim = 1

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
