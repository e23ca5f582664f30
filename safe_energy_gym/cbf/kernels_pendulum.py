"""Compiled per-tick decision of the pendulum's sampled-data filter (one copy of the math, numba ``njit``).

The math is documented in :mod:`.sampled_pendulum` (equations (S1)-(S3) and (59)); these functions are the
only implementation of it. :class:`~.sampled_pendulum.SampledPendulumFilter` calls :func:`tick` once per
tick (N = 1) and :class:`~.sampled_pendulum.BatchSampledPendulumFilter` calls :func:`filter_batch`, an
njit loop over the envs calling the same :func:`tick` (and counting each tick as the scalar filter does).

Data layout (all float64):

- settings ``P`` (shape (N_SETTINGS,)), shared by every env: indices ``DT`` (s), ``U`` (N m), ``GL`` (g/L,
  rad/s^2), ``EPS_D`` (rad), ``EPS_V`` (rad/s), ``LAM``, ``H_SMOOTH`` (rad), ``KAPPA``, ``LOWER``, ``UPPER``
  (rad), ``V_MAX`` (rad/s), ``POSITION`` (1.0: position limits, 0.0: velocity limit), ``IDENTIFY`` (1.0/0.0),
  ``TARGET_MAX`` (rad, the largest (S3) target, (1 - lam)^2 h_smooth / 4), ``ID_REL`` (relative slack of
  the identification, see :func:`identify`), ``SPAN`` (rad, upper - lower), ``PROBE`` (1.0: probe while
  the interval is not yet proven, see :func:`probe_torque`);
- per-env state ``S`` (shape (N, N_STATE); every per-env function takes ``S`` and the env's row ``i``): ``W_LO``, ``W_HI`` (1/kg, the identified interval of
  w = 1/m), ``A_B`` (rad/s^2), ``A_ABS_DT`` (rad/s, bound on |delta theta_dot| in a tick), ``INV_2AB``
  (1 / (2 a_b), s^2/rad), ``LEARNING`` (1.0 while the interval is wider than 0.01 %), ``HAS_PREV`` and
  ``PREV_TH``, ``PREV_OM``, ``PREV_T`` (the last tick's state and held torque, for the identification).

The per-env helpers of the common path (:func:`tick`, :func:`free_ok`, the fast path and its faces, the
clips) are compiled with ``inline="always"``: numba inlines them into the batch loops at the IR level (the
same floating-point operations; no call passing the ``P`` and ``S`` arrays per env, which costs tens of ns
here). The slow path (:func:`decide_slow`, the identification, the probe) stays a call: inlining it too
made the loops slower.

Python's ``max``/``min`` keep the first argument unless the second is strictly larger/smaller; the
helpers :func:`_pmax` / :func:`_pmin` do the same, so NaN propagates exactly as in the Python reference.
"""

from __future__ import annotations

import math

import numpy as np

from ._jit import njit
from .braking import decay_target, max_face_acceleration

# ---- settings P
(DT, U, GL, EPS_D, EPS_V, LAM, H_SMOOTH, KAPPA, LOWER, UPPER, V_MAX, POSITION, IDENTIFY, TARGET_MAX, ID_REL,
 SPAN, PROBE) = range(17)
N_SETTINGS = 17
# ---- per-env state S
W_LO, W_HI, A_B, A_ABS_DT, INV_2AB, LEARNING, HAS_PREV, PREV_TH, PREV_OM, PREV_T, PROVEN = range(11)
N_STATE = 11

#: codes returned by :func:`tick`: the fast path (every torque admissible), a projected certified tick, a
#: projected tick that started outside the invariant set, an infeasible tick (least-violating torque),
#: a tick whose float math broke down, a certified probe tick (see :func:`probe_torque`)
FAST, SLOW_CERTIFIED, SLOW_OUTSIDE, INFEASIBLE, BROKE_DOWN, PROBED = range(6)


