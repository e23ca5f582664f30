"""The paper's model-free filter (``formulation="paper"``): project u_ref through the paper's rows.

- PositionLimits: rows (22)-(23) of (24) with the separated bounds (see :mod:`.position`); one half-space
  qdot^T u <= s_max.
- VelocityLimit, pendulum: the law after (65) in filter form, T <= c s_lo^2 h^4/2 - g_max (exact for B of
  (64) and every mass in the declared range).
- VelocityLimit, arm: (74) (with (VC)'s gamma and the nominal psi_hat_v, Corollary 2) as a half-space in
  joint torques; NOT a guarantee (Property 2 fails near singularities; psi_hat_v != psi_v) - see velocity.py.

The paper's law is not torque-limited: an output with |u_i| > u_max_i is clipped to the actuator box
(``stats.peak_command`` keeps what the law asked for). Guarantee: continuous-time only (DESIGN.md
section 3): held over an actuator tick nothing is proven, so no tick is ever reported certified
(``guarantee["certified_config"]`` is False, with a :class:`~safe_energy_gym.errors.GuaranteeWarning`);
at a fixed tick rate use the sampled-data formulation. Outside the safe set (some h_i <= 0, or h <= 0 for velocity) the barrier
is undefined: :meth:`filter_tick` returns the least-violating braking torque, uncertified;
:meth:`project` raises :class:`OutsideSafeSetError`.
"""

from __future__ import annotations

import math

from .._validate import as_vector, check_positive, check_real
from ..errors import InvalidParameterError, OutsideSafeSetError
from ..models.arm import TwoLinkArm
from ..models.bounds import InertiaBounds, arm_bounds, check_bounds, pendulum_bounds
from ..models.pendulum import Pendulum
from .base import SafetyFilter
from .position import check_inside, composed_h, task_kinematics
from .qp import project_halfspace
from .spec import SafetySpec
from .velocity import arm_velocity_halfspace

#: the paper's alpha_3 gains: Table II (pendulum), Table III (arm)
PAPER_C = {(1, "position"): 100.0, (1, "velocity"): 100.0, (2, "position"): 1e4, (2, "velocity"): 1e8}


def default_bounds(spec: SafetySpec) -> InertiaBounds:
    """Bounds derived from ``spec.mass_range`` for the spec's model type (Pendulum or TwoLinkArm)."""
    if isinstance(spec.model, Pendulum):
        return pendulum_bounds(spec.mass_range, spec.model)
    if isinstance(spec.model, TwoLinkArm):
        return arm_bounds(spec.mass_range, spec.model)
    raise InvalidParameterError(
        f"bounds: got None for a {type(spec.model).__name__} model; expected InertiaBounds for a model that is "
        f"neither Pendulum nor TwoLinkArm. Pass bounds=InertiaBounds(...) derived for your robot."
    )


def _sign(x: float) -> float:
    return 1.0 if x > 0.0 else (-1.0 if x < 0.0 else 0.0)


