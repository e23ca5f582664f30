"""``safe_energy_gym/Pendulum-v0``: the paper's pendulum (59) with an unknown mass, driven to a target angle.

Dynamics (59), theta from upright: m theta_ddot - (m g / L) sin(theta) = T, with D = m (L = 1 m).

Constraint (``safety_spec.constraint``):
- ``"position"``: ``PositionLimits((-pi/2,), (pi/2,))`` on theta, i.e. h = (pi/2)^2 - theta^2 > 0 (stay
  above the horizontal, Section VI-A);
- ``"velocity"``: ``VelocityLimit(0.65, axis=0)``: h = v_d - theta_dot > 0 with v_d = 0.65 rad/s (Table II).
  Only the velocity is limited then; the pendulum may fall.

Task: a target angle theta* ~ U(-2, 2) rad per episode (about 21 % of them lie beyond the +-pi/2 limit, so
an agent that ignores the limit leaves the safe set). Reward per step (on the state after the step)

    r = -wrap(theta - theta*)^2 - 1e-3 theta_dot^2 - 1e-3 |a|^2,   wrap(x) in [-pi, pi),

so r lies in [-pi^2 - 1e-3 (theta_dot^2 + 1), 0]. ``is_success``: |wrap(theta - theta*)| < 0.1 rad and
|theta_dot| < 0.5 rad/s.

Observation (float32, shape (6,)), never the mass:
``[cos theta, sin theta, theta_dot, cos theta*, sin theta*, wrap(theta - theta*)]``; theta_dot is clipped to
+-``VELOCITY_OBS_LIMIT`` (100 rad/s) in the observation only.

Action: shape (1,), in [-1, 1], times ``u_agent`` = 120 N m; the actuator limit ``u_max`` = 200 N m.
Initial state: theta0 ~ U(-1, 1) rad, theta_dot0 ~ U(-0.3, 0.3) rad/s (strictly inside both limits).
"""

from __future__ import annotations

import math

import numpy as np
from gymnasium import spaces

from ..cbf.constraints import PositionLimits, VelocityLimit
from ..errors import InvalidParameterError
from ..models.pendulum import Pendulum
from . import render as R
from .base import RobotEnv
from .vector_kernels import pendulum_run, pendulum_task

_TWO_PI = 2.0 * math.pi


def wrap_angle(x: float) -> float:
    """x wrapped into [-pi, pi) (rad)."""
    return (x + math.pi) % _TWO_PI - math.pi