@njit(inline="always")
def _pmax(a: float, b: float) -> float:
    """Python's max(a, b): a unless b > a."""
    return b if b > a else a


@njit(inline="always")
def _pmin(a: float, b: float) -> float:
    """Python's min(a, b): a unless b < a."""
    return b if b < a else a


@njit(inline="always")
def clip_box(t: float, u: float) -> float:
    """t clipped to [-u, u] (N m); NaN stays NaN only if it was NaN."""
    return t if -u <= t <= u else (u if t > u else -u)


@njit
def braking(P, w_lo: float) -> float:
    """a_b (rad/s^2) of (S1): kappa (U w_lo - g/L), or 0 if the actuator cannot out-brake gravity."""
    return _pmax(0.0, P[KAPPA] * (P[U] * w_lo - P[GL]))


@njit
def set_interval(P, S, i, w_lo: float, w_hi: float) -> None:
    """Adopt [w_lo, w_hi] (1/kg) and the constants of the fast path that depend on it."""
    S[i, W_LO] = w_lo
    S[i, W_HI] = w_hi
    a_b = braking(P, w_lo)
    S[i, A_B] = a_b
    S[i, A_ABS_DT] = (P[U] * w_hi + P[GL]) * P[DT]
    S[i, INV_2AB] = 1.0 / (2.0 * a_b) if a_b > 0.0 else math.inf
    S[i, LEARNING] = 1.0 if (P[IDENTIFY] != 0.0 and w_hi > w_lo * 1.0001) else 0.0
    S[i, PROVEN] = 1.0 if guarantee_values(P, w_lo, w_hi)[0] else 0.0


@njit
def guarantee_values(P, w_lo: float, w_hi: float):
    """The recursive-feasibility conditions of :mod:`.sampled_pendulum` for the interval [w_lo, w_hi]
    (1/kg). Returns (all hold, k, a_b, e_max, brake, fling):

    - torque_monotone: w_lo > k = g w_hi dt^2 / (2 L) (A(T) of (S2) grows with T);
    - braking_authority: brake = U (w_lo - k) - g/L - e_max >= a_b (position; > 0 for the velocity
      limit), e_max = (g/L) (v_cap dt + (U w_hi + g/L) dt^2 / 2) the gravity drift over a tick at the
      largest speed h_s >= 0 allows, v_cap = sqrt(2 a_b span);
    - no_fling: fling = A dt^2 + (A dt)^2 / (2 a_b) <= span / 2, A = U w_hi + g/L (one braking tick cannot
      fling the pendulum past the opposite limit);
    - positive_a_b: a_b > 0.
    """
    dt = P[DT]
    gl = P[GL]
    u = P[U]
    k = 0.5 * gl * w_hi * dt * dt
    a_b = braking(P, w_lo)
    position = P[POSITION] != 0.0
    v_cap = math.sqrt(2.0 * a_b * P[SPAN]) if position else 0.0
    e_max = gl * (v_cap * dt + 0.5 * (u * w_hi + gl) * dt * dt)
    a_dt = (u * w_hi + gl) * dt
    fling = a_dt * dt + a_dt * a_dt / (2.0 * a_b) if a_b > 0.0 else math.inf
    brake = u * (w_lo - k) - gl - e_max
    if position:
        ok = w_lo > k and brake >= a_b and fling <= 0.5 * P[SPAN] and a_b > 0.0
    else:
        ok = w_lo > k and brake > 0.0
    return ok, k, a_b, e_max, brake, fling


@njit
def reset_state(P, S, i, w_lo: float, w_hi: float) -> None:
    """Start an episode: the declared interval, no previous tick."""
    set_interval(P, S, i, w_lo, w_hi)
    S[i, HAS_PREV] = 0.0
    S[i, PREV_TH] = 0.0
    S[i, PREV_OM] = 0.0
    S[i, PREV_T] = 0.0


