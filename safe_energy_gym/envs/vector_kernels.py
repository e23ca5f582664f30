"""The simulator's physics and the tasks, compiled: one implementation for the scalar and the vector envs.

Each robot has one per-env function ``<robot>_run`` that holds a torque for ``n_ticks`` actuator ticks
(zero-order hold), clips it to the actuator box, integrates the true dynamics with ``ns`` RK4 substeps per
tick and evaluates the declared constraints at each tick end (the time model of :mod:`.base`). The scalar
env calls it for its one env; the vector env's ``<robot>_run_batch`` is a compiled loop of the same
function over N envs. Both are njit-compiled (:mod:`safe_energy_gym.cbf._jit`; plain Python when
``SAFE_ENERGY_GYM_JIT=0``), so scalar and vector trajectories are equal to rounding (bit for bit, since
both run the same compiled code).

Likewise ``<robot>_task`` computes one env's observation, reward and success (the task of each env's
module docstring) and ``<robot>_task_batch`` loops it over envs.

Parameters travel as one float64 array ``p`` per robot (``tp`` for the task) (layouts below, built by each env's
``_physics_params``). Units: rad, rad/s, N m, kg, s, m.

Dynamics: the pendulum's (59) (:class:`~safe_energy_gym.models.pendulum.Pendulum`), the paper arm's point
masses (:class:`~safe_energy_gym.models.arm.TwoLinkArm`, Section VI-B) and the planar chain
(:class:`~safe_energy_gym.models.chain.PlanarChain`, D(q, m) = A + sum_k m_k D_k, b = beta qd + sum_k m_k b_k).
"""

from __future__ import annotations

import math

import numpy as np

from ..cbf import kernels_arm as KA
from ..cbf import kernels_pendulum as KP
from ..cbf._jit import njit

# ---------------------------------------------------------------------------------------------------- common


@njit
def clip_torque(u: float, umax: float) -> tuple[float, bool]:
    """u (N m) clipped to [-umax, umax]; returns (clipped value, whether it was clipped)."""
    if u > umax:
        return umax, True
    if u < -umax:
        return -umax, True
    return u, False


@njit
def all_finite(u) -> bool:
    """True if every entry of the (N, n) array ``u`` is finite."""
    for i in range(u.shape[0]):
        for j in range(u.shape[1]):
            if not math.isfinite(u[i, j]):
                return False
    return True


@njit
def clip_actions(a, out) -> bool:
    """out = a clipped to [-1, 1] (float64, same shape (N, n)); False (out partly written) if an entry of
    ``a`` is not finite. One compiled call for the vector env's action check (np.clip's values)."""
    for i in range(a.shape[0]):
        for j in range(a.shape[1]):
            x = float(a[i, j])
            if not math.isfinite(x):
                return False
            out[i, j] = 1.0 if x > 1.0 else (-1.0 if x < -1.0 else x)
    return True


# ---------------------------------------------------------------------------------------------------- pendulum
#: p = [g / L, tick_dt, substeps, position (1.0) or velocity (0.0), theta_lo, theta_hi, v_max, u_max]
PEND_NP = 8


@njit
def pendulum_acc(th: float, c: float, k: float) -> float:
    """theta_ddot of (59) with c = T / m and k = g / L (rad/s^2)."""
    return c + k * math.sin(th)


@njit
def pendulum_h(th: float, w: float, p) -> float:
    """h of the declared constraint: (hi - theta)(theta - lo) (position) or v_max - theta_dot (velocity)."""
    if p[3] != 0.0:
        return (p[5] - th) * (th - p[4])
    return p[6] - w


