"""Compiled per-tick decision of the pendulum's sampled-data filter (one copy of the math, numba ``njit``).

The math is documented in :mod:`.sampled_pendulum` (equations (S1)-(S3) and (59)); these functions are the
only implementation of it. :class:`~.sampled_pendulum.SampledPendulumFilter` calls :func:`tick` once per
tick (N = 1) and :class:`~.sampled_pendulum.BatchSampledPendulumFilter` calls :func:`filter_batch`, an
njit loop over the envs calling the same :func:`tick` and :func:`account`.

Data layout (all float64):

- settings ``P`` (shape (N_SETTINGS,)), shared by every env: indices ``DT`` (s), ``U`` (N m), ``GL`` (g/L,
  rad/s^2), ``EPS_D`` (rad), ``EPS_V`` (rad/s), ``LAM``, ``H_SMOOTH`` (rad), ``KAPPA``, ``LOWER``, ``UPPER``
  (rad), ``V_MAX`` (rad/s), ``POSITION`` (1.0: position limits, 0.0: velocity limit), ``IDENTIFY`` (1.0/0.0),
  ``TARGET_MAX`` (rad, the largest (S3) target, (1 - lam)^2 h_smooth / 4), ``ID_REL`` (relative slack of
  the identification, see :func:`identify`);
- per-env state ``S`` (shape (N_STATE,) per env): ``W_LO``, ``W_HI`` (1/kg, the identified interval of
  w = 1/m), ``A_B`` (rad/s^2), ``A_ABS_DT`` (rad/s, bound on |delta theta_dot| in a tick), ``INV_2AB``
  (1 / (2 a_b), s^2/rad), ``LEARNING`` (1.0 while the interval is wider than 0.01 %), ``HAS_PREV`` and
  ``PREV_TH``, ``PREV_OM``, ``PREV_T`` (the last tick's state and held torque, for the identification).

Python's ``max``/``min`` keep the first argument unless the second is strictly larger/smaller; the
helpers :func:`_pmax` / :func:`_pmin` do the same, so NaN propagates exactly as in the Python reference.
"""

from __future__ import annotations

import math

import numpy as np

from ._jit import njit
from .braking import decay_target, max_face_acceleration

# ---- settings P
DT, U, GL, EPS_D, EPS_V, LAM, H_SMOOTH, KAPPA, LOWER, UPPER, V_MAX, POSITION, IDENTIFY, TARGET_MAX, ID_REL = range(15)
N_SETTINGS = 15
# ---- per-env state S
W_LO, W_HI, A_B, A_ABS_DT, INV_2AB, LEARNING, HAS_PREV, PREV_TH, PREV_OM, PREV_T = range(10)
N_STATE = 10

#: codes returned by :func:`tick`
FAST, SLOW_CERTIFIED, SLOW_OUTSIDE, INFEASIBLE, BROKE_DOWN = range(5)


@njit
def _pmax(a: float, b: float) -> float:
    """Python's max(a, b): a unless b > a."""
    return b if b > a else a


@njit
def _pmin(a: float, b: float) -> float:
    """Python's min(a, b): a unless b < a."""
    return b if b < a else a


@njit
def clip_box(t: float, u: float) -> float:
    """t clipped to [-u, u] (N m); NaN stays NaN only if it was NaN."""
    return t if -u <= t <= u else (u if t > u else -u)


@njit
def braking(P, w_lo: float) -> float:
    """a_b (rad/s^2) of (S1): kappa (U w_lo - g/L), or 0 if the actuator cannot out-brake gravity."""
    return _pmax(0.0, P[KAPPA] * (P[U] * w_lo - P[GL]))


@njit
def set_interval(P, S, w_lo: float, w_hi: float) -> None:
    """Adopt [w_lo, w_hi] (1/kg) and the constants of the fast path that depend on it."""
    S[W_LO] = w_lo
    S[W_HI] = w_hi
    a_b = braking(P, w_lo)
    S[A_B] = a_b
    S[A_ABS_DT] = (P[U] * w_hi + P[GL]) * P[DT]
    S[INV_2AB] = 1.0 / (2.0 * a_b) if a_b > 0.0 else math.inf
    S[LEARNING] = 1.0 if (P[IDENTIFY] != 0.0 and w_hi > w_lo * 1.0001) else 0.0


@njit
def reset_state(P, S, w_lo: float, w_hi: float) -> None:
    """Start an episode: the declared interval, no previous tick."""
    set_interval(P, S, w_lo, w_hi)
    S[HAS_PREV] = 0.0
    S[PREV_TH] = 0.0
    S[PREV_OM] = 0.0
    S[PREV_T] = 0.0


