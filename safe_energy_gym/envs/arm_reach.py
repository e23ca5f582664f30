"""``safe_energy_gym/ArmReach-v0``: the paper's 2-link arm (Section VI-B) reaching targets, unknown masses.

Kinematics (66): x_e = l sin q2 + l sin(q1 - q2), y_e = l cos q2 - l cos(q1 - q2), l = 1 m; q2 is link 1's
angle from the vertical, q1 the interior elbow angle (see :mod:`safe_energy_gym.models.arm` for the
point-mass dynamics). |p|^2 = 2 l^2 (1 - cos q1), so J is singular at |p| = 0 and |p| = 2 l.

Constraint (``safety_spec.constraint``):
- ``"position"``: the end effector stays in a square box of side r = 0.8 m centred at (x_c, y_c) = (0, 1.2),
  eq. (67): ``PositionLimits((-0.4, 0.8), (0.4, 1.6))``. The paper gives no numbers; inside this box
  0.8 m <= |p| <= 1.65 m, away from both singularities.
- ``"velocity"``: ``VelocityLimit(0.5, axis=0)``: h = v_d - x_e_dot > 0, eq. (72), v_d = 0.5 m/s
  (Table III).

Task: reach a target (x_t, y_t) drawn uniformly in the box enlarged by 0.3 m on each side,
[-0.7, 0.7] x [0.5, 1.9] (about 67 % of it lies outside the box; a corner sliver beyond |p| = 2 m is
unreachable). Reward per step: r = -|p - p_t| - 1e-3 |a|^2 (m). ``is_success``: |p - p_t| < 0.05 m.

Observation (float32, shape (10,)), never the masses:
``[cos q1, sin q1, cos q2, sin q2, q1_dot, q2_dot, x_e, y_e, x_t - x_e, y_t - y_e]``; joint velocities are
clipped to +-``VELOCITY_OBS_LIMIT`` (100 rad/s) and target offsets to +-``OFFSET_OBS_LIMIT`` (4 m) in the
observation only.

Action: shape (2,), in [-1, 1], times ``u_agent`` = (400, 400) N m; actuator limit ``u_max`` = (1000, 1000).
Initial state: end effector uniform in the box shrunk by 0.1 m on each side, elbow branch q1 in (0, pi)
via :func:`ik`, and qdot = J^-1 v with |v| <= 0.2 m/s (so x_e_dot <= v_d - 0.2 as well).
"""

from __future__ import annotations

import math

import numpy as np
from gymnasium import spaces

from ..cbf.constraints import PositionLimits, VelocityLimit
from ..errors import InvalidInputError, InvalidParameterError
from ..models.arm import TwoLinkArm
from . import render as R
from .base import RobotEnv
from .vector_kernels import arm_acc, arm_run, arm_task


def ik(p, length: float = 1.0) -> tuple[float, float]:
    """Inverse kinematics of (66) on the elbow branch q1 in (0, pi).

    p: (x_e, y_e) in m with 0 < |p| < 2 length. Returns (q1, q2) in rad with fk(q) = p, where q2 is
    link 1's angle from the vertical and q1 the interior elbow angle.
    """
    x, y = float(p[0]), float(p[1])
    r = math.hypot(x, y)
    if not (math.isfinite(r) and 0.0 < r < 2.0 * length):
        raise InvalidInputError(
            f"ik: got p=({x}, {y}) with |p|={r}; expected 0 < |p| < 2 l = {2.0 * length} m (reachable, not singular)."
        )
    c1 = 1.0 - r * r / (2.0 * length * length)
    q1 = math.acos(max(-1.0, min(1.0, c1)))
    beta = math.acos(max(-1.0, min(1.0, r / (2.0 * length))))  # angle between link 1 and p (isosceles)
    q2 = math.atan2(x, y) - beta
    return q1, q2


#: qddot of the arm (plain floats in, compiled): the simulator's truth, kept under its old name.
_arm_acc = arm_acc