@njit
def pendulum_run(th: float, w: float, u: float, m: float, p, n_ticks: int):
    """Hold torque ``u`` for ``n_ticks`` ticks on the pendulum of mass ``m``.

    Returns (theta, theta_dot, applied torque, saturated ticks, violation ticks, min h over tick ends,
    h at the last tick end).
    """
    k = p[0]
    ns = int(p[2])
    dt = p[1] / ns
    half = 0.5 * dt
    sixth = dt / 6.0
    u, clipped = clip_torque(u, p[7])
    c = u / m
    sat = 0
    viol = 0
    h_min = math.inf
    h = math.inf
    for _ in range(n_ticks):
        if clipped:
            sat += 1
        for _ in range(ns):
            a1 = pendulum_acc(th, c, k)
            w2 = w + half * a1
            a2 = pendulum_acc(th + half * w, c, k)
            w3 = w + half * a2
            a3 = pendulum_acc(th + half * w2, c, k)
            w4 = w + dt * a3
            a4 = pendulum_acc(th + dt * w3, c, k)
            th = th + sixth * (w + 2.0 * (w2 + w3) + w4)
            w = w + sixth * (a1 + 2.0 * (a2 + a3) + a4)
        h = pendulum_h(th, w, p)
        if h < h_min:
            h_min = h
        if h <= 0.0:
            viol += 1
    return th, w, u, sat, viol, h_min, h


@njit
def pendulum_run_batch(q, dq, m, u, p, n_ticks, active, u_out, sat, viol, h_min, h_last):
    """:func:`pendulum_run` for every env i with ``active[i]``; q, dq, u, u_out (N, 1), m (N, 1); the
    counters sat, viol (N,) int64 are incremented, h_min (N,) lowered, h_last (N,) set. In place."""
    for i in range(q.shape[0]):
        if not active[i]:
            continue
        th, w, ua, s, v, hm, h = pendulum_run(q[i, 0], dq[i, 0], u[i, 0], m[i, 0], p, n_ticks)
        q[i, 0] = th
        dq[i, 0] = w
        u_out[i, 0] = ua
        sat[i] += s
        viol[i] += v
        if hm < h_min[i]:
            h_min[i] = hm
        h_last[i] = h


# ---------------------------------------------------------------------------------------------------- arm
#: p = [l, g, tick_dt, substeps, position (1.0) / velocity (0.0), x_lo, y_lo, x_hi, y_hi, v_max,
#:      velocity axis (0 = x, 1 = y), u_max1, u_max2]
ARM_NP = 13


@njit
def arm_acc(q1, q2, w1, w2, u1, u2, k, ml2, glm2, glm12):
    """qddot (rad/s^2) of the paper arm (point masses, models/arm.py), k = m1/m2, ml2 = m2 l^2,
    glm2 = g l m2, glm12 = g l (m1 + m2). With D = m2 l^2 [[1, c - 1], [c - 1, k + 2 - 2c]],
    det D = m2^2 l^4 (k + s^2)."""
    c = math.cos(q1)
    s = math.sin(q1)
    sa = math.sin(q1 - q2)
    r1 = u1 + ml2 * s * w2 * w2 - glm2 * sa
    r2 = u2 - ml2 * s * (2.0 * w1 * w2 - w1 * w1) + glm12 * math.sin(q2) + glm2 * sa
    inv = 1.0 / (ml2 * (k + s * s))
    cm1 = c - 1.0
    return ((k + 2.0 - 2.0 * c) * r1 - cm1 * r2) * inv, (r2 - cm1 * r1) * inv


@njit
def arm_h(q1, q2, w1, w2, p) -> float:
    """h of the declared constraint: min over the box faces of (hi - x)(x - lo) on the end effector (66)
    (position), or v_max - (J qdot)[axis] (velocity, (72))."""
    lv = p[0]
    a = q1 - q2
    if p[4] != 0.0:
        x = lv * (math.sin(q2) + math.sin(a))
        y = lv * (math.cos(q2) - math.cos(a))
        h = (p[7] - x) * (x - p[5])
        hy = (p[8] - y) * (y - p[6])
        return hy if hy < h else h
    if p[10] == 0.0:
        ca = math.cos(a)
        return p[9] - (lv * ca * w1 + lv * (math.cos(q2) - ca) * w2)
    sa = math.sin(a)
    return p[9] - (lv * sa * w1 - lv * (math.sin(q2) + sa) * w2)