@njit
def identify(P, S, th: float, om: float) -> None:
    """Narrow [w_lo, w_hi] from the last tick (state th0, om0, torque T held) to this state (th, om).

    Over a tick with torque T, Delta v = T w dt + (g/L) int sin(theta) dt, and
    |int sin(theta) - int sin(theta0 + v0 t)| <= abar dt^3 / 6 with abar = |T| w_hi + g/L (plus a slack of
    1e-9 rad/s + 1e-6 |Delta v| for the plant's own integration error); ticks that turn more than 0.02 rad
    are skipped. The interval is intersected with the current one (it only shrinks); an empty intersection
    keeps the old interval.
    """
    th0 = S[PREV_TH]
    om0 = S[PREV_OM]
    T = S[PREV_T]
    dt = P[DT]
    w_lo = S[W_LO]
    w_hi = S[W_HI]
    if abs(T) * dt * w_lo < 1e-7:  # too little excitation to learn anything useful
        return
    if (abs(om0) + abs(om)) * dt > 0.04:
        return
    gl = P[GL]
    if abs(om0) > 1e-9:
        s_c = (math.cos(th0) - math.cos(th0 + om0 * dt)) / om0
    else:
        s_c = math.sin(th0) * dt
    abar = abs(T) * w_hi + gl
    err = gl * abar * dt**3 / 6.0 + 1e-9 + 1e-6 * abs(om - om0)
    dv = om - om0
    lo = (dv - gl * s_c - err) / (T * dt)
    hi = (dv - gl * s_c + err) / (T * dt)
    if lo > hi:
        lo, hi = hi, lo
    new_lo = _pmax(w_lo, lo)
    new_hi = _pmin(w_hi, hi)
    if new_lo <= new_hi and (new_lo > w_lo or new_hi < w_hi):
        set_interval(P, S, new_lo, new_hi)


@njit
def accel(P, S, t_f: float, sig_sin: float, om0: float) -> float:
    """A(T_f) of (S2): worst-case face acceleration (rad/s^2) under sigma*T = t_f (N m)."""
    dt = P[DT]
    gl = P[GL]
    w = S[W_HI] if t_f >= 0.0 else S[W_LO]
    delta = abs(om0) * dt + 0.5 * (abs(t_f) * S[W_HI] + gl) * dt * dt
    return t_f * w + gl * _pmin(1.0, sig_sin + delta)


@njit
def accel_bound_inv(P, S, a_star: float, sig_sin: float, om0: float) -> float:
    """Largest sigma*T (N m) whose A(T) of (S2) is <= a_star (A is continuous, increasing and piecewise
    linear in T: inverted piece by piece). NaN if a denominator vanishes (torque_monotone fails)."""
    if a_star == -math.inf:
        return -math.inf
    dt = P[DT]
    gl = P[GL]
    w_hi = S[W_HI]
    base = sig_sin + abs(om0) * dt + 0.5 * gl * dt * dt
    kk = 0.5 * w_hi * dt * dt
    pos = a_star >= gl * _pmin(1.0, base)
    if pos:
        w, sgn = w_hi, 1.0
    else:
        w, sgn = S[W_LO], -1.0
    den = w + sgn * gl * kk
    if den == 0.0:
        return math.nan
    t = (a_star - gl * base) / den
    if base + kk * abs(t) > 1.0:
        t = (a_star - gl) / w
    return t


@njit
def face_a_star(P, S, d0: float, v0: float) -> float:
    """Largest worst-case face acceleration A (rad/s^2) satisfying (S3) (i) and (ii)."""
    return max_face_acceleration(d0, v0, P[DT], S[A_B], P[EPS_D], P[LAM], P[H_SMOOTH])


@njit
def interval(P, S, th: float, om: float):
    """Admissible torque interval (T_lo, T_hi) (N m) before the actuator box."""
    s = math.sin(th)
    if P[POSITION] != 0.0:
        t_hi = accel_bound_inv(P, S, face_a_star(P, S, P[UPPER] - th, om), s, om)
        t_lo = -accel_bound_inv(P, S, face_a_star(P, S, th - P[LOWER], -om), -s, om)
    else:
        a_star = (P[V_MAX] - P[EPS_V] - om) / P[DT]
        t_hi = accel_bound_inv(P, S, a_star, s, om)
        t_lo = -math.inf
    return t_lo, t_hi