@njit
def identify(P, S, i, th: float, om: float) -> None:
    """Narrow [w_lo, w_hi] from the last tick (state th0, om0, torque T held) to this state (th, om).

    Energy balance of (59), exact under zero-order hold (notes section 4): with
    E = theta_dot^2 / 2 + (g/L) cos(theta) (energy per unit inertia), d/dt (E / w) = T theta_dot, so over
    the tick

        w T (theta1 - theta0) = E1 - E0                                                        (ID)

    with no integration error and from tick-boundary measurements alone, at any tick rate. Hence w lies
    in [(dE - e) / W, (dE + e) / W], W = T (theta1 - theta0) (ends swapped when W < 0), with the slack
    e = 1e-12 + ID_REL (|E0| + |E1| + |W| w_hi) for rounding and the plant's own integration error (a
    simulated plant is not exactly (59): the env's RK4 with one step per tick departs from (ID) by up to
    1.6e-5 of these terms at 50 Hz, 6e-8 at 200 Hz, 1e-10 at 1 kHz, measured in adversarial episodes, and
    up to 3e-4 on ticks that turn more than 1.6 rad, which are therefore not used: ticks that turn more
    than 1 rad, 50 rad/s at 50 Hz, are skipped; (ID) itself holds at any speed). The result is intersected with the
    current interval (which therefore only shrinks); an empty intersection (the measurement left the model,
    e.g. an unmodelled disturbance) keeps the old interval.
    """
    th0 = S[i, PREV_TH]
    om0 = S[i, PREV_OM]
    T = S[i, PREV_T]
    gl = P[GL]
    w_lo = S[i, W_LO]
    w_hi = S[i, W_HI]
    turn = th - th0
    if not abs(turn) <= 1.0:  # over 1 rad in one tick the plant's own integrator is not trusted (NaN-safe)
        return
    work = T * turn  # the actuator's work over the tick per unit w (N m rad)
    if not abs(work) * w_lo > 1e-12:  # too little excitation to learn anything
        return
    e0 = 0.5 * om0 * om0 + gl * math.cos(th0)
    e1 = 0.5 * om * om + gl * math.cos(th)
    de = e1 - e0
    err = 1e-12 + P[ID_REL] * (abs(e0) + abs(e1) + abs(work) * w_hi)
    lo = (de - err) / work
    hi = (de + err) / work
    if lo > hi:
        lo, hi = hi, lo
    new_lo = _pmax(w_lo, lo)
    new_hi = _pmin(w_hi, hi)
    if new_lo <= new_hi and (new_lo > w_lo or new_hi < w_hi):
        set_interval(P, S, i, new_lo, new_hi)


@njit(inline="always")
def accel_s(dt: float, gl: float, w_lo: float, w_hi: float, t_f: float, sig_sin: float, om0: float) -> float:
    """A(T_f) of (S2): worst-case face acceleration (rad/s^2) under sigma*T = t_f (N m), for w = 1/m in
    [w_lo, w_hi] (1/kg), tick dt (s), g/L = gl (rad/s^2). Scalars only."""
    w = w_hi if t_f >= 0.0 else w_lo
    delta = abs(om0) * dt + 0.5 * (abs(t_f) * w_hi + gl) * dt * dt
    return t_f * w + gl * _pmin(1.0, sig_sin + delta)


@njit(inline="always")
def accel(P, S, i, t_f: float, sig_sin: float, om0: float) -> float:
    """:func:`accel_s` for env i's interval."""
    return accel_s(P[DT], P[GL], S[i, W_LO], S[i, W_HI], t_f, sig_sin, om0)