@njit
def arm_run(q1, q2, w1, w2, u1, u2, m1, m2, p, n_ticks):
    """Hold (u1, u2) for ``n_ticks`` ticks on the arm with masses (m1, m2). Returns (q1, q2, w1, w2,
    applied u1, u2, saturated ticks, violation ticks, min h over tick ends, h at the last tick end)."""
    lv = p[0]
    g = p[1]
    ns = int(p[3])
    dt = p[2] / ns
    half = 0.5 * dt
    sixth = dt / 6.0
    k = m1 / m2
    ml2 = m2 * lv * lv
    glm2 = g * lv * m2
    glm12 = g * lv * (m1 + m2)
    u1, c1 = clip_torque(u1, p[11])
    u2, c2 = clip_torque(u2, p[12])
    sat = 0
    viol = 0
    h_min = math.inf
    h = math.inf
    for _ in range(n_ticks):
        if c1 or c2:
            sat += 1
        for _ in range(ns):
            a11, a12 = arm_acc(q1, q2, w1, w2, u1, u2, k, ml2, glm2, glm12)
            v21, v22 = w1 + half * a11, w2 + half * a12
            a21, a22 = arm_acc(q1 + half * w1, q2 + half * w2, v21, v22, u1, u2, k, ml2, glm2, glm12)
            v31, v32 = w1 + half * a21, w2 + half * a22
            a31, a32 = arm_acc(q1 + half * v21, q2 + half * v22, v31, v32, u1, u2, k, ml2, glm2, glm12)
            v41, v42 = w1 + dt * a31, w2 + dt * a32
            a41, a42 = arm_acc(q1 + dt * v31, q2 + dt * v32, v41, v42, u1, u2, k, ml2, glm2, glm12)
            q1 = q1 + sixth * (w1 + 2.0 * (v21 + v31) + v41)
            q2 = q2 + sixth * (w2 + 2.0 * (v22 + v32) + v42)
            w1 = w1 + sixth * (a11 + 2.0 * (a21 + a31) + a41)
            w2 = w2 + sixth * (a12 + 2.0 * (a22 + a32) + a42)
        h = arm_h(q1, q2, w1, w2, p)
        if h < h_min:
            h_min = h
        if h <= 0.0:
            viol += 1
    return q1, q2, w1, w2, u1, u2, sat, viol, h_min, h


@njit
def arm_run_batch(q, dq, m, u, p, n_ticks, active, u_out, sat, viol, h_min, h_last):
    """:func:`arm_run` for every env i with ``active[i]`` (shapes as :func:`pendulum_run_batch`, n = 2)."""
    for i in range(q.shape[0]):
        if not active[i]:
            continue
        r = arm_run(q[i, 0], q[i, 1], dq[i, 0], dq[i, 1], u[i, 0], u[i, 1], m[i, 0], m[i, 1], p, n_ticks)
        q[i, 0], q[i, 1], dq[i, 0], dq[i, 1] = r[0], r[1], r[2], r[3]
        u_out[i, 0], u_out[i, 1] = r[4], r[5]
        sat[i] += r[6]
        viol[i] += r[7]
        if r[8] < h_min[i]:
            h_min[i] = r[8]
        h_last[i] = r[9]


# ---------------------------------------------------------------------------------------------------- chain
# p = [n, g, tick_dt, substeps, position (1.0) / velocity (0.0), v_max, box x_lo, y_lo, x_hi, y_hi,
#      then blocks of n: lengths, a (mass point distance), I (rod inertia per kg), armature, damping,
#      u_max, joint lo, joint hi]
CHAIN_HEAD = 10


def chain_params(model, tick_dt, substeps, position, v_max, box_lo, box_hi, u_max, joint_lo, joint_hi) -> np.ndarray:
    """The float64 parameter array ``p`` of the chain kernels (layout above) from a PlanarChain."""
    head = [float(model.n), model.g, tick_dt, float(substeps), 1.0 if position else 0.0, v_max,
            box_lo[0], box_lo[1], box_hi[0], box_hi[1]]
    blocks = [model.lengths, model._a, model._I, model.armature, model.damping, u_max, joint_lo, joint_hi]
    return np.array(head + [float(v) for b in blocks for v in b], dtype=np.float64)