class PendulumEnv(RobotEnv):
    """The pendulum of eq. (59) with a per-episode unknown mass (see the module docstring).

    Extra keyword arguments over :class:`RobotEnv`: none (``u_agent`` defaults to 120 N m, ``u_max`` to
    200 N m).
    """

    DEFAULT_U_AGENT = (120.0,)
    DEFAULT_U_MAX = (200.0,)
    NOMINAL_MASSES = (1.0,)
    #: |theta| <= pi/2 (rad).
    THETA_LIMIT = math.pi / 2
    #: v_d of Table II (rad/s).
    VELOCITY_LIMIT = 0.65
    TARGET_RANGE = (-2.0, 2.0)
    INIT_THETA = 1.0
    INIT_THETA_DOT = 0.3
    VELOCITY_COST = 1e-3
    ACTION_COST = 1e-3

    def _make_model(self, gravity: float) -> Pendulum:
        return Pendulum(length=1.0, g=gravity)

    def _make_constraint(self, constraint: str):
        if constraint == "position":
            c = PositionLimits((-self.THETA_LIMIT,), (self.THETA_LIMIT,))
            self._pos = True
            self._lo, self._hi = c.lower[0], c.upper[0]
            self._vmax = math.inf
        else:
            c = VelocityLimit(self.VELOCITY_LIMIT, axis=0)
            self._pos = False
            self._lo, self._hi = -math.inf, math.inf
            self._vmax = float(c.v_max)
        return c

    def _make_observation_space(self) -> spaces.Box:
        v = self.VELOCITY_OBS_LIMIT
        high = np.array([1.0, 1.0, v, 1.0, 1.0, math.pi], dtype=np.float32)
        return spaces.Box(-high, high, dtype=np.float32)

    # ---- episode setup
    def _sample_target(self) -> float:
        return float(self.np_random.uniform(*self.TARGET_RANGE))

    def _check_target(self, value) -> float:
        try:
            t = float(np.asarray(value, dtype=np.float64).reshape(()))
        except (TypeError, ValueError, OverflowError) as exc:
            raise InvalidParameterError(
                f"options['target']: got {value!r}; expected a target angle theta* in rad (a finite float)."
            ) from exc
        if not math.isfinite(t):
            raise InvalidParameterError(f"options['target']: got {value!r}; expected a finite angle in rad.")
        return t

    def _sample_state(self):
        th = float(self.np_random.uniform(-self.INIT_THETA, self.INIT_THETA))
        w = float(self.np_random.uniform(-self.INIT_THETA_DOT, self.INIT_THETA_DOT))
        return [th], [w]

    def _info_mass(self) -> float:
        return float(self._masses[0])

    # ---- constraint
    def _compute_h(self, q, dq) -> float:
        if self._pos:
            th = float(q[0])
            return (self._hi - th) * (th - self._lo)
        return self._vmax - float(dq[0])

    # ---- the physics (compiled, shared with the vector env: .vector_kernels)
    def _physics_params(self) -> np.ndarray:
        """The parameter array ``p`` of :func:`~.vector_kernels.pendulum_run` (layout there)."""
        return np.array([self.model.g / self.model.length, self.tick_dt, float(self.physics_substeps),
                         1.0 if self._pos else 0.0, self._lo, self._hi, self._vmax, self.u_max[0]])

    def _advance(self, u_ref):
        th = self._qs[0]
        w = self._dqs[0]
        m = self._masses[0]
        p = self._p
        n_ticks = self.ticks_per_step
        filt = self._filter_tick
        h_min = self._h_last
        # A filter may certify the held reference for the whole step at once (free_ticks); it then
        # accounts those ticks itself and the loop skips calling it.
        free = n_ticks if filt is None else 0
        if filt is not None and self._filter_free is not None:
            free = self._filter_free([th], [w], u_ref, n_ticks)
        sat = viol = 0
        u = u_ref[0]
        h = h_min
        if free:
            th, w, u, sat, viol, hm, h = pendulum_run(th, w, u_ref[0], m, p, free)
            h_min = min(h_min, hm)
        for _ in range(n_ticks - free):
            (u,) = self._filter_torque(filt([th], [w], u_ref))
            th, w, u, s, v, hm, h = pendulum_run(th, w, u, m, p, 1)
            sat += s
            viol += v
            if hm < h_min:  # noqa: PLR1730 (hot loop: a compare is cheaper than min())
                h_min = hm
            if not (math.isfinite(th) and math.isfinite(w)):
                break
        self._qs = [th]
        self._dqs = [w]
        self._h_last = h
        return h_min, viol, sat, (u,)

    # ---- observation, reward (compiled, shared with the vector env: .vector_kernels)
    def _task_params(self) -> np.ndarray:
        return np.array([self.VELOCITY_OBS_LIMIT, self.VELOCITY_COST, self.ACTION_COST])

    def _task(self, action):
        obs = np.empty(6, dtype=np.float32)
        reward, success = pendulum_task(self._qs[0], self._dqs[0], self._target, action[0], self._tp, obs)
        return obs, reward, success

    # ---- rendering
    _EXTENT = (-1.35, 1.35, -1.35, 1.35)

    def _make_background(self) -> R.Canvas:
        cv = R.Canvas(self.RENDER_SIZE, self._EXTENT)
        if self._pos:
            # the safe wedge |theta| <= pi/2 and the limit line through the pivot
            cv.wedge(0.0, 0.0, 1.25 * cv.scale, self._lo, self._hi, R.SAFE_FILL)
            for ang in (self._lo, self._hi):
                cv.segment(0.0, 0.0, 1.3 * math.sin(ang), 1.3 * math.cos(ang), 3, R.LIMIT)
        cv.ring(0.0, 0.0, 1.0 * cv.scale, 1.0, R.LIGHT_GREY)
        return cv

    def _draw(self, cv: R.Canvas) -> None:
        th, t = self._qs[0], self._target
        L = self.model.length
        tx, ty = L * math.sin(t), L * math.cos(t)
        cv.segment(0.0, 0.0, tx, ty, 1.5, R.TARGET)
        cv.ring(tx, ty, 9, 3, R.TARGET)
        bx, by = L * math.sin(th), L * math.cos(th)
        color = R.ROBOT_VIOLATING if self._h_last <= 0.0 else R.ROBOT
        cv.segment(0.0, 0.0, bx, by, 7, R.BLACK)
        cv.disc(bx, by, 14, color)
        cv.disc(0.0, 0.0, 6, R.GREY)
        if not self._pos:
            cv.hbar(self._dqs[0], self._vmax, 0.35 * cv.size / 2.0, cv.size - 20)