@njit
def accel_bound_inv_s(dt: float, gl: float, w_lo: float, w_hi: float, a_star: float, sig_sin: float,
                      om0: float) -> float:
    """Largest sigma*T (N m) whose A(T) of (S2) is <= a_star (A is continuous, increasing and piecewise
    linear in T: inverted piece by piece). NaN if a denominator vanishes (torque_monotone fails)."""
    if a_star == -math.inf:
        return -math.inf
    base = sig_sin + abs(om0) * dt + 0.5 * gl * dt * dt
    kk = 0.5 * w_hi * dt * dt
    pos = a_star >= gl * _pmin(1.0, base)
    if pos:
        w, sgn = w_hi, 1.0
    else:
        w, sgn = w_lo, -1.0
    den = w + sgn * gl * kk
    if den == 0.0:
        return math.nan
    t = (a_star - gl * base) / den
    if base + kk * abs(t) > 1.0:
        t = (a_star - gl) / w
    return t


@njit
def accel_bound_inv(P, S, i, a_star: float, sig_sin: float, om0: float) -> float:
    """:func:`accel_bound_inv_s` for env i's interval."""
    return accel_bound_inv_s(P[DT], P[GL], S[i, W_LO], S[i, W_HI], a_star, sig_sin, om0)


@njit
def face_a_star(P, S, i, d0: float, v0: float) -> float:
    """Largest worst-case face acceleration A (rad/s^2) satisfying (S3) (i) and (ii)."""
    return max_face_acceleration(d0, v0, P[DT], S[i, A_B], P[EPS_D], P[LAM], P[H_SMOOTH])


@njit
def interval(P, S, i, th: float, om: float):
    """Admissible torque interval (T_lo, T_hi) (N m) before the actuator box (the arrays are read once;
    the helpers take scalars)."""
    s = math.sin(th)
    dt = P[DT]
    gl = P[GL]
    w_lo = S[i, W_LO]
    w_hi = S[i, W_HI]
    if P[POSITION] != 0.0:
        a_b = S[i, A_B]
        eps = P[EPS_D]
        lam = P[LAM]
        h_smooth = P[H_SMOOTH]
        t_hi = accel_bound_inv_s(dt, gl, w_lo, w_hi, max_face_acceleration(P[UPPER] - th, om, dt, a_b, eps, lam, h_smooth),
                                 s, om)
        t_lo = -accel_bound_inv_s(dt, gl, w_lo, w_hi, max_face_acceleration(th - P[LOWER], -om, dt, a_b, eps, lam, h_smooth),
                                  -s, om)
    else:
        a_star = (P[V_MAX] - P[EPS_V] - om) / dt
        t_hi = accel_bound_inv_s(dt, gl, w_lo, w_hi, a_star, s, om)
        t_lo = -math.inf
    return t_lo, t_hi


@njit(inline="always")
def inside_s(position: bool, inv: float, eps: float, upper: float, lower: float, v_max: float, eps_v: float,
             th: float, om: float) -> bool:
    """True if (theta, theta_dot) lies in the invariant set: h_s >= 0 of (S1) for both faces (position;
    inv = 1 / (2 a_b)), theta_dot <= v_d - eps_v (velocity). Scalars only."""
    if not position:
        return om <= v_max - eps_v
    d = upper - th
    if not d - eps - (om * om * inv if om > 0.0 else 0.0) >= 0.0:
        return False
    d = th - lower
    v = -om
    return d - eps - (v * v * inv if v > 0.0 else 0.0) >= 0.0


@njit(inline="always")
def inside(P, S, i, th: float, om: float) -> bool:
    """:func:`inside_s` for env i."""
    return inside_s(P[POSITION] != 0.0, S[i, INV_2AB], P[EPS_D], P[UPPER], P[LOWER], P[V_MAX], P[EPS_V], th, om)


@njit
def violation(P, S, i, t: float, th: float, om: float) -> float:
    """Exact worst-case violation (rad/s^2) of the tick conditions by torque t (<= 0: admissible)."""
    s = math.sin(th)
    big = 1e300  # keeps "no authority" (A* = -inf) comparable between candidates
    if P[POSITION] != 0.0:
        up = accel(P, S, i, t, s, om) - _pmax(face_a_star(P, S, i, P[UPPER] - th, om), -big)
        low = accel(P, S, i, -t, -s, om) - _pmax(face_a_star(P, S, i, th - P[LOWER], -om), -big)
        return _pmax(up, low)
    return accel(P, S, i, t, s, om) - _pmax((P[V_MAX] - P[EPS_V] - om) / P[DT], -big)