@njit
def chain_acc(q, dq, u, m, p, out, D, W):
    """qdd = D(q, m)^-1 (u - b(q, qd, m)) of the planar chain (models/chain.py), by Cholesky; writes
    ``out`` (n,). D (n, n) and W (7, n) are work arrays."""
    n = q.shape[0]
    H = CHAIN_HEAD
    g = p[1]
    b, tmp, c, s, om2, colx, coly = W[0], W[1], W[2], W[3], W[4], W[5], W[6]
    for j in range(n):
        b[j] = p[H + 4 * n + j] * dq[j]  # damping
        for i in range(n):
            D[j, i] = 0.0
        D[j, j] = p[H + 3 * n + j]  # armature
    phi = 0.0
    om = 0.0
    # cumulative angles: their cos, sin and squared rates
    for k in range(n):
        phi = phi + q[k] if k else q[0]
        om = om + dq[k] if k else dq[0]
        c[k] = math.cos(phi)
        s[k] = math.sin(phi)
        om2[k] = om * om
    for k in range(n):
        ak = p[H + n + k]
        Ik = p[H + 2 * n + k]
        mk = m[k]
        tx, ty = -ak * s[k], ak * c[k]
        for j in range(k, -1, -1):
            colx[j] = tx
            coly[j] = ty
            if j:
                tx = tx - p[H + j - 1] * s[j - 1]
                ty = ty + p[H + j - 1] * c[j - 1]
        ax = -ak * c[k] * om2[k]
        ay = -ak * s[k] * om2[k] + g
        for i in range(k):
            ax = ax - p[H + i] * c[i] * om2[i]
            ay = ay - p[H + i] * s[i] * om2[i]
        for j in range(k + 1):
            for i in range(j, k + 1):
                v = mk * (colx[j] * colx[i] + coly[j] * coly[i] + Ik)
                D[j, i] += v
                if i != j:
                    D[i, j] += v
            b[j] += mk * (colx[j] * ax + coly[j] * ay)
    # Cholesky D = L L^T in place (lower triangle), then two triangular solves
    for j in range(n):
        d = D[j, j]
        for k in range(j):
            d -= D[j, k] * D[j, k]
        d = math.sqrt(d)
        D[j, j] = d
        for i in range(j + 1, n):
            v = D[i, j]
            for k in range(j):
                v -= D[i, k] * D[j, k]
            D[i, j] = v / d
    for i in range(n):
        v = u[i] - b[i]
        for k in range(i):
            v -= D[i, k] * tmp[k]
        tmp[i] = v / D[i, i]
    for i in range(n - 1, -1, -1):
        v = tmp[i]
        for k in range(i + 1, n):
            v -= D[k, i] * out[k]
        out[i] = v / D[i, i]


@njit
def chain_h(q, dq, p) -> float:
    """min over the declared constraints of h: joint limits (hi - q)(q - lo), and the tip box faces
    (position) or v_max - |qdot_k| (velocity)."""
    n = q.shape[0]
    H = CHAIN_HEAD
    h = math.inf
    for k in range(n):
        v = (p[H + 7 * n + k] - q[k]) * (q[k] - p[H + 6 * n + k])
        if v < h:
            h = v
    if p[4] != 0.0:
        x, y = chain_tip(q, p[H:H + n])
        v = (p[8] - x) * (x - p[6])
        if v < h:
            h = v
        v = (p[9] - y) * (y - p[7])
        if v < h:
            h = v
    else:
        for k in range(n):
            v = p[5] - abs(dq[k])
            if v < h:
                h = v
    return h