class PaperFilter(SafetyFilter):
    """Model-free energy-CBF filter of the paper (see module docstring).

    spec: :class:`SafetySpec`; bounds: inertia constants (default: derived from spec.mass_range); backend:
    "closed-form" or "osqp"; c: alpha_3 gain (default Table II/III: 100 pendulum, 1e4 arm position, 1e8 arm
    velocity); gamma: (VC)'s 0 < gamma < 1 (arm velocity only).
    """

    formulation = "paper"

    def __init__(self, spec: SafetySpec, bounds: InertiaBounds | None = None, backend: str = "closed-form",
                 c: float | None = None, gamma: float = 0.9) -> None:
        super().__init__(spec, backend)
        cons = self._single_task_constraint()
        self.bounds = check_bounds(default_bounds(spec) if bounds is None else bounds)
        self.kind = cons.kind
        n = spec.n
        if n not in (1, 2):
            raise InvalidParameterError(f"PaperFilter: got a model with n = {n}; expected n = 1 or 2 joints.")
        self.c = check_positive(PAPER_C[(n, self.kind)] if c is None else c, "PaperFilter.c")
        self.gamma = check_real(gamma, "PaperFilter.gamma (Corollary 2)", 0.0, 1.0, lo_open=True)
        self.u_max = tuple(spec.u_max)
        model = spec.model
        if self.kind == "position":
            if cons.dim != len(model.task_point([0.0] * n)):
                raise InvalidParameterError(
                    f"PositionLimits: got {cons.dim} axes; expected one per task coordinate of "
                    f"{type(model).__name__} ({len(model.task_point([0.0] * n))})."
                )
            self._lo, self._hi = cons.lower, cons.upper
            self._center = tuple(0.5 * (a + b) for a, b in zip(cons.lower, cons.upper, strict=False))
            if isinstance(model, Pendulum):
                self._tick = self._tick_pendulum_position
            elif isinstance(model, TwoLinkArm):
                self._tick = self._tick_arm_position
            else:
                self._tick = self._tick_generic_position
            n_rows = 2
        else:
            self.v_d = float(cons.v_max)
            self.axis = int(cons.axis)
            if self.axis >= n:
                raise InvalidParameterError(f"VelocityLimit.axis: got {self.axis}; expected < {n} for this model.")
            if n == 1:
                self._tick = self._tick_pendulum_velocity
                n_rows = 1
            else:
                self._nominal = spec.nominal_masses
                self._tick = self._tick_arm_velocity
                n_rows = 1
        self._proj = None
        if backend == "osqp":
            from .osqp_backend import OSQPProjector

            self._proj = OSQPProjector(n, n_rows)
        b = self.bounds
        self._e_lo, self._e_hi, self._g_max = b.e_lo, b.e_hi, b.g_max
        self.guarantee = {
            "certified_config": False,
            "reason": "formulation 'paper' has a continuous-time guarantee only (Theorems 1-2); held over an "
                      f"actuator tick of {spec.tick_dt:g} s nothing is proven and no tick is certified. Use "
                      "formulation='sampled' for a guarantee at a fixed tick rate.",
            "conditions": {},
        }
        self._check_guarantee_config()

    def reset(self) -> None:
        self._reset_solvers()

    # ------------------------------------------------------------------ public
    def filter_tick(self, q, dq, u_ref) -> tuple[float, ...]:
        """Filtered torque (N m) for state (q, dq) (rad, rad/s); plain floats, unvalidated hot path."""
        try:
            return self._tick(q, dq, u_ref)
        except (OverflowError, ZeroDivisionError, ValueError):  # an extreme state broke the float math
            return self._record(u_ref, self._brake_torque(dq), False, False, dq)

    def project(self, q, dq, u_ref):
        """Validated entry: raises InvalidInputError (shape/NaN) or OutsideSafeSetError (h <= 0)."""
        import numpy as np

        qv = as_vector(q, self.n, "q").tolist()
        dqv = as_vector(dq, self.n, "dq").tolist()
        uv = as_vector(u_ref, self.n, "u_ref").tolist()
        model = self.spec.model
        if self.kind == "position":
            p, J = task_kinematics(model, qv)
            check_inside(composed_h(self.spec.constraint, p, J)[2], "PaperFilter.project")
        else:
            J = model.task_jacobian(qv)
            h = self.v_d - float((J @ np.asarray(dqv))[self.axis])
            if h <= 0.0:
                raise OutsideSafeSetError(
                    f"PaperFilter.project: got h = v_d - p_dot = {h:g}; expected h > 0 (velocity below "
                    f"v_d = {self.v_d:g}). Reset the state inside the safe set, or call filter_tick for braking."
                )
        return np.array(self.filter_tick(qv, dqv, uv))

    # ------------------------------------------------------------------ helpers
    def _halfspace(self, a, s_max: float, u_ref, psi00: float = 0.0, k01: float = 0.0, k11: float = 0.0):
        """Project u_ref onto a.u <= s_max -> (u, fallback). With OSQP and two-row problems (position) the
        solver gets the original rows (22), (23): k01 a.u <= -psi00, k11 a.u <= -psi00."""
        if self._proj is None:
            return project_halfspace(a, s_max, u_ref), False
        if self._proj.m == 2:
            A = ([k01 * v for v in a], [k11 * v for v in a])
            b = (-psi00, -psi00)
        else:
            A, b = ([v for v in a],), (s_max,)
        sol, fb = self._proj.solve(A, b, u_ref)
        return sol.x, fb

    def _finish(self, u_ref, u, certified: bool, fallback: bool = False):
        # ``certified`` is the paper's own (continuous-time) condition; held over a tick it proves nothing,
        # so the tick is recorded uncertified; the torque is clipped to the actuator box by _record.
        return self._record(u_ref, u, False, fallback)

    def _brake(self, u_ref, dq, inward):
        """Least-violating choice for rows with normal dq (minimise dq^T u in the box); at dq = 0 push inward."""
        if any(w != 0.0 for w in dq):
            u = tuple(-um * _sign(w) for um, w in zip(self.u_max, dq, strict=False))
        else:
            u = tuple(um * _sign(g) for um, g in zip(self.u_max, inward, strict=False))
        return self._finish(u_ref, u, False)

    def _position_from(self, q, dq, u_ref, p, J):
        h, gq, factors = composed_h(self.spec.constraint, p, J)
        for f in factors:
            if f <= 0.0:
                d = len(p)
                inward = [sum(J[i][j] * (self._center[i] - p[i]) for i in range(d)) for j in range(len(dq))]
                return self._brake(u_ref, dq, inward)
        lfh = 0.0
        dq_sq = 0.0
        for g, w in zip(gq, dq, strict=False):
            lfh += g * w
            dq_sq += w * w
        if dq_sq == 0.0:
            return self._finish(u_ref, tuple(u_ref), True)
        k01 = 1.0 / (1.0 + self._e_lo * dq_sq) ** 2
        k11 = 1.0 / (1.0 + self._e_hi * dq_sq) ** 2
        psi00 = -lfh / (h * h) + self._g_max * math.sqrt(dq_sq) * k01 - self.c * h
        s_max = min(-psi00 / k01, -psi00 / k11)
        u, fb = self._halfspace(dq, s_max, u_ref, psi00, k01, k11)
        return self._finish(u_ref, tuple(u), True, fb)

    # ------------------------------------------------------------------ ticks
    def _tick_pendulum_position(self, q, dq, u_ref):
        th, w, u = q[0], dq[0], u_ref[0]
        lo, hi = self._lo[0], self._hi[0]
        h = (hi - th) * (th - lo)
        if h <= 0.0:
            return self._brake(u_ref, (w,), (self._center[0] - th,))
        if w == 0.0:
            return self._finish(u_ref, (u,), True)
        w2 = w * w
        k01 = 1.0 / (1.0 + self._e_lo * w2) ** 2
        k11 = 1.0 / (1.0 + self._e_hi * w2) ** 2
        psi00 = -(hi + lo - 2.0 * th) * w / (h * h) + self._g_max * abs(w) * k01 - self.c * h
        s_max = min(-psi00 / k01, -psi00 / k11)
        if self._proj is not None:
            out, fb = self._halfspace((w,), s_max, (u,), psi00, k01, k11)
            return self._finish(u_ref, tuple(out), True, fb)
        out = s_max / w if w * u > s_max else u
        return self._finish(u_ref, (out,), True)

    def _tick_arm_position(self, q, dq, u_ref):
        lv = self.spec.model.length
        q1, q2 = q[0], q[1]
        a = q1 - q2
        ca, sa, c2, s2 = math.cos(a), math.sin(a), math.cos(q2), math.sin(q2)
        p = (lv * (s2 + sa), lv * (c2 - ca))
        J = ((lv * ca, lv * (c2 - ca)), (lv * sa, lv * (-s2 - sa)))
        return self._position_from(q, dq, u_ref, p, J)

    def _tick_generic_position(self, q, dq, u_ref):
        p, J = task_kinematics(self.spec.model, q)
        return self._position_from(q, dq, u_ref, p, J)

    def _tick_pendulum_velocity(self, q, dq, u_ref):
        h = self.v_d - dq[0]
        if h <= 0.0:
            return self._finish(u_ref, (-self.u_max[0],), False)
        b = self.bounds
        t_max = 0.5 * self.c * b.s_lo * b.s_lo * h * h * h * h - b.g_max
        if self._proj is not None:
            out, fb = self._halfspace((1.0,), t_max, (u_ref[0],))
            return self._finish(u_ref, tuple(out), True, fb)
        return self._finish(u_ref, (min(u_ref[0], t_max),), True)

    def _tick_arm_velocity(self, q, dq, u_ref):
        model = self.spec.model
        if isinstance(model, TwoLinkArm):
            lv = model.length
            a = q[0] - q[1]
            ca, sa, c2, s2 = math.cos(a), math.sin(a), math.cos(q[1]), math.sin(q[1])
            J = ((lv * ca, lv * (c2 - ca)), (lv * sa, lv * (-s2 - sa)))
            m1, m2 = self._nominal
            l2 = lv * lv
            cq = math.cos(q[0])
            Dh = ((m2 * l2, m2 * l2 * (cq - 1.0)), (m2 * l2 * (cq - 1.0), m1 * l2 + m2 * l2 * (2.0 - 2.0 * cq)))
        else:
            J = tuple(tuple(float(v) for v in r) for r in model.task_jacobian(q))
            Dh = tuple(tuple(float(v) for v in r) for r in model.inertia(q, self._nominal))
        dp = (J[0][0] * dq[0] + J[0][1] * dq[1], J[1][0] * dq[0] + J[1][1] * dq[1])
        k = self.axis
        h = self.v_d - dp[k]
        det = J[0][0] * J[1][1] - J[0][1] * J[1][0]
        if h <= 0.0:
            return self._finish(u_ref, tuple(-um * _sign(jk) for um, jk in zip(self.u_max, J[k], strict=False)), False)
        if abs(det) < 1e-9:
            return self._finish(u_ref, tuple(u_ref), False)
        a_u, s_max, _ = arm_velocity_halfspace(J, dp, h, Dh, self.bounds, self.c, self.gamma, k)
        u, fb = self._halfspace(a_u, s_max, u_ref)
        return self._finish(u_ref, tuple(u), True, fb)


__all__ = ["PAPER_C", "PaperFilter", "default_bounds"]
