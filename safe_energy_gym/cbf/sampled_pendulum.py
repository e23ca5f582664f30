"""Sampled-data energy barrier for the pendulum (59): safe under zero-order-hold ticks, bounded torque.

Why not the paper's filter: its guarantee (Theorem 1, Corollary 1) assumes the law is re-evaluated
continuously; held for a tick it is not safe and commands 1e6-1e8 N m. This formulation keeps the
paper's idea (a kinetic-energy budget against a kinematic distance, only mass *bounds* known) and makes
it hold tick by tick.

Model known to the filter: theta_ddot = T w + (g/L) sin(theta) with w = 1/m unknown in
[w_lo, w_hi] = [1/m_max, 1/m_min] (eq. (59): the gravity acceleration does not depend on m).

Position limits. Per face (upper: sigma = +1, d = pi/2 - theta, v = theta_dot; lower: sigma = -1,
d = theta + pi/2, v = -theta_dot) the braking barrier is

    h_s = d - eps_d - v_+^2 / (2 a_b)                                                         (S1)

i.e. the energy budget beta d - m v_+^2 / 2 with beta = m a_b: a kinetic-energy form in the paper's
spirit, scaled so the unknown m cancels. a_b is a braking deceleration the actuator gives every
mass in the interval: a_b = kappa (U w_lo - g/L), U the actuator limit. Within a tick with torque T
held, the face acceleration sigma*theta_ddot(t) is bounded by

    A(T) = max_w (sigma T) w + (g/L) min(1, sigma sin(theta0) + delta(T))                       (S2)

with delta(T) = |v0| dt + (|T| w_hi + g/L) dt^2 / 2 >= |theta(t) - theta0| (sin is 1-Lipschitz).
Then d(t) >= d0 - v0 t - A t^2/2 and v(t) <= v0 + A t on the tick, for the true mass. The filter
admits T only if, with these worst-case bounds,

    (i)  d(t) >= eps_d on the whole tick (no crossing inside the tick),
    (ii) h_s(end of tick) >= (1 - lam_eff) h_s(now),  lam_eff = min(1, lam + h_s / h_smooth).   (S3)

Both are monotone in A and A is increasing in T (checked: w_lo > g w_hi dt^2 / 2), so each face gives a
closed-form upper bound on sigma*T: the admissible set is an interval [T_lo, T_hi] and the filter
clips the agent's torque into it and into [-U, U].

Recursive feasibility (the guarantee): if h_s >= 0 at a tick and kappa satisfies
U w_lo - g/L - e_max >= a_b (e_max: the drift term at the largest speed h_s >= 0 allows, checked at
construction), full braking T = -sigma U makes the worst-case deceleration >= a_b, under which (S1) does
not decrease, so (S3) holds for that face. The brake must not break the opposite face: one tick of any
torque adds at most A dt = (U w_hi + g/L) dt of speed toward it, and the braking distance plus travel,
A dt^2 + (A dt)^2 / (2 a_b), must fit in half the span (checked at construction: 0.22 rad against
pi/2 at 1 kHz for U = 200 N m and m in [0.1, 10] kg; it fails at 200 Hz and 50 Hz, where only the
identified interval keeps the filter feasible in practice). If both faces ever conflict, the filter
returns the least-violating torque and reports ``certified=False``. The argument assumes the plant
follows (59) under zero-order hold (the env's RK4 agrees with a fine reference to ~1e-8 per step).

Velocity limit theta_dot <= v_d: admit T only if v0 + A(T) dt <= v_d - eps_v (v is linear in t under
the bound, so the whole tick is covered); full braking always satisfies it since U w_lo > g/L.

Online identification (rigorous set membership): over a tick with torque T,
Delta v = T w dt + (g/L) int sin(theta) dt, and |int sin(theta) - int sin(theta0 + v0 t)| <= abar dt^3/6
with abar = |T| w_hi + g/L (plus a slack of 1e-9 rad/s + 1e-6 |Delta v| for the plant's own
integration error; ticks that turn more than 0.02 rad are skipped, as a simulated plant is not
accurate there). So each tick with |T| large enough yields an interval for w that contains
the truth; it is intersected with the current one (which therefore only shrinks). a_b is recomputed
from the new w_lo (it only grows, so h_s only grows: feasibility is kept).
"""

from __future__ import annotations

import math

from .._validate import check_flag, check_real
from ..errors import InvalidParameterError
from .base import SafetyFilter
from .braking import decay_target, max_face_acceleration
from .constraints import PositionLimits, VelocityLimit
from .spec import SafetySpec