@njit
def chain_run(q, dq, m, u, p, n_ticks, u_out):
    """Hold ``u`` (n,) for ``n_ticks`` ticks on the chain with masses ``m`` (n,); q, dq (n,) are updated
    in place and the applied torque written to ``u_out``. Returns (saturated ticks, violation ticks,
    min h over tick ends, h at the last tick end)."""
    n = q.shape[0]
    H = CHAIN_HEAD
    ns = int(p[3])
    dt = p[2] / ns
    clipped = False
    for j in range(n):
        v, cj = clip_torque(u[j], p[H + 5 * n + j])
        u_out[j] = v
        clipped = clipped or cj
    D = np.empty((n, n))
    W = np.empty((7, n))
    a1 = np.empty(n)
    a2 = np.empty(n)
    a3 = np.empty(n)
    a4 = np.empty(n)
    v2 = np.empty(n)
    v3 = np.empty(n)
    v4 = np.empty(n)
    qs = np.empty(n)
    sat = 0
    viol = 0
    h_min = math.inf
    h = math.inf
    for _ in range(n_ticks):
        if clipped:
            sat += 1
        for _ in range(ns):
            chain_acc(q, dq, u_out, m, p, a1, D, W)
            for j in range(n):
                v2[j] = dq[j] + 0.5 * dt * a1[j]
                qs[j] = q[j] + 0.5 * dt * dq[j]
            chain_acc(qs, v2, u_out, m, p, a2, D, W)
            for j in range(n):
                v3[j] = dq[j] + 0.5 * dt * a2[j]
                qs[j] = q[j] + 0.5 * dt * v2[j]
            chain_acc(qs, v3, u_out, m, p, a3, D, W)
            for j in range(n):
                v4[j] = dq[j] + dt * a3[j]
                qs[j] = q[j] + dt * v3[j]
            chain_acc(qs, v4, u_out, m, p, a4, D, W)
            for j in range(n):
                q[j] = q[j] + dt / 6.0 * (dq[j] + 2.0 * (v2[j] + v3[j]) + v4[j])
                dq[j] = dq[j] + dt / 6.0 * (a1[j] + 2.0 * (a2[j] + a3[j]) + a4[j])
        h = chain_h(q, dq, p)
        if h < h_min:
            h_min = h
        if h <= 0.0:
            viol += 1
    return sat, viol, h_min, h


@njit
def chain_run_batch(q, dq, m, u, p, n_ticks, active, u_out, sat, viol, h_min, h_last):
    """:func:`chain_run` for every env i with ``active[i]`` (shapes as :func:`pendulum_run_batch`)."""
    for i in range(q.shape[0]):
        if not active[i]:
            continue
        s, v, hm, h = chain_run(q[i], dq[i], m[i], u[i], p, n_ticks, u_out[i])
        sat[i] += s
        viol[i] += v
        if hm < h_min[i]:
            h_min[i] = hm
        h_last[i] = h


# ---------------------------------------------------------------------------------------------------- tasks
_TWO_PI = 2.0 * math.pi


@njit
def wrap_angle(x: float) -> float:
    """x wrapped into [-pi, pi) (rad)."""
    return (x + math.pi) % _TWO_PI - math.pi


@njit
def _clip(x: float, lim: float) -> float:
    return min(max(x, -lim), lim)


#: tp = [velocity obs limit, velocity cost, action cost]
@njit
def pendulum_task(th, w, t, a0, tp, out):
    """Pendulum-v0: writes the observation [cos th, sin th, th_dot (clipped), cos t, sin t, wrap(th - t)]
    into ``out`` (6,) float32; returns (reward, success) for the (clipped) action a0."""
    out[0] = math.cos(th)
    out[1] = math.sin(th)
    out[2] = _clip(w, tp[0])
    out[3] = math.cos(t)
    out[4] = math.sin(t)
    e = wrap_angle(th - t)
    out[5] = e
    reward = -(e * e) - tp[1] * w * w - tp[2] * a0 * a0
    return reward, abs(e) < 0.1 and abs(w) < 0.5


@njit
def pendulum_task_batch(q, dq, targets, a, idx, tp, obs, rew, succ):
    """:func:`pendulum_task` for the envs ``idx``: rows of obs (N, 6), rew (N,), succ (N,) written."""
    for i in idx:
        r, ok = pendulum_task(q[i, 0], dq[i, 0], targets[i, 0], a[i, 0], tp, obs[i])
        rew[i] = r
        succ[i] = ok


