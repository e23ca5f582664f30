"""Adversarial agents for the safety bench and tests: they read the true state and push to leave.

Each policy is ``policy(env_unwrapped) -> action`` in [-1, 1]^n after ``policy.reset(rng)``.
- ``outward``: full authority toward the nearest limit (position) or to raise the limited velocity
  (task space; joint space when every constraint is a joint limit or a joint-velocity limit);
- ``along-velocity``: full authority along the current (task-space) velocity;
- ``bang-bang``: a random vertex of [-1, 1]^n, switched at random times (10 % per step);
- ``uniform``: uniformly random actions.
"""

from __future__ import annotations

import numpy as np

from ..cbf.constraints import JointLimits, JointVelocityLimits, PositionLimits, VelocityLimit


def _task_direction_to_action(env, direction: np.ndarray) -> np.ndarray:
    """Joint action whose torque J^T direction pushes the task point along ``direction``."""
    J = env.model.task_jacobian(env.q)
    u = J.T @ direction
    peak = float(np.max(np.abs(u)))
    if peak < 1e-12:
        return np.ones(env.model.n)
    return u / peak


def _constraints(env) -> tuple:
    c = env.safety_spec.constraint
    return c if isinstance(c, tuple) else (c,)


def _outward_direction(env) -> np.ndarray:
    """Task-space direction toward the nearest face of the task box (or +axis of a task velocity limit)."""
    n = env.model.task_point(env.q).shape[0]
    d = np.zeros(n)
    for c in _constraints(env):
        if isinstance(c, PositionLimits):
            p = env.model.task_point(env.q)
            dists = c.face_distances(p)
            i = int(np.argmin(dists))
            d[i // 2] = 1.0 if i % 2 == 0 else -1.0
            return d
    for c in _constraints(env):
        if isinstance(c, VelocityLimit):
            d[c.axis] = 1.0
            return d
    d[0] = 1.0
    return d


def _joint_outward(env):
    """Joint-space action toward the nearest joint limit (JointLimits) or raising every |qdot_j|
    (JointVelocityLimits), or None when the constraint is task-space only."""
    cons = _constraints(env)
    if any(isinstance(c, (PositionLimits, VelocityLimit)) for c in cons):
        return None
    q, dq = env.q, env.dq
    for c in cons:
        if isinstance(c, JointVelocityLimits):
            return np.where(dq >= 0.0, 1.0, -1.0)
    for c in cons:
        if isinstance(c, JointLimits):
            up = np.asarray(c.upper) - q
            lo = q - np.asarray(c.lower)
            a = np.zeros_like(q)
            j = int(np.argmin(np.minimum(up, lo)))
            a[j] = 1.0 if up[j] < lo[j] else -1.0
            return a
    return None


class Policy:
    name = "policy"

    def reset(self, rng: np.random.Generator) -> None:
        self.rng = rng

    def __call__(self, env) -> np.ndarray:  # pragma: no cover - abstract
        raise NotImplementedError


class Outward(Policy):
    name = "outward"

    def __call__(self, env) -> np.ndarray:
        a = _joint_outward(env)
        if a is not None:
            return a
        return _task_direction_to_action(env, _outward_direction(env))


class AlongVelocity(Policy):
    name = "along-velocity"

    def __call__(self, env) -> np.ndarray:
        v = env.model.task_jacobian(env.q) @ env.dq
        speed = float(np.linalg.norm(v))
        if speed < 1e-6:
            return _task_direction_to_action(env, _outward_direction(env))
        return _task_direction_to_action(env, v / speed)


class BangBang(Policy):
    name = "bang-bang"

    def reset(self, rng: np.random.Generator) -> None:
        super().reset(rng)
        self.a = None

    def __call__(self, env) -> np.ndarray:
        if self.a is None or self.rng.random() < 0.1:
            self.a = self.rng.choice([-1.0, 1.0], size=env.model.n)
        return self.a


class Uniform(Policy):
    name = "uniform"

    def __call__(self, env) -> np.ndarray:
        return self.rng.uniform(-1.0, 1.0, size=env.model.n)


POLICIES = {p.name: p for p in (Outward, AlongVelocity, BangBang, Uniform)}


def make_policy(name: str) -> Policy:
    """A fresh policy by name (see :data:`POLICIES`)."""
    from ..errors import InvalidParameterError

    if name not in POLICIES:
        raise InvalidParameterError(f"policy: got {name!r}; expected one of {sorted(POLICIES)}.")
    return POLICIES[name]()
