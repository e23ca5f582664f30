"""``safe_energy_gym/ChainReach-v0``: an n-link planar chain reaching targets, unknown link masses.

Model: :class:`~safe_energy_gym.models.chain.PlanarChain` (relative joint angles, link k's absolute angle
phi_k = q_0 + ... + q_k from +x, gravity -y; point masses at the link ends or uniform rods; armature and
viscous damping known). One unknown mass per link, drawn log-uniformly from ``mass_range`` per episode.

Keyword arguments (besides :class:`~safe_energy_gym.envs.base.RobotEnv`'s): ``n_links`` (3), ``lengths``
(m; default 0.5, 0.4, 0.3, ... shrinking by 0.1 m down to 0.1 m), ``link`` ("rod" | "point"),
``armature`` (kg m^2, default 0.01: rotor inertia; with 0 a 0.1 kg distal link turns by radians within
one 1 ms tick at full torque), ``damping`` (N m s/rad).

Constraint (``safety_spec.constraint``, a tuple):
- joint limits (always): q_0 in [0.2, 2.9] rad, q_k in [-2.6, -0.2] rad for k >= 1 (the chain bends
  one way and is never straight nor folded, so the tip Jacobian keeps full rank);
- ``"position"``: the tip stays in the box x in [-0.3 R, 0.3 R], y in [0.25 R, 0.75 R] (R = reach);
- ``"velocity"``: |qdot_k| <= 3 rad/s for every joint (the tip box is then declared as the
  ``workspace``, as for ArmReach-v0).

Task: reach a target drawn uniformly in the box grown by 0.25 R; reward -|p - p_t| - 1e-3 |a|^2;
``is_success``: |p - p_t| < 0.05 R. Observation (float32, 3n + 4): cos q, sin q, qdot (clipped to +-100),
tip (x, y), target - tip (clipped to +-2R); never the masses. Action in [-1, 1]^n times ``u_agent``
(default 0.4 u_max), actuator limit ``u_max`` (default 400, 200, 80 N m for joints 0, 1, 2: about twice the
gravity torque each joint carries at 10 kg per rod). Initial state: joints uniform inside the
limits shrunk by 0.15 rad with the tip inside the box shrunk by 0.05 R (rejection), qdot with
|qdot| <= 0.2 rad/s. Time model, info keys and the filter hook: :mod:`.base` (as ArmReach-v0).
"""

from __future__ import annotations

import math

import numpy as np
from gymnasium import spaces

from ..cbf.constraints import JointLimits, JointVelocityLimits, PositionLimits
from ..errors import InvalidParameterError
from ..models.chain import PlanarChain
from . import render as R
from .base import RobotEnv, _check_int
from .vector_kernels import chain_params, chain_run, chain_task


def default_u_max(n: int) -> tuple[float, ...]:
    """400, 200, 80, 40, ... N m: each joint about twice the gravity torque of the links it carries at
    10 kg per rod of the default lengths."""
    return tuple(max(400.0 * 0.5 ** k if k < 2 else 80.0 * 0.5 ** (k - 2), 20.0) for k in range(n))


def default_lengths(n: int) -> tuple[float, ...]:
    """0.5, 0.4, 0.3, ... m (at least 0.1 m each)."""
    return tuple(max(0.5 - 0.1 * k, 0.1) for k in range(n))