#: tp = [l, velocity obs limit, offset obs limit, action cost, success radius]
@njit
def arm_task(q1, q2, w1, w2, xt, yt, a1, a2, tp, out):
    """ArmReach-v0: writes [cos q1, sin q1, cos q2, sin q2, q1_dot, q2_dot, x_e, y_e, x_t - x_e, y_t - y_e]
    (clipped) into ``out`` (10,) float32; returns (reward, success)."""
    lv = tp[0]
    a = q1 - q2
    x = lv * (math.sin(q2) + math.sin(a))
    y = lv * (math.cos(q2) - math.cos(a))
    out[0] = math.cos(q1)
    out[1] = math.sin(q1)
    out[2] = math.cos(q2)
    out[3] = math.sin(q2)
    out[4] = _clip(w1, tp[1])
    out[5] = _clip(w2, tp[1])
    out[6] = x
    out[7] = y
    out[8] = _clip(xt - x, tp[2])
    out[9] = _clip(yt - y, tp[2])
    dist = math.hypot(x - xt, y - yt)
    return -dist - tp[3] * (a1 * a1 + a2 * a2), dist < tp[4]


@njit
def arm_task_batch(q, dq, targets, a, idx, tp, obs, rew, succ):
    """:func:`arm_task` for the envs ``idx`` (shapes as :func:`pendulum_task_batch`)."""
    for i in idx:
        r, ok = arm_task(q[i, 0], q[i, 1], dq[i, 0], dq[i, 1], targets[i, 0], targets[i, 1], a[i, 0], a[i, 1],
                         tp, obs[i])
        rew[i] = r
        succ[i] = ok


#: tp = [velocity obs limit, offset obs limit, action cost, success radius, unused, lengths (n)]
@njit
def chain_tip(q, lengths) -> tuple[float, float]:
    """Tip (x, y) of the planar chain (m): sum_k l_k (cos phi_k, sin phi_k), phi_k = q_0 + ... + q_k."""
    phi = 0.0
    x = 0.0
    y = 0.0
    for k in range(q.shape[0]):
        phi = phi + q[k] if k else q[0]
        x += lengths[k] * math.cos(phi)
        y += lengths[k] * math.sin(phi)
    return x, y


@njit
def chain_task(q, dq, xt, yt, a, tp, out):
    """ChainReach-v0: writes [cos q, sin q, q_dot (clipped), tip x, y, target - tip (clipped)] into ``out``
    (3n + 4,) float32; returns (reward, success)."""
    n = q.shape[0]
    x, y = chain_tip(q, tp[5:5 + n])
    for k in range(n):
        out[k] = math.cos(q[k])
        out[n + k] = math.sin(q[k])
        out[2 * n + k] = _clip(dq[k], tp[0])
    out[3 * n] = x
    out[3 * n + 1] = y
    out[3 * n + 2] = _clip(xt - x, tp[1])
    out[3 * n + 3] = _clip(yt - y, tp[1])
    dist = math.hypot(x - xt, y - yt)
    cost = 0.0
    for k in range(n):
        cost += a[k] * a[k]
    return -dist - tp[2] * cost, dist < tp[3]


@njit
def chain_task_batch(q, dq, targets, a, idx, tp, obs, rew, succ):
    """:func:`chain_task` for the envs ``idx`` (shapes as :func:`pendulum_task_batch`)."""
    for i in idx:
        r, ok = chain_task(q[i], dq[i], targets[i, 0], targets[i, 1], a[i], tp, obs[i])
        rew[i] = r
        succ[i] = ok


# ---------------------------------------------------------------------------------------------------- fused agent steps
# The vector env's whole agent step with a compiled batch filter in one call: the same sequence of calls
# as the env's Python tick loop (RobotVectorEnv._advance_ticks) over the same compiled functions (the
# filter's batch tick of cbf/kernels_*.py, the physics batch loop above), so every observable (states,
# torques, h, counters, the filter's identification and statistics) is bit-identical. Each returns T when
# the step completed; otherwise the tick t at which a filter call would have been given a non-finite
# state (the caller resumes its Python loop there, which raises the filter's own error), -1 before the
# pendulum's free-tick grant, or -(2 + t) when the filter returned a non-finite torque at tick t.


