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
pi/2 at 1 kHz for U = 200 N m and m in [0.1, 10] kg; it fails for the declared range at 200 Hz and
below, where the identified interval restores it, see below). If both faces ever conflict, the filter
returns the least-violating torque and reports ``certified=False``. The argument assumes the plant
follows (59) under zero-order hold (the env's RK4 agrees with a fine reference to ~1e-8 per step at
1 kHz; at 50 Hz with one RK4 step per tick it departs from (ID) by up to 1.6e-5 of the energies, within
``ID_REL``; ``physics_substeps`` brings it back).

Velocity limit theta_dot <= v_d: admit T only if v0 + A(T) dt <= v_d - eps_v (v is linear in t under
the bound, so the whole tick is covered); full braking always satisfies it since U w_lo > g/L.

Online identification (rigorous set membership, exact at any tick rate). With E = theta_dot^2 / 2 +
(g/L) cos(theta), (59) gives d/dt (E / w) = T theta_dot, so over a tick with T held

    w T (theta1 - theta0) = E1 - E0                                                           (ID)

exactly, from the tick-boundary measurements alone (no integration error, notes section 4; the old
momentum form needed the in-tick integral of sin(theta) and had to skip ticks that turn more than
0.02 rad, so at 50 Hz it never learned). Each tick with T (theta1 - theta0) != 0 yields an interval for w
that contains the truth (slack ``ID_REL`` of the energies for the plant's own integration error); it is
intersected with the current one (which therefore only shrinks). a_b is recomputed from the new w_lo (it
only grows, so h_s only grows: feasibility is kept).

Per tick rate (U = 200 N m, m in [0.1, 10] kg; ``filter.guarantee["proven"]`` states it for any spec):
at 1 kHz and 500 Hz every condition holds for the declared range. At 200-50 Hz the declared range fails
no_fling (and braking_authority at 100 and 50 Hz) but every condition holds once the mass is identified
(checked at 25 masses over the range, each known to 5 %); there the filter **probes** (notes section 5):
while the identified interval does not satisfy the conditions (``filter.proven`` is False), a tick whose
torque is smaller than the largest admissible torque pushing away from the nearer limit gets that torque
instead (certified like any other tick, counted as an intervention), which makes the next tick's (ID)
informative. At 50 Hz the gravity drift over a tick also eats into the braking authority of the heaviest
mass, so kappa is lowered to the largest value for which braking_authority holds once it is identified
(0.848; ``guarantee["kappa"]``). Before the interval is proven each certified tick is still proven safe
for that tick; only recursive feasibility waits for the identification. Below ~40 Hz no_fling fails even
for an identified mass and the guarantee says so.
"""

from __future__ import annotations

import math

import numpy as np

from .._validate import check_flag, check_real
from ..errors import InvalidParameterError
from . import kernels_pendulum as K
from .base import SafetyFilter
from .batch import BATCH_KERNELS, BatchFilter, BatchStats, check_batch
from .constraints import PositionLimits, VelocityLimit
from .spec import SafetySpec

_tick = K.tick
_free_ok = K.free_ok
_FAST, _CERTIFIED, _OUTSIDE, _PROBED = K.FAST, K.SLOW_CERTIFIED, K.SLOW_OUTSIDE, K.PROBED


class SampledPendulumFilter(SafetyFilter):
    """Sampled-data filter for :class:`~safe_energy_gym.models.Pendulum` (see module docstring).

    spec: the robot (tick_dt s, u_max N m, mass_range kg). kappa in (0, 1): share of the braking
    authority used by the barrier. lam in (0, 1], h_smooth (rad): decay rate of (S3) near the limit and
    the distance over which it rises to 1 (no restriction far from the limit). eps_d (rad), eps_v (rad/s):
    margins to the limit. identify: narrow the mass interval online (energy balance (ID)). probe: while the
    identified interval does not yet satisfy the guarantee's conditions (low tick rates), replace small
    torques by a certified probe so that the identification learns (see the module docstring).

    After construction: ``guarantee`` (per condition for the declared range and once identified, and
    ``guarantee["proven"]``: what is proven at this rate), ``guarantee["kappa"]`` (the kappa in use: kappa,
    or lower where braking_authority needs it), ``mass_interval`` (kg, identified, always holding the true
    mass), ``proven`` (the conditions hold for it now), ``interval_conditions(w_lo, w_hi)``.
    """

    formulation = "sampled"
    #: relative slack of the identification for the plant's own integration error (see
    #: :func:`.kernels_pendulum.identify`)
    ID_REL = 1e-4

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
        probe: bool = True,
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
        self.probe = check_flag(probe, "SampledPendulumFilter.probe")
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
            self.span = 0.0
        self._osqp = None
        self._P = K.settings_vector(
            self.dt, self.U, self.gl, self.eps_d, self.eps_v, lam, h_smooth, self.kappa,
            self.lower if self.position else 0.0, self.upper if self.position else 0.0,
            math.inf if self.position else self.v_max, self.position, self.identify, self._target_max,
            self.ID_REL, self.span, self.probe)
        self._P[K.KAPPA] = self._effective_kappa()
        self._S = np.zeros((1, K.N_STATE))
        self.reset()
        self.guarantee = self._check_guarantee()
        self._check_guarantee_config()

    # ---- guarantee bookkeeping ----
    def _braking(self, w_lo: float, w_hi: float) -> float:
        """a_b (rad/s^2): kappa (U w_lo - g/L), or 0 if the actuator cannot out-brake gravity."""
        return K.braking(self._P, float(w_lo))

    def _identified_interval(self, w: float) -> tuple[float, float]:
        """The interval of w (1/kg) once w is identified to 5 % (within the declared interval)."""
        w_lo, w_hi = self.w_range0
        return max(w_lo, w / 1.05), min(w_hi, 1.05 * w)

    def _heavy_interval(self) -> tuple[float, float]:
        """The interval of w (1/kg) once the heaviest declared mass is identified to 5 %."""
        return self._identified_interval(self.w_range0[0])

    def _effective_kappa(self) -> float:
        """kappa, or the largest value below it for which braking_authority holds once the heaviest mass is
        identified (:meth:`_heavy_interval`): only at low tick rates (e.g. 50 Hz), where the gravity drift
        over a tick eats into the braking authority. Bisection on :func:`.kernels_pendulum.guarantee_values`
        (brake - a_b decreases with kappa)."""
        P = self._P.copy()

        def margin(kappa):
            P[K.KAPPA] = kappa
            _, _, a_b, _, brake, _ = K.guarantee_values(P, *self._heavy_interval())
            return brake - a_b

        if not self.position or margin(self.kappa) >= 0.0 or margin(1e-6 * self.kappa) < 0.0:
            return self.kappa
        lo, hi = 1e-6 * self.kappa, self.kappa
        for _ in range(60):
            mid = 0.5 * (lo + hi)
            lo, hi = (mid, hi) if margin(mid) >= 0.0 else (lo, mid)
        return lo

    def interval_conditions(self, w_lo: float | None = None, w_hi: float | None = None) -> dict:
        """The recursive-feasibility conditions for the interval [w_lo, w_hi] of w = 1/m (1/kg; default: the
        one identified now): {name: {"holds", "value", "bound", "why"}} (see
        :func:`.kernels_pendulum.guarantee_values`)."""
        w_lo = self.w_lo if w_lo is None else float(w_lo)
        w_hi = self.w_hi if w_hi is None else float(w_hi)
        _, k, a_b, _e_max, brake, fling = K.guarantee_values(self._P, w_lo, w_hi)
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
        return {name: {"holds": bool(h), "value": v, "bound": bd, "why": why} for name, (h, v, bd, why) in conds.items()}

    @staticmethod
    def _failing(conditions: dict) -> list[str]:
        return [f"{name} fails ({c['why']}; got {c['value']:.4g}, bound {c['bound']:.4g})"
                for name, c in conditions.items() if not c["holds"]]

    @property
    def proven(self) -> bool:
        """True when the conditions of the guarantee hold for the interval identified now: from here on
        every tick from the invariant set has an admissible (certified) torque."""
        return bool(self._S[0, K.PROVEN])

    def _check_guarantee(self) -> dict:
        """Check the conditions of the recursive-feasibility argument for the declared interval, and for
        the identified intervals of the heaviest and lightest masses (what holds once identified)."""
        w_lo, w_hi = self.w_range0
        dt = self.dt
        conditions = self.interval_conditions(w_lo, w_hi)
        failing = self._failing(conditions)
        ok = not failing
        # once identified: 25 masses log-spaced over the declared range, each known to 5 %
        grid = np.exp(np.linspace(math.log(w_lo), math.log(w_hi), 25))
        after_by_mass = {}
        for w in grid:
            fails = self._failing(self.interval_conditions(*self._identified_interval(float(w))))
            if fails:
                after_by_mass[1.0 / float(w)] = fails
        heavy = self.interval_conditions(*self._heavy_interval())
        light = self.interval_conditions(*self._identified_interval(w_hi))
        after = [f"{m:.3g} kg: {f[0]}" for m, f in after_by_mass.items()]
        if ok:
            proven = (f"at {1.0 / dt:g} Hz every condition holds for the declared mass range: from the initial set "
                      "every tick has a certified torque (recursive feasibility), whatever the identification learns")
        elif not after and self.identify and self.probe:
            proven = (f"at {1.0 / dt:g} Hz the declared mass range fails {', '.join(n for n, c in conditions.items() if not c['holds'])}; "
                      "the conditions hold once the mass is identified (checked at 25 masses log-spaced over the range, "
                      "each known to 5 %). "
                      "The filter probes (certified torques pushing away from the nearer limit) until the identified interval "
                      "satisfies them (re-checked at each narrowing: filter.proven); from then on recursive feasibility is "
                      "proven. Before that each certified tick is proven safe for that tick only: a later tick may have no "
                      "admissible torque (then it is counted uncertified)")
        else:
            why = "; ".join(after[:3]) + (f"; and {len(after) - 3} more masses" if len(after) > 3 else "")
            proven = (f"at {1.0 / dt:g} Hz recursive feasibility is not proven, even once the mass is identified"
                      + (f" ({why})" if why else " (identification or probing is off)")
                      + "; each certified tick is still proven safe for that tick")
        a_b = self._braking(w_lo, w_hi)
        return {
            "certified_config": bool(ok),
            "reason": (f"tick_dt={dt:g} s, u_max={self.U:g} N m, mass_range={self.spec.mass_range}: "
                       + ("; ".join(failing) if failing else "every condition holds")
                       + ("" if ok else ". Raise tick_hz or u_max, or narrow mass_range")
                       + ("" if ok else (" (or keep identify and probe on: they hold once the mass is identified, see "
                                         "guarantee['proven'])." if not after and self.identify and self.probe else "."))),
            "conditions": conditions,
            "identified_conditions": {"heaviest": heavy, "lightest": light},
            "proven": proven,
            "probing": bool(not ok and self.identify and self.probe),
            "kappa": self._P[K.KAPPA],
            "a_b": a_b,
            "tick_dt": dt,
            "u_max": self.U,
            "mass_range": self.spec.mass_range,
            "opposite_limit_fling_rad": K.guarantee_values(self._P, w_lo, w_hi)[5] if self.position else 0.0,
            "initial_set": (
                "|v toward each limit| <= sqrt(2 a_b (d - eps_d))" if self.position else "theta_dot <= v_d - eps_v"
            ),
            "identification": (f"energy balance (ID), exact under zero-order hold; slack {self.ID_REL:g} of the "
                               "energies for the plant's own integration error"),
            "assumptions": "the plant follows (59) under zero-order hold, mass in mass_range, no disturbance",
        }

    def reset(self) -> None:
        self._reset_solvers()
        K.reset_state(self._P, self._S, 0, *self.w_range0)

    # ---- the per-env state (kept in self._S for the compiled kernel; read here for tests and users)
    @property
    def w_lo(self) -> float:
        """Lower end of the identified interval of w = 1/m (1/kg)."""
        return float(self._S[0, K.W_LO])

    @property
    def w_hi(self) -> float:
        """Upper end of the identified interval of w = 1/m (1/kg)."""
        return float(self._S[0, K.W_HI])

    @property
    def a_b(self) -> float:
        """The braking deceleration a_b of (S1) for the current interval (rad/s^2)."""
        return float(self._S[0, K.A_B])

    @property
    def _prev(self):
        """(theta, theta_dot, T) of the last tick, or None (the identification restarts)."""
        S = self._S[0]
        return (float(S[K.PREV_TH]), float(S[K.PREV_OM]), float(S[K.PREV_T])) if S[K.HAS_PREV] else None

    def _set_interval(self, w_lo: float, w_hi: float) -> None:
        """Adopt [w_lo, w_hi] (1/kg) and the constants of the fast path that depend on it."""
        K.set_interval(self._P, self._S, 0, float(w_lo), float(w_hi))

    # ---- thin wrappers of the compiled functions (tests check them one by one)
    def _identify(self, th: float, om: float) -> None:
        K.identify(self._P, self._S, 0, float(th), float(om))

    def _accel_bound_inv(self, a_star: float, sig_sin: float, om0: float) -> float:
        """Largest sigma*T (N m) whose worst-case face acceleration A(T) of (S2) is <= a_star."""
        return K.accel_bound_inv(self._P, self._S, 0, float(a_star), float(sig_sin), float(om0))

    def _accel(self, t_f: float, sig_sin: float, om0: float) -> float:
        """A(T_f) of (S2): the worst-case face acceleration (rad/s^2) under sigma*T = t_f (N m)."""
        return K.accel(self._P, self._S, 0, float(t_f), float(sig_sin), float(om0))

    def _face_a_star(self, d0: float, v0: float) -> float:
        """Largest worst-case face acceleration A (rad/s^2) satisfying (S3) (i) and (ii)."""
        return K.face_a_star(self._P, self._S, 0, float(d0), float(v0))

    def _interval(self, th: float, om: float) -> tuple[float, float]:
        """Admissible torque interval [T_lo, T_hi] (N m) before the actuator box."""
        return K.interval(self._P, self._S, 0, float(th), float(om))

    def _inside(self, th: float, om: float) -> bool:
        """True if (theta, theta_dot) lies in the set the filter keeps invariant: h_s >= 0 of (S1) for
        both faces (position), theta_dot <= v_d - eps_v (velocity)."""
        return bool(K.inside(self._P, self._S, 0, float(th), float(om)))

    def _violation(self, t: float, th: float, om: float) -> float:
        """Exact worst-case violation (rad/s^2) of the tick conditions by torque t: max over the limits of
        A_f(t) - A*_f, A_f of (S2) over the whole mass interval and tick (<= 0: admissible)."""
        return K.violation(self._P, self._S, 0, float(t), float(th), float(om))

    def _least_violating(self, th: float, om: float, t_ref: float, t_lo: float, t_hi: float) -> float:
        """When no torque is admissible: the candidate with the least :meth:`_violation`."""
        return K.least_violating(self._P, self._S, 0, float(th), float(om), float(t_ref), float(t_lo), float(t_hi))

    # ---- the tick
    def filter_tick(self, q, dq, u_ref) -> tuple[float, ...]:
        th, om, t_ref = float(q[0]), float(dq[0]), float(u_ref[0])
        t, code = _tick(self._P, self._S, 0, th, om, t_ref)
        if code == _FAST:  # no torque in the box can bind this tick: the clipped reference, certified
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
        fallback = False
        if self.backend == "osqp" and (code == _CERTIFIED or code == _OUTSIDE):
            t_lo, t_hi = self._interval(th, om)
            t, fallback = self._solve_osqp(t_ref, max(t_lo, -self.U), min(t_hi, self.U))
        out = self._record((t_ref,), (t,), code == _CERTIFIED or code == _PROBED, fallback, (om,))
        self._S[0, K.PREV_T] = out[0]
        return out

    def free_ticks(self, q, dq, u_ref, n: int) -> int:
        """n if the reference torque, clipped to the actuator box, is admissible at each of the next n
        ticks whatever the state does meanwhile (the env may then skip calling :meth:`filter_tick`;
        the ticks are accounted here), else 0.

        Over n ticks |theta_ddot| <= A = U w_hi + g/L for any torque, so every state reached has
        d >= d0 - |v0| T - A T^2 / 2 and |v| <= |v0| + A T (T = n dt); if the fast-path condition of
        :meth:`filter_tick` holds for that worst state (with the largest (S3) target,
        (1 - lam)^2 h_smooth / 4), every torque is admissible at every one of those ticks.
        """
        t_ref = u_ref[0]
        if not _free_ok(self._P, self._S, 0, float(q[0]), float(dq[0]), int(n)):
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
        self._S[0, K.HAS_PREV] = 0.0  # identification uses consecutive ticks only: restart after the skipped ones
        return n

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


class BatchSampledPendulumFilter(BatchFilter):
    """N pendulum filters of one spec in arrays (see :mod:`.batch`): :meth:`filter_batch` is one compiled
    loop over the envs calling the same per-env function as :meth:`SampledPendulumFilter.filter_tick`
    (:func:`.kernels_pendulum.tick`) and the same accounting, so its decisions, flags and counters equal N
    scalar filters' on the same inputs. Closed-form backend only.

    Settings and validation come from one :class:`SampledPendulumFilter` built with the same arguments
    (``template``); per env the state (identified interval of w = 1/m, previous tick) is a row of ``S``
    (shape (N, kernels_pendulum.N_STATE)).
    """

    formulation = "sampled"

    def __init__(self, spec: SafetySpec, n_envs: int, backend: str = "closed-form", **kw) -> None:
        super().__init__(spec, n_envs)
        if backend != "closed-form":
            raise InvalidParameterError(
                f"BatchSampledPendulumFilter: got backend={backend!r}; expected 'closed-form' (use "
                "make_batch_filter, which falls back to N scalar filters for the OSQP backend)."
            )
        self.backend = backend
        self.template = SampledPendulumFilter(spec, backend=backend, **kw)
        self.guarantee = self.template.guarantee
        self._P = self.template._P
        self._S0 = self.template._S[0].copy()
        self.S = np.tile(self._S0, (self.n_envs, 1))
        self._all_active = np.ones(self.n_envs, dtype=bool)
        self._new_stats()

    def _new_stats(self) -> None:
        self._stats = BatchStats.zeros(self.n_envs, 1)
        self._last_u = self._stats.last_u[:, 0]  # views the kernel writes into
        self._last_ref = self._stats.last_ref[:, 0]

    def reset(self, mask=None) -> None:
        """Forget the episode (identified interval, previous tick) of the envs where ``mask`` is True."""
        self.S[self._mask(mask)] = self._S0

    def _as_batch(self, x, name: str) -> np.ndarray:
        """x as a C-contiguous float64 (N, 1) array (:func:`.batch.check_batch` when it is not one already:
        it converts or raises naming the fix); finiteness is checked by :func:`.kernels_pendulum.all_finite`."""
        a = np.asarray(x, dtype=np.float64)
        if a.shape != (self.n_envs, 1) or not a.flags.c_contiguous:
            return check_batch(x, self.n_envs, 1, name)
        return a

    def _checked(self, q, dq, u_ref):
        q = self._as_batch(q, "q")
        dq = self._as_batch(dq, "dq")
        u_ref = self._as_batch(u_ref, "u_ref")
        if not K.all_finite(q, dq, u_ref):  # compiled scan (np.isfinite x3 costs ~6 us per call)
            for a, name in ((q, "q"), (dq, "dq"), (u_ref, "u_ref")):
                check_batch(a, self.n_envs, 1, name)  # raises, naming the env and the fix
        return q, dq, u_ref

    def filter_batch(self, q, dq, u_ref, active=None, mask=None) -> np.ndarray:
        """Torques (N m, shape (N, 1)) for states q, dq (rad, rad/s) and references u_ref (N m), each (N, 1).

        active (optional, (N,) bool; ``mask`` is the vector env's name for it): False for the envs inside a
        block of ticks granted by :meth:`free_ticks` (their clipped reference passes and nothing is counted
        again), as the scalar env's actuator loop skips ``filter_tick`` there."""
        if active is None:
            active = mask
        q, dq, u_ref = self._checked(q, dq, u_ref)
        if active is None:
            active = self._all_active
        else:
            active = np.ascontiguousarray(self._mask(active))
        st = self._stats
        out = np.empty((self.n_envs, 1))
        K.filter_batch(self._P, self.S, q, dq, u_ref, active, out, self.certified, self.intervened, st.ticks,
                       st.intervened, st.uncertified, st.peak_torque, st.peak_command, self._last_u, self._last_ref)
        return out

    def free_ticks(self, q, dq, u_ref, n: int) -> np.ndarray:
        """Per env, :meth:`SampledPendulumFilter.free_ticks`: n where the clipped reference is admissible at
        each of the next n ticks whatever the state does (those ticks are counted now; pass
        ``active = tick >= granted`` to :meth:`filter_batch` for them), else 0. Shape (N,), int64."""
        if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < 1:
            raise InvalidParameterError(f"free_ticks: got n={n!r}; expected a positive integer (ticks per step).")
        q, dq, u_ref = self._checked(q, dq, u_ref)
        st = self._stats
        granted = np.zeros(self.n_envs, dtype=np.int64)
        K.free_batch(self._P, self.S, q, dq, u_ref, int(n), granted, st.ticks, st.intervened, st.peak_torque,
                     self._last_u, self._last_ref)
        return granted

    def free_ticks_batch(self, q, dq, u_ref, n: int) -> np.ndarray:
        """:meth:`free_ticks` under the name the vector env's actuator loop looks for
        (:mod:`safe_energy_gym.envs.vector`)."""
        return self.free_ticks(q, dq, u_ref, n)

    def kernel_arrays(self) -> tuple:
        """The arrays :func:`.kernels_pendulum.filter_batch` reads and writes, in its argument order after
        the inputs: (P, S, certified, intervened, ticks, intervened ticks, uncertified, peak_torque,
        peak_command, last_u, last_ref) (live: a compiled caller that runs whole agent steps, e.g.
        :func:`safe_energy_gym.envs.vector_kernels.pendulum_fused_step`, updates this filter through them;
        fetch them again after :meth:`pop_stats`, which starts new counters)."""
        st = self._stats
        return (self._P, self.S, self.certified, self.intervened, st.ticks, st.intervened, st.uncertified,
                st.peak_torque, st.peak_command, self._last_u, self._last_ref)

    def pop_stats(self) -> BatchStats:
        """Per-env counters since the last call (as :meth:`SafetyFilter.pop_stats`, env by env)."""
        st = self._stats
        np.maximum(st.peak_command, st.peak_torque, out=st.peak_command)
        self._new_stats()
        return st

    @property
    def mass_intervals(self) -> np.ndarray:
        """The identified mass interval per env (kg), shape (N, 2): each contains that env's true mass."""
        return np.column_stack([1.0 / self.S[:, K.W_HI], 1.0 / self.S[:, K.W_LO]])


def batch_kernel(spec: SafetySpec, n_envs: int, backend: str = "closed-form", **kw):
    """Factory for :data:`.batch.BATCH_KERNELS` ``["sampled"]``: the compiled batch filter when the spec's
    sampled filter is :class:`SampledPendulumFilter` with the closed-form backend, else None."""
    from .sampled import sampled_filter_class

    if backend != "closed-form" or sampled_filter_class(spec) is not SampledPendulumFilter:
        return None
    return BatchSampledPendulumFilter(spec, n_envs, backend=backend, **kw)


if batch_kernel not in BATCH_KERNELS.setdefault("sampled", []):
    BATCH_KERNELS["sampled"].append(batch_kernel)