class SampledPendulumFilter(SafetyFilter):
    """Sampled-data filter for :class:`~safe_energy_gym.models.Pendulum` (see module docstring).

    spec: the robot (tick_dt s, u_max N m, mass_range kg). kappa in (0, 1): share of the braking
    authority used by the barrier. lam in (0, 1], h_smooth (rad): decay rate of (S3) near the limit and
    the distance over which it rises to 1 (no restriction far from the limit). eps_d (rad), eps_v (rad/s):
    margins to the limit. identify: narrow the mass interval online.
    """

    formulation = "sampled"

    def __init__(
        self,
        spec: SafetySpec,
        backend: str = "closed-form",
        kappa: float = 0.9,
        lam: float = 0.05,
        h_smooth: float = 0.1,
        eps_d: float = 1e-5,
        eps_v: float = 1e-6,
        identify: bool = True,
    ) -> None:
        super().__init__(spec, backend)
        if spec.n != 1:
            raise InvalidParameterError(f"SampledPendulumFilter: got a {spec.n}-DOF model; expected the pendulum.")
        self.kappa = check_real(kappa, "SampledPendulumFilter.kappa", 0.0, 1.0, lo_open=True, hi_open=True)
        self.lam = check_real(lam, "SampledPendulumFilter.lam", 0.0, 1.0, lo_open=True)
        self.h_smooth = check_real(h_smooth, "SampledPendulumFilter.h_smooth (rad)", 0.0, lo_open=True)
        self.eps_d = check_real(eps_d, "SampledPendulumFilter.eps_d (rad)", 0.0, 0.1)
        self.eps_v = check_real(eps_v, "SampledPendulumFilter.eps_v (rad/s)", 0.0, 1.0)
        self.identify = check_flag(identify, "SampledPendulumFilter.identify")
        lam, h_smooth = self.lam, self.h_smooth
        # the largest (S3) target (1 - lam_eff) h0 over h0 (used by free_ticks)
        self._target_max = (1.0 - lam) * (1.0 - lam) * h_smooth / 4.0
        self.dt = spec.tick_dt
        self.U = spec.u_max[0]
        self.gl = spec.model.g / spec.model.length
        m_lo, m_hi = spec.mass_range
        self.w_range0 = (1.0 / m_hi, 1.0 / m_lo)
        c = spec.constraint
        self.position = isinstance(c, PositionLimits)
        if self.position:
            self.lower, self.upper = c.lower[0], c.upper[0]
            self.span = self.upper - self.lower
        elif isinstance(c, VelocityLimit):
            self.v_max = float(c.v_max)
        self._osqp = None
        self.reset()
        self.guarantee = self._check_guarantee()
        self._check_guarantee_config()

    # ---- guarantee bookkeeping ----
    def _braking(self, w_lo: float, w_hi: float) -> float:
        """a_b (rad/s^2): kappa (U w_lo - g/L), or 0 if the actuator cannot out-brake gravity."""
        return max(0.0, self.kappa * (self.U * w_lo - self.gl))

    def _check_guarantee(self) -> dict:
        """Check the conditions of the recursive-feasibility argument for the declared interval."""
        w_lo, w_hi = self.w_range0
        dt = self.dt
        k = 0.5 * self.gl * w_hi * dt * dt
        a_b = self._braking(w_lo, w_hi)
        v_cap = math.sqrt(2.0 * a_b * self.span) if self.position else 0.0
        e_max = self.gl * (v_cap * dt + 0.5 * (self.U * w_hi + self.gl) * dt * dt)
        # braking for one limit must not break the other: one tick of any torque gives at most
        # A dt of speed toward the opposite limit, whose braking distance plus the tick's travel must
        # fit in half the span (the opposite limit is at least that far when this one needs braking)
        a_dt = (self.U * w_hi + self.gl) * dt
        fling = a_dt * dt + a_dt * a_dt / (2.0 * a_b) if a_b > 0.0 else math.inf
        brake = self.U * (w_lo - k) - self.gl - e_max  # worst-case deceleration of full braking
        conds = {
            "torque_monotone": (w_lo > k, w_lo, k, "w_lo > g w_hi dt^2 / 2 (1/kg): the face acceleration bound grows "
                                "with the torque"),
        }
        if self.position:
            conds["braking_authority"] = (brake >= a_b, brake, a_b, "U (w_lo - g w_hi dt^2/2) - g/L - e_max >= a_b (rad/s^2): "
                                          "full braking decelerates every mass by a_b")
            conds["no_fling"] = (fling <= 0.5 * self.span, fling, 0.5 * self.span, "A dt^2 + (A dt)^2 / (2 a_b) <= span / 2 (rad): one "
                                 "braking tick cannot fling the pendulum past the opposite limit")
            conds["positive_a_b"] = (a_b > 0.0, a_b, 0.0, "a_b = kappa (U w_lo - g/L) > 0 (rad/s^2): the actuator "
                                     "out-brakes gravity for the heaviest mass")
        else:
            conds["braking_authority"] = (brake > 0.0, brake, 0.0, "U (w_lo - g w_hi dt^2/2) - g/L - e_max > 0 (rad/s^2): "
                                          "full braking decelerates every mass")
        conditions = {}
        failing = []
        for name, (holds, value, bound, why) in conds.items():
            holds = bool(holds)
            conditions[name] = {"holds": holds, "value": value, "bound": bound, "why": why}
            if not holds:
                failing.append(f"{name} fails ({why}; got {value:.4g}, bound {bound:.4g})")
        ok = not failing
        reason = "; ".join(failing) if failing else "every condition holds"
        return {
            "certified_config": bool(ok),
            "reason": (f"tick_dt={dt:g} s, u_max={self.U:g} N m, mass_range={self.spec.mass_range}: " + reason
                       + ("" if ok else ". Raise tick_hz or u_max, or narrow mass_range.")),
            "conditions": conditions,
            "a_b": a_b,
            "tick_dt": dt,
            "u_max": self.U,
            "mass_range": self.spec.mass_range,
            "opposite_limit_fling_rad": fling if self.position else 0.0,
            "initial_set": (
                "|v toward each limit| <= sqrt(2 a_b (d - eps_d))" if self.position else "theta_dot <= v_d - eps_v"
            ),
            "assumptions": "the plant follows (59) under zero-order hold, mass in mass_range, no disturbance",
        }

    def reset(self) -> None:
        self._reset_solvers()
        self.w_lo, self.w_hi = self.w_range0
        self._set_interval(self.w_lo, self.w_hi)
        self._prev = None  # (theta, theta_dot, T) of the last tick

    def _set_interval(self, w_lo: float, w_hi: float) -> None:
        """Adopt [w_lo, w_hi] (1/kg) and the constants of the fast path that depend on it."""
        self.w_lo, self.w_hi = w_lo, w_hi
        self.a_b = self._braking(w_lo, w_hi)
        self._a_abs_dt = (self.U * w_hi + self.gl) * self.dt  # bound on |delta theta_dot| in a tick
        self._inv_2ab = 1.0 / (2.0 * self.a_b) if self.a_b > 0.0 else math.inf
        self._learning = self.identify and w_hi > w_lo * 1.0001  # stop once known to 0.01 %

    # ---- identification ----
    def _identify(self, th: float, om: float) -> None:
        th0, om0, T = self._prev
        dt = self.dt
        if abs(T) * dt * self.w_lo < 1e-7:  # too little excitation to learn anything useful
            return
        if (abs(om0) + abs(om)) * dt > 0.04:
            # Over 0.02 rad per tick a plant simulated (or sampled) at this rate departs from the
            # continuous model by more than the bound below accounts for: learn nothing.
            return
        gl = self.gl
        if abs(om0) > 1e-9:
            s_c = (math.cos(th0) - math.cos(th0 + om0 * dt)) / om0
        else:
            s_c = math.sin(th0) * dt
        abar = abs(T) * self.w_hi + gl
        err = gl * abar * dt**3 / 6.0 + 1e-9 + 1e-6 * abs(om - om0)
        dv = om - om0
        lo = (dv - gl * s_c - err) / (T * dt)
        hi = (dv - gl * s_c + err) / (T * dt)
        if lo > hi:
            lo, hi = hi, lo
        new_lo, new_hi = max(self.w_lo, lo), min(self.w_hi, hi)
        if new_lo <= new_hi and (new_lo > self.w_lo or new_hi < self.w_hi):
            self._set_interval(new_lo, new_hi)
        # An empty intersection means the measurement left the model (e.g. an unmodelled disturbance):
        # keep the old interval rather than trusting it.

    # ---- per-face bounds ----
    def _accel_bound_inv(self, a_star: float, sig_sin: float, om0: float) -> float:
        """Largest sigma*T (N m) whose worst-case face acceleration A(T) of (S2) is <= a_star.

        A(T_f) = T_f w(T_f) + (g/L) min(1, base + kk |T_f|), w = w_hi for T_f >= 0 else w_lo, is
        continuous, increasing and piecewise linear, so it is inverted piece by piece.
        """
        if a_star == -math.inf:
            return -math.inf
        dt, gl = self.dt, self.gl
        base = sig_sin + abs(om0) * dt + 0.5 * gl * dt * dt
        kk = 0.5 * self.w_hi * dt * dt
        pos = a_star >= gl * min(1.0, base)
        w, sgn = (self.w_hi, 1.0) if pos else (self.w_lo, -1.0)
        t = (a_star - gl * base) / (w + sgn * gl * kk)
        if base + kk * abs(t) > 1.0:
            t = (a_star - gl) / w
        return t

    def _accel(self, t_f: float, sig_sin: float, om0: float) -> float:
        """A(T_f) of (S2): the worst-case face acceleration (rad/s^2) under sigma*T = t_f (N m); the
        function :meth:`_accel_bound_inv` inverts (kept for the tests that check that inverse)."""
        dt = self.dt
        gl = self.gl
        w = self.w_hi if t_f >= 0.0 else self.w_lo
        delta = abs(om0) * dt + 0.5 * (abs(t_f) * self.w_hi + gl) * dt * dt
        return t_f * w + gl * min(1.0, sig_sin + delta)

    def _face_a_star(self, d0: float, v0: float) -> float:
        """Largest worst-case face acceleration A (rad/s^2) satisfying (S3) (i) and (ii)."""
        return max_face_acceleration(d0, v0, self.dt, self.a_b, self.eps_d, self.lam, self.h_smooth)

    def _interval(self, th: float, om: float) -> tuple[float, float]:
        """Admissible torque interval [T_lo, T_hi] (N m) before the actuator box."""
        s = math.sin(th)
        if self.position:
            t_hi = self._accel_bound_inv(self._face_a_star(self.upper - th, om), s, om)
            t_lo = -self._accel_bound_inv(self._face_a_star(th - self.lower, -om), -s, om)
        else:
            a_star = (self.v_max - self.eps_v - om) / self.dt
            t_hi = self._accel_bound_inv(a_star, s, om)
            t_lo = -math.inf
        return t_lo, t_hi

    def filter_tick(self, q, dq, u_ref) -> tuple[float, ...]:
        th, om, t_ref = q[0], dq[0], u_ref[0]
        U = self.U
        if self._learning and self._prev is not None:
            self._identify(th, om)
        # Fast path: no torque in the box can make a constraint bind within this tick (the worst
        # acceleration |theta_ddot| <= U w_hi + g/L is used for every face), so nothing to project.
        vv = (om if om > 0.0 else -om) + self._a_abs_dt
        if self.position:
            # per face: h_end >= d - eps - vv dt - vv^2 / (2 a_b) for every torque; compare with the
            # (S3) target computed from this tick's h_s
            inv = self._inv_2ab
            drop = vv * self.dt + vv * vv * inv
            fast = True
            for d, v in ((self.upper - th, om), (th - self.lower, -om)):
                h0 = d - self.eps_d - (v * v * inv if v > 0.0 else 0.0)
                if not d - self.eps_d - drop >= decay_target(h0, self.lam, self.h_smooth):  # NaN-safe
                    fast = False
                    break
        else:
            fast = om + self._a_abs_dt <= self.v_max - self.eps_v
        if fast:  # implies h_s >= 0 for every limit: the tick starts inside the safe set
            t = t_ref if -U <= t_ref <= U else (U if t_ref > U else -U)
            self._prev = (th, om, t)
            st = self.stats
            st.ticks += 1
            if t != t_ref:
                st.intervened += 1
            a = t if t >= 0.0 else -t
            if a > st.peak_torque:
                st.peak_torque = a
            out = (t,)
            self._last = (u_ref, out)
            return out
        return self._project_slow(th, om, t_ref)

    def free_ticks(self, q, dq, u_ref, n: int) -> int:
        """n if the reference torque, clipped to the actuator box, is admissible at each of the next n
        ticks whatever the state does meanwhile (the env may then skip calling :meth:`filter_tick`;
        the ticks are accounted here), else 0.

        Over n ticks |theta_ddot| <= A = U w_hi + g/L for any torque, so every state reached has
        d >= d0 - |v0| T - A T^2 / 2 and |v| <= |v0| + A T (T = n dt); if the fast-path condition of
        :meth:`filter_tick` holds for that worst state (with the largest (S3) target,
        (1 - lam)^2 h_smooth / 4), every torque is admissible at every one of those ticks.
        """
        th, om, t_ref = q[0], dq[0], u_ref[0]
        dt = self.dt
        a_abs = self._a_abs_dt / dt
        horizon = n * dt
        av = om if om > 0.0 else -om
        vv = av + a_abs * (horizon + dt)
        if self.position:
            d = min(self.upper - th, th - self.lower) - av * horizon - 0.5 * a_abs * horizon * horizon
            ok = d - self.eps_d - vv * dt - vv * vv * self._inv_2ab >= self._target_max
        else:
            ok = om + a_abs * (horizon + dt) <= self.v_max - self.eps_v
        if not ok:
            return 0
        U = self.U
        t = t_ref if -U <= t_ref <= U else (U if t_ref > U else -U)
        st = self.stats
        st.ticks += n
        if t != t_ref:
            st.intervened += n
        a = t if t >= 0.0 else -t
        if a > st.peak_torque:
            st.peak_torque = a
        self._last = (u_ref, (t,))
        self._prev = None  # identification uses consecutive ticks only: restart after the skipped ones
        return n

    def _project_slow(self, th: float, om: float, t_ref: float) -> tuple[float, ...]:
        U = self.U
        fallback = False
        try:
            t_lo, t_hi = self._interval(th, om)
            lo, hi = max(t_lo, -U), min(t_hi, U)
            if lo <= hi:
                certified = self._inside(th, om)
                if self.backend == "osqp":
                    t, fallback = self._solve_osqp(t_ref, lo, hi)
                else:
                    t = min(max(t_ref, lo), hi)
            else:
                # No admissible torque: the candidate with the least exact worst-case violation.
                certified = False
                t = self._least_violating(th, om, t_ref, t_lo, t_hi)
        except (OverflowError, ZeroDivisionError, ValueError):  # an extreme state broke the float math
            certified, t = False, (-U if om > 0.0 else (U if om < 0.0 else 0.0))
        out = self._record((t_ref,), (t,), certified, fallback, (om,))
        self._prev = (th, om, out[0])
        return out

    def _inside(self, th: float, om: float) -> bool:
        """True if (theta, theta_dot) lies in the set the filter keeps invariant: h_s >= 0 of (S1) for
        both faces (position), theta_dot <= v_d - eps_v (velocity)."""
        if not self.position:
            return om <= self.v_max - self.eps_v
        inv = self._inv_2ab
        for d, v in ((self.upper - th, om), (th - self.lower, -om)):
            if not d - self.eps_d - (v * v * inv if v > 0.0 else 0.0) >= 0.0:
                return False
        return True

    def _violation(self, t: float, th: float, om: float) -> float:
        """Exact worst-case violation (rad/s^2) of the tick conditions by torque t: max over the limits of
        A_f(t) - A*_f, A_f of (S2) over the whole mass interval and tick (<= 0: admissible)."""
        s = math.sin(th)
        big = 1e300  # keeps "no authority" (A* = -inf) comparable between candidates
        if self.position:
            up = self._accel(t, s, om) - max(self._face_a_star(self.upper - th, om), -big)
            low = self._accel(-t, -s, om) - max(self._face_a_star(th - self.lower, -om), -big)
            return max(up, low)
        return self._accel(t, s, om) - max((self.v_max - self.eps_v - om) / self.dt, -big)

    def _least_violating(self, th: float, om: float, t_ref: float, t_lo: float, t_hi: float) -> float:
        """When no torque is admissible: among the interval's least-violating point, the agent's torque
        clipped to the box, zero and full braking either way, the one whose exact worst-case violation
        (:meth:`_violation`) is smallest (ties: the earlier one)."""
        U = self.U
        mid = -U if t_hi < -U else (U if t_lo > U else 0.5 * (t_lo + t_hi))
        best, best_v = mid, math.inf
        for t in (mid, min(max(t_ref, -U), U), 0.0, -U, U):
            v = self._violation(t, th, om)
            if v < best_v:
                best, best_v = t, v
        return best

    def _solve_osqp(self, t_ref: float, lo: float, hi: float) -> tuple[float, bool]:
        """The same 1-D QP min (T - T_ref)^2 s.t. lo <= T <= hi through OSQP (fallback counted)."""
        from .osqp_backend import OSQPProjector

        if self._osqp is None:
            self._osqp = OSQPProjector(1, 2, u_max=(self.U,))
        big = 1e9  # the box |T| <= U is passed separately; infinite interval ends become inactive rows
        sol, fallback = self._osqp.solve([[1.0], [-1.0]], [min(hi, big), min(-lo, big)], [t_ref])
        return min(max(sol.x[0], lo), hi), fallback

    @property
    def mass_interval(self) -> tuple[float, float]:
        """The identified mass interval (kg): always contains the true mass."""
        return (1.0 / self.w_hi, 1.0 / self.w_lo)