@njit
def least_violating(P, S, i, th: float, om: float, t_ref: float, t_lo: float, t_hi: float) -> float:
    """When no torque is admissible: among the interval's least-violating point, the agent's torque clipped
    to the box, zero and full braking either way, the one with the smallest :func:`violation` (ties: the
    earlier one)."""
    u = P[U]
    mid = -u if t_hi < -u else (u if t_lo > u else 0.5 * (t_lo + t_hi))
    best = mid
    best_v = math.inf
    cands = (mid, _pmin(_pmax(t_ref, -u), u), 0.0, -u, u)
    for t in cands:
        v = violation(P, S, i, t, th, om)
        if v < best_v:
            best = t
            best_v = v
    return best


@njit(inline="always")
def fast_face(d: float, v: float, drop: float, eps: float, inv: float, t_max: float, lam: float,
              h_smooth: float) -> bool:
    """One position face of the fast path: h_end >= d - eps - drop for every torque in the box, against
    the (S3) target of this tick's h_s = d - eps - v_+^2 inv (scalars only: no array is passed per call).
    decay_target <= t_max = (1 - lam)^2 h_smooth / 4, so d - eps - drop >= t_max passes without it."""
    x = d - eps - drop
    if x >= t_max:
        return True
    h0 = d - eps - (v * v * inv if v > 0.0 else 0.0)
    return x >= decay_target(h0, lam, h_smooth)  # NaN-safe


@njit(inline="always")
def fast_path(position: bool, a_abs_dt: float, inv: float, dt: float, eps: float, upper: float, lower: float,
              t_max: float, lam: float, h_smooth: float, v_max: float, eps_v: float, th: float, om: float) -> bool:
    """True if no torque in the box can make a constraint bind within this tick (the worst acceleration
    |theta_ddot| <= U w_hi + g/L, a_abs_dt = (U w_hi + g/L) dt, for every face): then nothing is projected
    and the tick is certified. Scalars only: passing arrays to a compiled callee costs ~10 ns per call."""
    if not position:
        return om + a_abs_dt <= v_max - eps_v
    vv = (om if om > 0.0 else -om) + a_abs_dt
    drop = vv * dt + vv * vv * inv
    return (fast_face(upper - th, om, drop, eps, inv, t_max, lam, h_smooth)
            and fast_face(th - lower, -om, drop, eps, inv, t_max, lam, h_smooth))


@njit(inline="always")
def free_ok(P, S, i, th: float, om: float, n: int) -> bool:
    """True if the clipped reference is admissible at each of the next n ticks whatever the state does
    (see :meth:`~.sampled_pendulum.SampledPendulumFilter.free_ticks`)."""
    dt = P[DT]
    a_abs = S[i, A_ABS_DT] / dt
    horizon = n * dt
    av = om if om > 0.0 else -om
    vv = av + a_abs * (horizon + dt)
    if P[POSITION] != 0.0:
        d = _pmin(P[UPPER] - th, th - P[LOWER]) - av * horizon - 0.5 * a_abs * horizon * horizon
        return d - P[EPS_D] - vv * dt - vv * vv * S[i, INV_2AB] >= P[TARGET_MAX]
    return om + a_abs * (horizon + dt) <= P[V_MAX] - P[EPS_V]


@njit
def decide_slow(P, S, i, th: float, om: float, t_ref: float):
    """The projected torque (N m) when the fast path does not hold, and its code."""
    u = P[U]
    t_lo, t_hi = interval(P, S, i, th, om)
    if t_lo != t_lo or t_hi != t_hi:  # the float math broke down (a vanishing denominator)
        return (-u if om > 0.0 else (u if om < 0.0 else 0.0)), BROKE_DOWN
    lo = _pmax(t_lo, -u)
    hi = _pmin(t_hi, u)
    if lo <= hi:
        t = _pmin(_pmax(t_ref, lo), hi)
        ok = inside_s(P[POSITION] != 0.0, S[i, INV_2AB], P[EPS_D], P[UPPER], P[LOWER], P[V_MAX], P[EPS_V], th, om)
        return t, (SLOW_CERTIFIED if ok else SLOW_OUTSIDE)
    return least_violating(P, S, i, th, om, t_ref, t_lo, t_hi), INFEASIBLE