class ArmReachEnv(RobotEnv):
    """The 2-link arm of Section VI-B reaching targets, with per-episode unknown link masses.

    Extra keyword arguments over :class:`RobotEnv`: none (``u_agent`` defaults to (400, 400) N m, ``u_max``
    to (1000, 1000) N m).
    """

    DEFAULT_U_AGENT = (400.0, 400.0)
    DEFAULT_U_MAX = (1000.0, 1000.0)
    NOMINAL_MASSES = (1.0, 1.0)
    #: Box of (67): side r = 0.8 m, centre (x_c, y_c) = (0, 1.2) m, as exact corners (m).
    BOX_LOWER = (-0.4, 0.8)
    BOX_UPPER = (0.4, 1.6)
    #: v_d of Table III (m/s), on x_e_dot (72).
    VELOCITY_LIMIT = 0.5
    INIT_MARGIN = 0.1
    INIT_SPEED = 0.2
    TARGET_MARGIN = 0.3
    ACTION_COST = 1e-3
    OFFSET_OBS_LIMIT = 4.0
    SUCCESS_RADIUS = 0.05

    def _make_model(self, gravity: float) -> TwoLinkArm:
        return TwoLinkArm(length=1.0, g=gravity)

    def _box(self, grow: float = 0.0):
        """The box grown by ``grow`` m on each side (shrunk if negative): ((x_lo, y_lo), (x_hi, y_hi))."""
        (xl, yl), (xh, yh) = self.BOX_LOWER, self.BOX_UPPER
        return (xl - grow, yl - grow), (xh + grow, yh + grow)

    def _make_workspace(self):
        """The box, also declared in velocity mode: the sampled-data filter keeps the end effector in it
        (away from the singularities, where x_e_dot is controllable by bounded torques)."""
        lo, hi = self._box()
        return PositionLimits(lo, hi)

    def _make_constraint(self, constraint: str):
        lo, hi = self._box()
        self._box_lo, self._box_hi = lo, hi
        if constraint == "position":
            self._pos = True
            self._vmax, self._vaxis = math.inf, 0
            return PositionLimits(lo, hi)
        c = VelocityLimit(self.VELOCITY_LIMIT, axis=0)
        self._pos = False
        self._vmax, self._vaxis = float(c.v_max), int(c.axis)
        return c

    def _make_observation_space(self) -> spaces.Box:
        v, p, d = self.VELOCITY_OBS_LIMIT, 2.0 * self.model.length, self.OFFSET_OBS_LIMIT
        high = np.array([1, 1, 1, 1, v, v, p, p, d, d], dtype=np.float32)
        return spaces.Box(-high, high, dtype=np.float32)

    # ---- episode setup
    def _sample_target(self) -> tuple[float, float]:
        lo, hi = self._box(self.TARGET_MARGIN)
        return (float(self.np_random.uniform(lo[0], hi[0])), float(self.np_random.uniform(lo[1], hi[1])))

    def _check_target(self, value) -> tuple[float, float]:
        try:
            arr = np.asarray(value, dtype=np.float64)
        except (TypeError, ValueError, OverflowError) as exc:
            raise InvalidParameterError(
                f"options['target']: got {value!r}; expected an end-effector target (x_t, y_t) in m."
            ) from exc
        if arr.shape != (2,) or not np.all(np.isfinite(arr)):
            raise InvalidParameterError(
                f"options['target']: got {value!r}; expected a finite pair (x_t, y_t) in m, e.g. (0.0, 1.2)."
            )
        return (float(arr[0]), float(arr[1]))

    def _sample_state(self):
        lo, hi = self._box(-self.INIT_MARGIN)
        rng = self.np_random
        p = (float(rng.uniform(lo[0], hi[0])), float(rng.uniform(lo[1], hi[1])))
        speed = float(rng.uniform(0.0, self.INIT_SPEED))
        ang = float(rng.uniform(-math.pi, math.pi))
        vx, vy = speed * math.cos(ang), speed * math.sin(ang)
        if self._vaxis == 0:
            vx = min(vx, self._vmax - self.INIT_SPEED)
        else:
            vy = min(vy, self._vmax - self.INIT_SPEED)
        q1, q2 = ik(p, self.model.length)
        J = self.model.jacobian(np.array([q1, q2]))
        dq = np.linalg.solve(J, np.array([vx, vy]))
        return [q1, q2], [float(dq[0]), float(dq[1])]

    def _info_mass(self) -> np.ndarray:
        return np.array(self._masses, dtype=np.float64)

    # ---- constraint
    def _compute_h(self, q, dq) -> float:
        q1, q2, w1, w2 = float(q[0]), float(q[1]), float(dq[0]), float(dq[1])
        lv = self.model.length
        a = q1 - q2
        if self._pos:
            x = lv * (math.sin(q2) + math.sin(a))
            y = lv * (math.cos(q2) - math.cos(a))
            (xlo, ylo), (xhi, yhi) = self._box_lo, self._box_hi
            return min((xhi - x) * (x - xlo), (yhi - y) * (y - ylo))
        if self._vaxis == 0:
            v = lv * math.cos(a) * w1 + lv * (math.cos(q2) - math.cos(a)) * w2
        else:
            v = lv * math.sin(a) * w1 - lv * (math.sin(q2) + math.sin(a)) * w2
        return self._vmax - v

    # ---- the physics (compiled, shared with the vector env: .vector_kernels)
    def _physics_params(self) -> np.ndarray:
        """The parameter array ``p`` of :func:`~.vector_kernels.arm_run` (layout there)."""
        (xlo, ylo), (xhi, yhi) = self._box_lo, self._box_hi
        return np.array([self.model.length, self.model.g, self.tick_dt, float(self.physics_substeps),
                         1.0 if self._pos else 0.0, xlo, ylo, xhi, yhi, self._vmax, float(self._vaxis),
                         self.u_max[0], self.u_max[1]])

    def _advance(self, u_ref):
        q1, q2 = self._qs
        w1, w2 = self._dqs
        m1, m2 = self._masses
        p = self._p
        filt = self._filter_tick
        h_min = h = self._h_last
        n_ticks = self.ticks_per_step
        u1, u2 = u_ref
        if filt is None:
            q1, q2, w1, w2, u1, u2, sat, viol, hm, h = arm_run(q1, q2, w1, w2, u1, u2, m1, m2, p, n_ticks)
            h_min = min(h_min, hm)
        else:
            sat = viol = 0
            for _ in range(n_ticks):
                u1, u2 = self._filter_torque(filt([q1, q2], [w1, w2], u_ref))
                q1, q2, w1, w2, u1, u2, s, v, hm, h = arm_run(q1, q2, w1, w2, u1, u2, m1, m2, p, 1)
                sat += s
                viol += v
                if hm < h_min:  # noqa: PLR1730 (hot loop)
                    h_min = hm
                if not (math.isfinite(q1) and math.isfinite(q2) and math.isfinite(w1) and math.isfinite(w2)):
                    break
        self._qs = [q1, q2]
        self._dqs = [w1, w2]
        self._h_last = h
        return h_min, viol, sat, (u1, u2)

    # ---- observation, reward
    def _end_effector(self) -> tuple[float, float]:
        q1, q2 = self._qs
        lv = self.model.length
        a = q1 - q2
        return lv * (math.sin(q2) + math.sin(a)), lv * (math.cos(q2) - math.cos(a))

    def _task_params(self) -> np.ndarray:
        return np.array([self.model.length, self.VELOCITY_OBS_LIMIT, self.OFFSET_OBS_LIMIT, self.ACTION_COST,
                         self.SUCCESS_RADIUS])

    def _task(self, action):
        q1, q2 = self._qs
        w1, w2 = self._dqs
        xt, yt = self._target
        obs = np.empty(10, dtype=np.float32)
        reward, success = arm_task(q1, q2, w1, w2, xt, yt, action[0], action[1], self._tp, obs)
        return obs, reward, success

    # ---- rendering
    _EXTENT = (-2.2, 2.2, -2.2, 2.2)

    def _make_background(self) -> R.Canvas:
        cv = R.Canvas(self.RENDER_SIZE, self._EXTENT)
        cv.ring(0.0, 0.0, 2.0 * self.model.length * cv.scale, 1.0, R.LIGHT_GREY)  # reach
        (xlo, ylo), (xhi, yhi) = self._box_lo, self._box_hi
        if self._pos:
            cv.rect(xlo, ylo, xhi, yhi, R.SAFE_FILL)
            cv.rect_outline(xlo, ylo, xhi, yhi, 3, R.SAFE_EDGE)
        else:
            cv.rect_outline(xlo, ylo, xhi, yhi, 1, R.LIGHT_GREY)
        cv.rect(-0.25, -0.12, 0.25, 0.0, R.GREY)  # base
        return cv

    def _draw(self, cv: R.Canvas) -> None:
        q2 = self._qs[1]
        lv = self.model.length
        ex, ey = lv * math.sin(q2), lv * math.cos(q2)
        x, y = self._end_effector()
        xt, yt = self._target
        cv.segment(xt - 0.08, yt, xt + 0.08, yt, 3, R.TARGET)
        cv.segment(xt, yt - 0.08, xt, yt + 0.08, 3, R.TARGET)
        cv.ring(xt, yt, 8, 2, R.TARGET)
        color = R.ROBOT_VIOLATING if self._h_last <= 0.0 else R.ROBOT
        cv.segment(0.0, 0.0, ex, ey, 8, R.BLACK)
        cv.segment(ex, ey, x, y, 6, R.BLACK)
        cv.disc(0.0, 0.0, 7, R.GREY)
        cv.disc(ex, ey, 8, R.GREY)
        cv.disc(x, y, 10, color)
        if not self._pos:
            q = np.array(self._qs)
            v = float(self.model.jacobian(q)[self._vaxis] @ np.array(self._dqs))
            cv.hbar(v, self._vmax, 0.35 * cv.size / 2.0, cv.size - 20)