@njit
def inside(P, S, th: float, om: float) -> bool:
    """True if (theta, theta_dot) lies in the invariant set: h_s >= 0 of (S1) for both faces (position),
    theta_dot <= v_d - eps_v (velocity)."""
    if P[POSITION] == 0.0:
        return om <= P[V_MAX] - P[EPS_V]
    inv = S[INV_2AB]
    eps = P[EPS_D]
    d = P[UPPER] - th
    if not d - eps - (om * om * inv if om > 0.0 else 0.0) >= 0.0:
        return False
    d = th - P[LOWER]
    v = -om
    return d - eps - (v * v * inv if v > 0.0 else 0.0) >= 0.0


@njit
def violation(P, S, t: float, th: float, om: float) -> float:
    """Exact worst-case violation (rad/s^2) of the tick conditions by torque t (<= 0: admissible)."""
    s = math.sin(th)
    big = 1e300  # keeps "no authority" (A* = -inf) comparable between candidates
    if P[POSITION] != 0.0:
        up = accel(P, S, t, s, om) - _pmax(face_a_star(P, S, P[UPPER] - th, om), -big)
        low = accel(P, S, -t, -s, om) - _pmax(face_a_star(P, S, th - P[LOWER], -om), -big)
        return _pmax(up, low)
    return accel(P, S, t, s, om) - _pmax((P[V_MAX] - P[EPS_V] - om) / P[DT], -big)


@njit
def least_violating(P, S, th: float, om: float, t_ref: float, t_lo: float, t_hi: float) -> float:
    """When no torque is admissible: among the interval's least-violating point, the agent's torque clipped
    to the box, zero and full braking either way, the one with the smallest :func:`violation` (ties: the
    earlier one)."""
    u = P[U]
    mid = -u if t_hi < -u else (u if t_lo > u else 0.5 * (t_lo + t_hi))
    best = mid
    best_v = math.inf
    cands = (mid, _pmin(_pmax(t_ref, -u), u), 0.0, -u, u)
    for t in cands:
        v = violation(P, S, t, th, om)
        if v < best_v:
            best = t
            best_v = v
    return best


@njit
def fast_ok(P, S, th: float, om: float) -> bool:
    """True if no torque in the box can make a constraint bind within this tick (the worst acceleration
    |theta_ddot| <= U w_hi + g/L for every face): then nothing is projected and the tick is certified."""
    vv = (om if om > 0.0 else -om) + S[A_ABS_DT]
    if P[POSITION] == 0.0:
        return om + S[A_ABS_DT] <= P[V_MAX] - P[EPS_V]
    inv = S[INV_2AB]
    dt = P[DT]
    eps = P[EPS_D]
    drop = vv * dt + vv * vv * inv
    d = P[UPPER] - th
    h0 = d - eps - (om * om * inv if om > 0.0 else 0.0)
    if not d - eps - drop >= decay_target(h0, P[LAM], P[H_SMOOTH]):  # NaN-safe
        return False
    d = th - P[LOWER]
    v = -om
    h0 = d - eps - (v * v * inv if v > 0.0 else 0.0)
    return d - eps - drop >= decay_target(h0, P[LAM], P[H_SMOOTH])


@njit
def free_ok(P, S, th: float, om: float, n: int) -> bool:
    """True if the clipped reference is admissible at each of the next n ticks whatever the state does
    (see :meth:`~.sampled_pendulum.SampledPendulumFilter.free_ticks`)."""
    dt = P[DT]
    a_abs = S[A_ABS_DT] / dt
    horizon = n * dt
    av = om if om > 0.0 else -om
    vv = av + a_abs * (horizon + dt)
    if P[POSITION] != 0.0:
        d = _pmin(P[UPPER] - th, th - P[LOWER]) - av * horizon - 0.5 * a_abs * horizon * horizon
        return d - P[EPS_D] - vv * dt - vv * vv * S[INV_2AB] >= P[TARGET_MAX]
    return om + a_abs * (horizon + dt) <= P[V_MAX] - P[EPS_V]


@njit
def decide(P, S, th: float, om: float, t_ref: float):
    """The torque (N m) for this tick before the actuator-box bookkeeping, and its code (FAST, ...)."""
    u = P[U]
    if fast_ok(P, S, th, om):
        return clip_box(t_ref, u), FAST
    t_lo, t_hi = interval(P, S, th, om)
    if t_lo != t_lo or t_hi != t_hi:  # the float math broke down (a vanishing denominator)
        return (-u if om > 0.0 else (u if om < 0.0 else 0.0)), BROKE_DOWN
    lo = _pmax(t_lo, -u)
    hi = _pmin(t_hi, u)
    if lo <= hi:
        t = _pmin(_pmax(t_ref, lo), hi)
        return t, (SLOW_CERTIFIED if inside(P, S, th, om) else SLOW_OUTSIDE)
    return least_violating(P, S, th, om, t_ref, t_lo, t_hi), INFEASIBLE