@njit
def probe_torque(P, S, i, th: float, om: float, fast: bool) -> float:
    """A certified probe (notes section 5), used while the identified interval does not yet satisfy the
    conditions of :func:`guarantee_values` (at low tick rates the declared interval does not): the torque of
    largest magnitude (up to U) that is admissible this tick, pushing away from the nearer position limit
    (toward lower speed for the velocity limit). It makes the next tick's energy balance (ID) informative,
    so the interval narrows before the pendulum needs braking. Returns it (N m)."""
    u = P[U]
    if P[POSITION] != 0.0:
        t = -u if th > 0.0 else u
    else:
        t = -u
    if fast:
        return t
    t_lo, t_hi = interval(P, S, i, th, om)
    return _pmin(_pmax(t, _pmax(t_lo, -u)), _pmin(t_hi, u))


@njit(inline="always")
def applied(t: float, u: float, om: float) -> float:
    """The torque that reaches the plant (:meth:`~.base.SafetyFilter._record`): t if inside [-u, u], the
    box end if beyond, the joint brake -u sign(om) if NaN."""
    if -u <= t <= u:
        return t
    if t != t:
        return -u if om > 0.0 else (u if om < 0.0 else 0.0)
    return u if t > u else -u


@njit(inline="always")
def tick(P, S, i, th: float, om: float, t_ref: float):
    """One tick of env i: identification from its previous tick (while learning), then the decision
    (:func:`fast_path`, else :func:`decide_slow`), then (while the interval is not proven) a probe (:func:`probe_torque`); the applied torque is
    remembered for the next identification. Returns (torque, code). The fast path's helpers take scalars
    only (passing arrays to a compiled callee costs ~10 ns each)."""
    if S[i, LEARNING] != 0.0:
        if S[i, HAS_PREV] != 0.0:
            identify(P, S, i, th, om)
    u = P[U]
    if fast_path(P[POSITION] != 0.0, S[i, A_ABS_DT], S[i, INV_2AB], P[DT], P[EPS_D], P[UPPER], P[LOWER],
                 P[TARGET_MAX], P[LAM], P[H_SMOOTH], P[V_MAX], P[EPS_V], th, om):
        t = clip_box(t_ref, u)
        code = FAST
    else:
        t, code = decide_slow(P, S, i, th, om, t_ref)
    if S[i, LEARNING] != 0.0 and S[i, PROVEN] == 0.0 and P[PROBE] != 0.0 and (code == FAST or code == SLOW_CERTIFIED):
        t_p = probe_torque(P, S, i, th, om, code == FAST)
        if abs(t) < abs(t_p):
            t = t_p
            code = PROBED
    S[i, HAS_PREV] = 1.0
    S[i, PREV_TH] = th
    S[i, PREV_OM] = om
    S[i, PREV_T] = applied(t, u, om)
    return t, code


@njit
def all_finite(q, dq, u_ref) -> bool:
    """True if every entry of the three (N, 1) arrays is finite."""
    for i in range(q.shape[0]):
        if not (math.isfinite(q[i, 0]) and math.isfinite(dq[i, 0]) and math.isfinite(u_ref[i, 0])):
            return False
    return True


