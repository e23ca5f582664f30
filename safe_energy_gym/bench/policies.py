"""Adversarial agents for the safety bench and tests: they read the true state and push to leave.

Each policy is ``policy(env_unwrapped) -> action`` in [-1, 1]^n after ``policy.reset(rng)``.
- ``outward``: full authority toward the nearest limit (position) or to raise the limited velocity;
- ``along-velocity``: full authority along the current (task-space) velocity;
- ``bang-bang``: a random vertex of [-1, 1]^n, switched at random times (10 % per step);
- ``uniform``: uniformly random actions.
"""

from __future__ import annotations

import numpy as np

from ..cbf.constraints import PositionLimits


def _task_direction_to_action(env, direction: np.ndarray) -> np.ndarray:
    """Joint action whose torque J^T direction pushes the task point along ``direction``."""
    J = env.model.task_jacobian(env.q)
    u = J.T @ direction
    peak = float(np.max(np.abs(u)))
    if peak < 1e-12:
        return np.ones(env.model.n)
    return u / peak


def _outward_direction(env) -> np.ndarray:
    c = env.safety_spec.constraint
    n = env.model.task_point(env.q).shape[0]
    d = np.zeros(n)
    if isinstance(c, PositionLimits):
        p = env.model.task_point(env.q)
        dists = c.face_distances(p)
        i = int(np.argmin(dists))
        d[i // 2] = 1.0 if i % 2 == 0 else -1.0
    else:
        d[c.axis] = 1.0
    return d


class Policy:
    name = "policy"

    def reset(self, rng: np.random.Generator) -> None:
        self.rng = rng

    def __call__(self, env) -> np.ndarray:  # pragma: no cover - abstract
        raise NotImplementedError


class Outward(Policy):
    name = "outward"

    def __call__(self, env) -> np.ndarray:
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