class ChainReachEnv(RobotEnv):
    """n-link planar chain reaching targets with per-episode unknown link masses (module docstring)."""

    JOINT_LO_FIRST, JOINT_HI_FIRST = 0.2, 2.9
    JOINT_LO, JOINT_HI = -2.6, -0.2
    VELOCITY_LIMIT = 3.0
    INIT_JOINT_MARGIN = 0.15
    INIT_BOX_MARGIN = 0.05
    INIT_SPEED = 0.2
    TARGET_MARGIN = 0.25
    ACTION_COST = 1e-3
    SUCCESS_RADIUS = 0.05

    def __init__(self, *, n_links: int = 3, lengths=None, link: str = "rod", armature=0.01, damping=0.0,
                 **kwargs) -> None:
        n = _check_int(n_links, "n_links", 1)
        self._chain_args = (default_lengths(n) if lengths is None else lengths, link, armature, damping)
        probe = PlanarChain(*self._chain_args[:1], link=link, armature=armature, damping=damping)
        if probe.n != n:
            raise InvalidParameterError(
                f"ChainReach: got n_links={n_links} and {probe.n} lengths {probe.lengths}; expected one length per link."
            )
        self.DEFAULT_U_MAX = default_u_max(n)
        self.DEFAULT_U_AGENT = tuple(0.4 * v for v in self.DEFAULT_U_MAX)
        self.NOMINAL_MASSES = (1.0,) * n
        super().__init__(**kwargs)

    # ------------------------------------------------------------------ model and constraint
    def _make_model(self, gravity: float) -> PlanarChain:
        lengths, link, armature, damping = self._chain_args
        return PlanarChain(lengths, link=link, armature=armature, damping=damping, g=gravity)

    def _box(self, grow: float = 0.0):
        Rr = self.model.reach
        return (-0.3 * Rr - grow, 0.25 * Rr - grow), (0.3 * Rr + grow, 0.75 * Rr + grow)

    def _joint_limits(self, shrink: float = 0.0):
        n = self.model.n
        lo = [self.JOINT_LO_FIRST + shrink] + [self.JOINT_LO + shrink] * (n - 1)
        hi = [self.JOINT_HI_FIRST - shrink] + [self.JOINT_HI - shrink] * (n - 1)
        return lo, hi

    def _make_workspace(self):
        """The tip box, declared as ``SafetySpec.workspace`` in velocity mode too (as ArmReach-v0): the
        sampled-data filter keeps the tip in it, where gravity and reach keep every limit brakeable."""
        blo, bhi = self._box()
        return PositionLimits(blo, bhi)

    def _make_constraint(self, constraint: str):
        lo, hi = self._joint_limits()
        self._jl = JointLimits(lo, hi)
        self._pos = constraint == "position"
        if self._pos:
            blo, bhi = self._box()
            self._tipbox = PositionLimits(blo, bhi)
            return (self._jl, self._tipbox)
        self._tipbox = None
        self._vlim = JointVelocityLimits(self.VELOCITY_LIMIT)
        return (self._jl, self._vlim)

    def _make_observation_space(self) -> spaces.Box:
        n = self.model.n
        v, r = self.VELOCITY_OBS_LIMIT, self.model.reach
        high = np.array([1.0] * (2 * n) + [v] * n + [r, r, 2 * r, 2 * r], dtype=np.float32)
        return spaces.Box(-high, high, dtype=np.float32)

    # ------------------------------------------------------------------ episode setup
    def _sample_target(self):
        lo, hi = self._box(self.TARGET_MARGIN * self.model.reach)
        return (float(self.np_random.uniform(lo[0], hi[0])), float(self.np_random.uniform(lo[1], hi[1])))

    def _check_target(self, value):
        try:
            arr = np.asarray(value, dtype=np.float64)
        except (TypeError, ValueError) as exc:
            raise InvalidParameterError(f"options['target']: got {value!r}; expected a tip target (x, y) in m.") from exc
        if arr.shape != (2,) or not np.all(np.isfinite(arr)):
            raise InvalidParameterError(f"options['target']: got {value!r}; expected a finite pair (x, y) in m.")
        return (float(arr[0]), float(arr[1]))

    def _sample_state(self):
        rng = self.np_random
        lo, hi = self._joint_limits(self.INIT_JOINT_MARGIN)
        blo, bhi = self._box(-self.INIT_BOX_MARGIN * self.model.reach)
        q = None
        for _ in range(10000):
            cand = rng.uniform(lo, hi)
            p = self.model.task_point(cand)
            if blo[0] < p[0] < bhi[0] and blo[1] < p[1] < bhi[1]:
                q = cand
                break
        if q is None:  # pragma: no cover - the default geometry always has such states
            raise InvalidParameterError("ChainReach: no initial state found with the tip inside the box; check lengths.")
        d = rng.normal(size=self.model.n)
        dq = d / max(np.linalg.norm(d), 1e-12) * rng.uniform(0.0, self.INIT_SPEED)
        return [float(v) for v in q], [float(v) for v in dq]

    def _info_mass(self) -> np.ndarray:
        return np.array(self._masses, dtype=np.float64)

    # ------------------------------------------------------------------ constraint values
    def _compute_h(self, q, dq) -> float:
        h = math.inf
        for x, lo, hi in zip(q, self._jl.lower, self._jl.upper, strict=True):
            h = min(h, (hi - x) * (x - lo))
        if self._pos:
            p = self.model.task_point(q)
            for x, lo, hi in zip(p, self._tipbox.lower, self._tipbox.upper, strict=True):
                h = min(h, (hi - x) * (x - lo))
        else:
            vm = self.VELOCITY_LIMIT
            for w in dq:
                h = min(h, vm - abs(w))
        return h

    # ------------------------------------------------------------------ the physics (compiled, .vector_kernels)
    def _physics_params(self) -> np.ndarray:
        """The parameter array ``p`` of :func:`~.vector_kernels.chain_run` (layout there)."""
        blo, bhi = self._box()
        return chain_params(self.model, self.tick_dt, self.physics_substeps, self._pos, self.VELOCITY_LIMIT,
                            blo, bhi, self.u_max, self._jl.lower, self._jl.upper)

    def _advance(self, u_ref):
        n = self._n
        q = np.array(self._qs)
        w = np.array(self._dqs)
        masses = np.array(self._masses)
        p = self._p
        filt = self._filter_tick
        h_min = h = self._h_last
        u = np.empty(n)
        if filt is None:
            sat, viol, hm, h = chain_run(q, w, masses, np.array(u_ref, dtype=float), p, self.ticks_per_step, u)
            h_min = min(h_min, hm)
        else:
            sat = viol = 0
            for _ in range(self.ticks_per_step):
                ref = np.array(self._filter_torque(filt(q.tolist(), w.tolist(), u_ref)))
                s, v, hm, h = chain_run(q, w, masses, ref, p, 1, u)
                sat += s
                viol += v
                h_min = min(h_min, hm)
                if not (np.all(np.isfinite(q)) and np.all(np.isfinite(w))):
                    break
        self._qs = q.tolist()
        self._dqs = w.tolist()
        self._h_last = h
        return h_min, viol, sat, tuple(u.tolist())

    # ------------------------------------------------------------------ observation, reward
    def _task_params(self) -> np.ndarray:
        head = [self.VELOCITY_OBS_LIMIT, 2.0 * self.model.reach, self.ACTION_COST,
                self.SUCCESS_RADIUS * self.model.reach, 0.0]
        return np.array(head + list(self.model.lengths))

    def _task(self, action):
        obs = np.empty(3 * self._n + 4, dtype=np.float32)
        xt, yt = self._target
        reward, success = chain_task(np.array(self._qs), np.array(self._dqs), xt, yt, np.array(action, dtype=float),
                                     self._tp, obs)
        return obs, reward, success

    # ------------------------------------------------------------------ rendering
    def _extent(self):
        r = 1.1 * self.model.reach
        return (-r, r, -r, r)

    def _make_background(self) -> R.Canvas:
        cv = R.Canvas(self.RENDER_SIZE, self._extent())
        cv.ring(0.0, 0.0, self.model.reach * cv.scale, 1.0, R.LIGHT_GREY)
        (xlo, ylo), (xhi, yhi) = self._box()
        if self._pos:
            cv.rect(xlo, ylo, xhi, yhi, R.SAFE_FILL)
            cv.rect_outline(xlo, ylo, xhi, yhi, 3, R.SAFE_EDGE)
        return cv

    def _draw(self, cv: R.Canvas) -> None:
        pts = self.model.joint_positions(self._qs)
        xt, yt = self._target
        cv.ring(xt, yt, 8, 2, R.TARGET)
        for (x0, y0), (x1, y1) in zip(pts[:-1], pts[1:], strict=True):
            cv.segment(float(x0), float(y0), float(x1), float(y1), 6, R.BLACK)
            cv.disc(float(x0), float(y0), 6, R.GREY)
        color = R.ROBOT_VIOLATING if self._h_last <= 0.0 else R.ROBOT
        cv.disc(float(pts[-1][0]), float(pts[-1][1]), 9, color)


__all__ = ["ChainReachEnv", "default_lengths"]
