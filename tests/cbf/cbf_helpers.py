"""Shared fixtures for tests/cbf: models, limits, samplers and the TRUE barrier derivatives.

The "true" quantities use the simulator's masses; the filters under test never see them.
"""

from __future__ import annotations

import math

import numpy as np

from safe_energy_gym.cbf import PositionLimits, SafetySpec, VelocityLimit, composed_h
from safe_energy_gym.models import Pendulum, TwoLinkArm

PEND = Pendulum()
ARM = TwoLinkArm()
PEND_LIMITS = PositionLimits((-math.pi / 2,), (math.pi / 2,))
ARM_BOX = PositionLimits((-0.4, 0.8), (0.4, 1.6))  # the ArmReach env's box (paper gives no numbers)
PEND_VEL = VelocityLimit(0.65)  # Table II
ARM_VEL = VelocityLimit(0.5, axis=0)  # Table III
MASS_RANGE = (0.1, 10.0)


#: an actuator limit no law of the paper reaches: tests of the paper's math use it (the filters clip to u_max)
UNLIMITED = 1e300


def pend_spec(constraint, u_max: float = 200.0) -> SafetySpec:
    return SafetySpec(PEND, constraint, MASS_RANGE, u_max=(u_max,), nominal_masses=(1.0,))


def arm_spec(constraint, u_max: float = 1000.0) -> SafetySpec:
    return SafetySpec(ARM, constraint, MASS_RANGE, u_max=(u_max, u_max), nominal_masses=(1.0, 1.0))


def log_uniform(rng, lo, hi, size):
    return np.exp(rng.uniform(math.log(lo), math.log(hi), size))


def sample_masses(rng, model, N, lo=0.1, hi=10.0):
    return log_uniform(rng, lo, hi, (N, model.n_masses))


def sample_speeds(rng, N, n, lo=1e-3, hi=20.0, zero_frac=0.02):
    """Velocities with log-uniform magnitude and random direction; a few exact zeros."""
    d = rng.normal(size=(N, n))
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    v = d * log_uniform(rng, lo, hi, (N, 1))
    v[rng.random(N) < zero_frac] = 0.0
    return v


def sample_pendulum_inside(rng, N, limits=PEND_LIMITS):
    """theta strictly inside the limits, concentrated near the boundary half of the time."""
    lo, hi = limits.lower[0], limits.upper[0]
    th = rng.uniform(lo, hi, N)
    near = rng.random(N) < 0.5
    gap = log_uniform(rng, 1e-6, 0.3, N)
    th[near] = np.where(rng.random(near.sum()) < 0.5, hi - gap[near], lo + gap[near])
    return th[:, None]


def sample_arm_inside(rng, N, limits=ARM_BOX, model=ARM):
    """Joint angles (elbow branch q1 in (0, pi)) whose end effector lies strictly inside the box."""
    out = []
    while len(out) < N:
        q = np.column_stack([rng.uniform(0.3, 2.9, 4 * N), rng.uniform(-1.6, 1.6, 4 * N)])
        for qi in q:
            if all(f > 0 for f in limits.axis_values(model.task_point(qi))):
                out.append(qi)
                if len(out) == N:
                    break
    return np.array(out)


def true_position_bdot(model, limits, q, dq, u, masses):
    """(B_p_dot along the true dynamics (20), alpha-side h, magnitude scale) at one state."""
    p, J = model.task_point(q), model.task_jacobian(q)
    h, gq, _ = composed_h(limits, p.tolist(), J.tolist())
    lfh = float(np.dot(gq, dq))
    E = model.kinetic_energy(q, dq, masses)
    G = model.gravity(q, masses)
    s = float(np.dot(dq, np.asarray(u) - G))
    bdot = -lfh / h**2 + s / (1.0 + E) ** 2
    scale = abs(lfh) / h**2 + float(np.abs(dq) @ (np.abs(u) + np.abs(G))) / (1.0 + E) ** 2
    return bdot, h, scale


def position_barrier_true(model, limits, q, dq, masses):
    p, J = model.task_point(q), model.task_jacobian(q)
    h = composed_h(limits, p.tolist(), J.tolist())[0]
    E = model.kinetic_energy(q, dq, masses)
    return 1.0 / h + E / (1.0 + E)


def rk4_step(model, q, dq, u, masses, dt):
    def f(x):
        n = model.n
        return np.concatenate([x[n:], model.forward_dynamics(x[:n], x[n:], u, masses)])

    x = np.concatenate([q, dq]).astype(float)
    k1 = f(x)
    k2 = f(x + 0.5 * dt * k1)
    k3 = f(x + 0.5 * dt * k2)
    k4 = f(x + dt * k3)
    x = x + dt / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4)
    return x[: model.n], x[model.n:]


def schur_true(model, q, masses, axis):
    """D_s = 1 / (J_k D^-1 J_k^T): the Schur complement (32) of the task inertia D_e = J^-T D J^-1."""
    J = model.task_jacobian(q)
    D = model.inertia(q, masses)
    jk = J[axis]
    return 1.0 / float(jk @ np.linalg.solve(D, jk))


def true_velocity_bdot(model, limit, q, dq, u, masses, eps=1e-6):
    """(B_v_dot (34) along the true dynamics, h, scale) for B_v = 2/(D_s h^2), h = v_d - p_dot_k."""
    k = limit.axis
    J = model.task_jacobian(q)
    h = limit.v_max - float(J[k] @ dq)
    qdd = model.forward_dynamics(q, dq, u, masses)
    pdd = float(J[k] @ qdd + model.task_jdot_qdot(q, dq)[k])
    hdot = -pdd
    Ds = schur_true(model, q, masses, k)
    Ds_dot = (schur_true(model, q + eps * dq, masses, k) - schur_true(model, q - eps * dq, masses, k)) / (2 * eps)
    hv = 0.5 * Ds * h * h
    bdot = -(0.5 * Ds_dot * h * h + Ds * h * hdot) / hv**2
    scale = (abs(0.5 * Ds_dot * h * h) + abs(Ds * h * hdot)) / hv**2
    return bdot, h, scale
