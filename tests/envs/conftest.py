"""Shared fixtures for the env tests: tolerances (in one place), ids, and torque-filter test doubles."""

from __future__ import annotations

import os

# Headless: the "human" render mode (also exercised by gymnasium's check_env) opens a dummy window.
os.environ.setdefault("SDL_VIDEODRIVER", "dummy")
os.environ.setdefault("PYGAME_HIDE_SUPPORT_PROMPT", "1")

import math

import numpy as np
import pytest

import safe_energy_gym  # noqa: F401  (registers the ids)
from safe_energy_gym.cbf.constraints import PositionLimits
from safe_energy_gym.envs import ARM_ID, PENDULUM_ID

ENV_IDS = (PENDULUM_ID, ARM_ID)
CONSTRAINTS = ("position", "velocity")

TOLERANCES = {
    # relative energy drift over one 4 s episode, zero torque, g = 0
    "energy_drift_rel": 1e-6,
    # relative total-energy drift over one episode with gravity, zero torque
    "energy_drift_gravity_rel": 1e-6,
    # max |state - reference| (rad, rad/s) after 10 agent steps (200 ticks) of random torques within
    # +-u_agent / 2 vs. DOP853 at rtol = atol = 1e-12 (measured: <= 3e-6 for the arm at 0.3 kg)
    "rk4_vs_reference": 1e-5,
    # h recomputed from the recorded state vs. the env's h_min (absolute)
    "h_recompute_abs": 1e-12,
    # share of unfiltered outward-policy episodes that must violate
    "min_violation_share": 0.9,
}


@pytest.fixture
def tol() -> dict:
    return dict(TOLERANCES)


class RecordingFilter:
    """A torque filter that records what it is handed at each tick and returns ``u_ref`` unchanged
    (or ``override`` if given)."""

    def __init__(self, override=None) -> None:
        self.override = override
        self.calls: list[tuple] = []
        self.resets = 0

    def filter_tick(self, q, dq, u_ref):
        self.calls.append((q, dq, u_ref))
        return tuple(u_ref) if self.override is None else tuple(self.override)

    def reset(self) -> None:
        self.resets += 1


@pytest.fixture
def recording_filter():
    return RecordingFilter


def h_values(env, q, dq) -> list[float]:
    """Independent recomputation of every constraint value at (q, dq) from the declared spec."""
    spec = env.safety_spec
    c = spec.constraint
    q = np.asarray(q, dtype=float)
    dq = np.asarray(dq, dtype=float)
    if isinstance(c, PositionLimits):
        return list(c.axis_values(spec.model.task_point(q)))
    pdot = spec.model.task_jacobian(q) @ dq
    return [c.v_max - float(pdot[c.axis])]


@pytest.fixture
def compute_h():
    return h_values


def outward_action(env) -> np.ndarray:
    """Full-authority action that pushes the robot out of its safe set (ignores safety on purpose)."""
    u = env.unwrapped
    q = u.q
    if u.model.n == 1:
        if u.constraint_name == "velocity":
            return np.array([1.0], dtype=np.float32)
        return np.array([1.0 if q[0] >= 0 else -1.0], dtype=np.float32)
    J = u.model.jacobian(q)
    if u.constraint_name == "velocity":
        d = np.array([1.0, 0.0])  # drive x_e_dot up
    else:
        p = u.model.end_effector(q)
        lo, hi = u.constraint.lower, u.constraint.upper
        faces = [(hi[0] - p[0], (1.0, 0.0)), (p[0] - lo[0], (-1.0, 0.0)),
                 (hi[1] - p[1], (0.0, 1.0)), (p[1] - lo[1], (0.0, -1.0))]
        d = np.array(min(faces)[1])
    tau = J.T @ d
    return np.where(tau >= 0, 1.0, -1.0).astype(np.float32)


@pytest.fixture
def outward():
    return outward_action


def angle_wrap(x: float) -> float:
    return (x + math.pi) % (2 * math.pi) - math.pi
