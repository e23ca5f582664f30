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
_FAST, _CERTIFIED, _OUTSIDE = K.FAST, K.SLOW_CERTIFIED, K.SLOW_OUTSIDE


class SampledPendulumFilter(SafetyFilter):
    """Sampled-data filter for :class:`~safe_energy_gym.models.Pendulum` (see module docstring).

    spec: the robot (tick_dt s, u_max N m, mass_range kg). kappa in (0, 1): share of the braking
    authority used by the barrier. lam in (0, 1], h_smooth (rad): decay rate of (S3) near the limit and
    the distance over which it rises to 1 (no restriction far from the limit). eps_d (rad), eps_v (rad/s):
    margins to the limit. identify: narrow the mass interval online.
    """

    formulation = "sampled"
    #: relative slack of the identification for the plant's own integration error (see
    #: :func:`.kernels_pendulum.identify`)
    ID_REL = 1e-6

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
        self._P = K.settings_vector(
            self.dt, self.U, self.gl, self.eps_d, self.eps_v, lam, h_smooth, self.kappa,
            self.lower if self.position else 0.0, self.upper if self.position else 0.0,
            math.inf if self.position else self.v_max, self.position, self.identify, self._target_max,
            self.ID_REL)
        self._S = np.zeros(K.N_STATE)
        self.reset()
        self.guarantee = self._check_guarantee()
        self._check_guarantee_config()

    # ---- guarantee bookkeeping ----
    def _braking(self, w_lo: float, w_hi: float) -> float:
        """a_b (rad/s^2): kappa (U w_lo - g/L), or 0 if the actuator cannot out-brake gravity."""
        return K.braking(self._P, float(w_lo))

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
        K.reset_state(self._P, self._S, *self.w_range0)

    # ---- the per-env state (kept in self._S for the compiled kernel; read here for tests and users)
    @property
    def w_lo(self) -> float:
        """Lower end of the identified interval of w = 1/m (1/kg)."""
        return float(self._S[K.W_LO])

    @property
    def w_hi(self) -> float:
        """Upper end of the identified interval of w = 1/m (1/kg)."""
        return float(self._S[K.W_HI])

    @property
    def a_b(self) -> float:
        """The braking deceleration a_b of (S1) for the current interval (rad/s^2)."""
        return float(self._S[K.A_B])

    @property
    def _prev(self):
        """(theta, theta_dot, T) of the last tick, or None (the identification restarts)."""
        S = self._S
        return (float(S[K.PREV_TH]), float(S[K.PREV_OM]), float(S[K.PREV_T])) if S[K.HAS_PREV] else None

    def _set_interval(self, w_lo: float, w_hi: float) -> None:
        """Adopt [w_lo, w_hi] (1/kg) and the constants of the fast path that depend on it."""
        K.set_interval(self._P, self._S, float(w_lo), float(w_hi))

    # ---- thin wrappers of the compiled functions (tests check them one by one)
    def _identify(self, th: float, om: float) -> None:
        K.identify(self._P, self._S, float(th), float(om))

    def _accel_bound_inv(self, a_star: float, sig_sin: float, om0: float) -> float:
        """Largest sigma*T (N m) whose worst-case face acceleration A(T) of (S2) is <= a_star."""
        return K.accel_bound_inv(self._P, self._S, float(a_star), float(sig_sin), float(om0))

    def _accel(self, t_f: float, sig_sin: float, om0: float) -> float:
        """A(T_f) of (S2): the worst-case face acceleration (rad/s^2) under sigma*T = t_f (N m)."""
        return K.accel(self._P, self._S, float(t_f), float(sig_sin), float(om0))

    def _face_a_star(self, d0: float, v0: float) -> float:
        """Largest worst-case face acceleration A (rad/s^2) satisfying (S3) (i) and (ii)."""
        return K.face_a_star(self._P, self._S, float(d0), float(v0))

    def _interval(self, th: float, om: float) -> tuple[float, float]:
        """Admissible torque interval [T_lo, T_hi] (N m) before the actuator box."""
        return K.interval(self._P, self._S, float(th), float(om))

    def _inside(self, th: float, om: float) -> bool:
        """True if (theta, theta_dot) lies in the set the filter keeps invariant: h_s >= 0 of (S1) for
        both faces (position), theta_dot <= v_d - eps_v (velocity)."""
        return bool(K.inside(self._P, self._S, float(th), float(om)))

    def _violation(self, t: float, th: float, om: float) -> float:
        """Exact worst-case violation (rad/s^2) of the tick conditions by torque t: max over the limits of
        A_f(t) - A*_f, A_f of (S2) over the whole mass interval and tick (<= 0: admissible)."""
        return K.violation(self._P, self._S, float(t), float(th), float(om))

    def _least_violating(self, th: float, om: float, t_ref: float, t_lo: float, t_hi: float) -> float:
        """When no torque is admissible: the candidate with the least :meth:`_violation`."""
        return K.least_violating(self._P, self._S, float(th), float(om), float(t_ref), float(t_lo), float(t_hi))

    # ---- the tick
    def filter_tick(self, q, dq, u_ref) -> tuple[float, ...]:
        th, om, t_ref = float(q[0]), float(dq[0]), float(u_ref[0])
        t, code = _tick(self._P, self._S, th, om, t_ref)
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
        out = self._record((t_ref,), (t,), code == _CERTIFIED, fallback, (om,))
        self._S[K.PREV_T] = out[0]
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
        if not _free_ok(self._P, self._S, float(q[0]), float(dq[0]), int(n)):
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
        self._S[K.HAS_PREV] = 0.0  # identification uses consecutive ticks only: restart after the skipped ones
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
        self._S0 = self.template._S.copy()
        self.S = np.tile(self._S0, (self.n_envs, 1))
        self._stats = BatchStats.zeros(self.n_envs, 1)
        self._out = np.empty((self.n_envs, 1))

    def reset(self, mask=None) -> None:
        """Forget the episode (identified interval, previous tick) of the envs where ``mask`` is True."""
        self.S[self._mask(mask)] = self._S0

    def filter_batch(self, q, dq, u_ref) -> np.ndarray:
        """Torques (N m, shape (N, 1)) for states q, dq (rad, rad/s) and references u_ref (N m), each (N, 1)."""
        N = self.n_envs
        q = check_batch(q, N, 1, "q")
        dq = check_batch(dq, N, 1, "dq")
        u_ref = check_batch(u_ref, N, 1, "u_ref")
        st = self._stats
        out = np.empty((N, 1))
        K.filter_batch(self._P, self.S, q, dq, u_ref, out, self.certified, self.intervened, st.ticks,
                       st.intervened, st.uncertified, st.peak_torque, st.peak_command, st.last_u[:, 0],
                       st.last_ref[:, 0])
        return out

    def pop_stats(self) -> BatchStats:
        """Per-env counters since the last call (as :meth:`SafetyFilter.pop_stats`, env by env)."""
        st = self._stats
        np.maximum(st.peak_command, st.peak_torque, out=st.peak_command)
        self._stats = BatchStats.zeros(self.n_envs, 1)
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


BATCH_KERNELS.setdefault("sampled", []).append(batch_kernel)