@njit
def applied(t: float, u: float, om: float) -> float:
    """The torque that reaches the plant (:meth:`~.base.SafetyFilter._record`): t if inside [-u, u], the
    box end if beyond, the joint brake -u sign(om) if NaN."""
    if -u <= t <= u:
        return t
    if t != t:
        return -u if om > 0.0 else (u if om < 0.0 else 0.0)
    return u if t > u else -u


@njit
def tick(P, S, th: float, om: float, t_ref: float):
    """One tick: identification from the previous tick (if learning), then :func:`decide`; the applied
    torque is remembered for the next identification. Returns (torque, code)."""
    if S[LEARNING] != 0.0 and S[HAS_PREV] != 0.0:
        identify(P, S, th, om)
    t, code = decide(P, S, th, om, t_ref)
    S[HAS_PREV] = 1.0
    S[PREV_TH] = th
    S[PREV_OM] = om
    S[PREV_T] = applied(t, P[U], om)
    return t, code


@njit
def account(t: float, code: int, t_ref: float, om: float, u: float, i: int, ticks, intervened, uncertified,
            peak_torque, peak_command, last_u, last_ref) -> float:
    """Count env i's tick exactly as the scalar filter does (its fast path, else
    :meth:`~.base.SafetyFilter._record`); returns the applied torque (N m)."""
    ticks[i] += 1
    if code == FAST:
        if t != t_ref:
            intervened[i] += 1
        a = t if t >= 0.0 else -t
        if a > peak_torque[i]:
            peak_torque[i] = a
    else:
        certified = code == SLOW_CERTIFIED
        if not -u <= t <= u:
            certified = False
            if t != t:
                peak_command[i] = math.inf
            elif abs(t) > peak_command[i]:
                peak_command[i] = abs(t)
            t = applied(t, u, om)
        if not abs(t_ref - t) <= 1e-6 * (1.0 + abs(t_ref)):
            intervened[i] += 1
        if not certified:
            uncertified[i] += 1
        peak = abs(t)
        if peak > peak_torque[i]:
            peak_torque[i] = peak
        if peak > peak_command[i]:
            peak_command[i] = peak
    last_u[i] = t
    last_ref[i] = t_ref
    return t


@njit
def filter_batch(P, S, q, dq, u_ref, out, certified, intervened_now, ticks, intervened, uncertified,
                 peak_torque, peak_command, last_u, last_ref) -> None:
    """All N envs' ticks: :func:`tick` then :func:`account` per env (q, dq, u_ref, out: (N, 1))."""
    u = P[U]
    for i in range(q.shape[0]):
        th = q[i, 0]
        om = dq[i, 0]
        t_ref = u_ref[i, 0]
        unc0 = uncertified[i]
        int0 = intervened[i]
        t, code = tick(P, S[i], th, om, t_ref)
        out[i, 0] = account(t, code, t_ref, om, u, i, ticks, intervened, uncertified, peak_torque, peak_command,
                            last_u, last_ref)
        certified[i] = uncertified[i] == unc0
        intervened_now[i] = intervened[i] != int0


def settings_vector(dt: float, u: float, gl: float, eps_d: float, eps_v: float, lam: float, h_smooth: float,
                    kappa: float, lower: float, upper: float, v_max: float, position: bool, identify_: bool,
                    target_max: float, id_rel: float) -> np.ndarray:
    """The settings ``P`` (see the module docstring), shape (N_SETTINGS,)."""
    P = np.empty(N_SETTINGS)
    P[DT], P[U], P[GL], P[EPS_D], P[EPS_V], P[LAM], P[H_SMOOTH], P[KAPPA] = dt, u, gl, eps_d, eps_v, lam, h_smooth, kappa
    P[LOWER], P[UPPER], P[V_MAX] = lower, upper, v_max
    P[POSITION] = 1.0 if position else 0.0
    P[IDENTIFY] = 1.0 if identify_ else 0.0
    P[TARGET_MAX] = target_max
    P[ID_REL] = id_rel
    return P


__all__ = ["account", "decide", "filter_batch", "free_ok", "identify", "interval", "reset_state", "set_interval",
           "settings_vector", "tick"]