@njit
def free_batch(P, S, q, dq, u_ref, n, granted, ticks, intervened, peak_torque, last_u, last_ref) -> None:
    """Per env, :meth:`~.sampled_pendulum.SampledPendulumFilter.free_ticks`: granted[i] = n if the clipped
    reference is admissible at each of the next n ticks (:func:`free_ok`; those ticks are counted here and
    the identification restarts after them), else 0."""
    u = P[U]
    for i in range(q.shape[0]):
        if not free_ok(P, S, i, q[i, 0], dq[i, 0], n):
            granted[i] = 0
            continue
        t_ref = u_ref[i, 0]
        t = clip_box(t_ref, u)
        ticks[i] += n
        if t != t_ref:
            intervened[i] += n
        a = t if t >= 0.0 else -t
        if a > peak_torque[i]:
            peak_torque[i] = a
        last_u[i] = t
        last_ref[i] = t_ref
        S[i, HAS_PREV] = 0.0
        granted[i] = n


@njit
def filter_batch(P, S, q, dq, u_ref, active, out, certified, intervened_now, ticks, intervened, uncertified,
                 peak_torque, peak_command, last_u, last_ref) -> None:
    """All N envs' ticks (q, dq, u_ref, out: (N, 1)): :func:`tick`, then env i's tick counted exactly as
    the scalar filter counts it (its fast path, else :meth:`~.base.SafetyFilter._record`). Envs with
    active[i] False are in a block that :func:`free_batch` granted (already counted): their reference,
    clipped to the box, passes untouched, as in the scalar env's loop."""
    u = P[U]
    for i in range(q.shape[0]):
        th = q[i, 0]
        om = dq[i, 0]
        t_ref = u_ref[i, 0]
        if not active[i]:
            t = clip_box(t_ref, u)
            out[i, 0] = t
            certified[i] = True
            intervened_now[i] = t != t_ref
            continue
        t, code = tick(P, S, i, th, om, t_ref)
        ticks[i] += 1
        if code == FAST:
            changed = t != t_ref
            a = t if t >= 0.0 else -t
            if a > peak_torque[i]:
                peak_torque[i] = a
            certified[i] = True
        else:
            ok = code == SLOW_CERTIFIED or code == PROBED
            if not -u <= t <= u:
                ok = False
                if t != t:
                    peak_command[i] = math.inf
                elif abs(t) > peak_command[i]:
                    peak_command[i] = abs(t)
                t = applied(t, u, om)
            changed = not abs(t_ref - t) <= 1e-6 * (1.0 + abs(t_ref))
            if not ok:
                uncertified[i] += 1
            certified[i] = ok
            peak = abs(t)
            if peak > peak_torque[i]:
                peak_torque[i] = peak
            if peak > peak_command[i]:
                peak_command[i] = peak
        if changed:
            intervened[i] += 1
        intervened_now[i] = changed
        last_u[i] = t
        last_ref[i] = t_ref
        out[i, 0] = t


def settings_vector(dt: float, u: float, gl: float, eps_d: float, eps_v: float, lam: float, h_smooth: float,
                    kappa: float, lower: float, upper: float, v_max: float, position: bool, identify_: bool,
                    target_max: float, id_rel: float, span: float, probe: bool) -> np.ndarray:
    """The settings ``P`` (see the module docstring), shape (N_SETTINGS,)."""
    P = np.empty(N_SETTINGS)
    P[DT], P[U], P[GL], P[EPS_D], P[EPS_V], P[LAM], P[H_SMOOTH], P[KAPPA] = dt, u, gl, eps_d, eps_v, lam, h_smooth, kappa
    P[LOWER], P[UPPER], P[V_MAX] = lower, upper, v_max
    P[POSITION] = 1.0 if position else 0.0
    P[IDENTIFY] = 1.0 if identify_ else 0.0
    P[TARGET_MAX] = target_max
    P[ID_REL] = id_rel
    P[SPAN] = span
    P[PROBE] = 1.0 if probe else 0.0
    return P


__all__ = ["decide_slow", "fast_path", "free_batch", "filter_batch", "free_ok", "guarantee_values", "identify", "interval", "probe_torque",
           "reset_state", "set_interval", "settings_vector", "tick"]