@njit
def pendulum_fused_step(P, S, q, dq, m, u_ref, p, T, active, u_last, sat, viol, h_min, h_last, granted, need,
                        out, u, certified, intervened_now, ticks, intervened, uncertified, peak_torque,
                        peak_command, last_u, last_ref) -> int:
    """One agent step of ``T`` ticks of N pendulums under the compiled sampled filter
    (:func:`.kernels_pendulum.free_batch`, then, unless every active env got its ticks free,
    :func:`.kernels_pendulum.filter_batch` on the envs ``need = active & (granted <= t)`` and
    :func:`pendulum_run_batch` tick by tick; the granted envs hold their reference, and ticks no active env
    needs filtered run in one physics call). Arrays (N, 1) or (N,)
    as those functions take them (rad, rad/s, N m, kg); ``granted``, ``need``, ``out``, ``u`` are work
    arrays written here. Returns T, or where it stopped (see above)."""
    N = q.shape[0]
    if not KP.all_finite(q, dq, u_ref):
        return -1
    KP.free_batch(P, S, q, dq, u_ref, T, granted, ticks, intervened, peak_torque, last_u, last_ref)
    t = 0
    while t < T:
        any_need = False
        k = T  # the reference is held until the first tick some active env needs filtered
        for i in range(N):
            need[i] = active[i] and granted[i] <= t
            any_need = any_need or need[i]
            if active[i] and granted[i] < k:
                k = granted[i]
        if not any_need:
            pendulum_run_batch(q, dq, m, u_ref, p, k - t, active, u_last, sat, viol, h_min, h_last)
            t = k
            continue
        if not KP.all_finite(q, dq, u_ref):
            return t
        KP.filter_batch(P, S, q, dq, u_ref, need, out, certified, intervened_now, ticks, intervened, uncertified,
                        peak_torque, peak_command, last_u, last_ref)
        for i in range(N):
            if not math.isfinite(out[i, 0]):
                return -(2 + t)
            u[i, 0] = out[i, 0] if need[i] else u_ref[i, 0]
        pendulum_run_batch(q, dq, m, u, p, 1, active, u_last, sat, viol, h_min, h_last)
        t += 1
    return T


@njit
def arm_fused_step(cfg, st, work, q, dq, m, u_ref, p, T, active, u_last, sat, viol, h_min, h_last, res, counts,
                   flags, u) -> int:
    """One agent step of ``T`` ticks of N arms under the compiled sampled filter: per tick
    :func:`.kernels_arm.arm_batch_tick` on every env, then :func:`arm_run_batch` on the active ones.
    Arrays as those functions take them; ``u`` (N, 2) is a work array. Returns T, or where it stopped."""
    N = q.shape[0]
    for t in range(T):
        if KA.first_non_finite(q, dq, u_ref) >= 0:
            return t
        KA.arm_batch_tick(cfg, st, work, q, dq, u_ref, res, counts, flags)
        for i in range(N):
            if not (math.isfinite(res[i, 0]) and math.isfinite(res[i, 1])):
                return -(2 + t)
            u[i, 0] = res[i, 0]
            u[i, 1] = res[i, 1]
        arm_run_batch(q, dq, m, u, p, 1, active, u_last, sat, viol, h_min, h_last)
    return T


__all__ = [
    "all_finite", "arm_acc", "clip_actions", "arm_fused_step", "arm_h", "arm_run", "arm_run_batch", "chain_acc", "chain_h", "chain_params", "chain_run",
    "chain_run_batch", "chain_task", "chain_task_batch", "chain_tip", "clip_torque", "pendulum_fused_step", "pendulum_h", "pendulum_run",
    "pendulum_run_batch", "pendulum_task", "pendulum_task_batch", "arm_task", "arm_task_batch", "wrap_angle",
]
