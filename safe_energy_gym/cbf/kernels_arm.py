"""Compiled per-tick decision of the sampled-data arm filter (:mod:`.sampled_arm`): one copy of the math.

The scalar :class:`~safe_energy_gym.cbf.sampled_arm.SampledArmFilter` calls :func:`arm_tick` once per
tick; the batched :class:`~safe_energy_gym.cbf.sampled_arm.SampledArmBatchFilter` calls
:func:`arm_batch_tick`, a loop over the envs calling the same :func:`arm_tick`. Equations (A1), (A2),
(S1), (S3) and the identification strips are those of :mod:`.sampled_arm` (its docstring derives them).

Data layout (all float64, SI units):

- ``cfg`` (:data:`CFG_SIZE`,): the settings shared by every env, indices ``C_*`` below (link length l (m),
  g (m/s^2), u_max (N m), tick dt (s), a_b (m/s^2), lam, h_smooth (m), eps_d (m), eps_v (m/s), drift, lam_v,
  max_exchange, identify, the velocity limit (flag, axis, v_max m/s), the declared mass box (kg)), then the
  4 faces of the box as (4, 3) rows (axis k, sign sigma, bound m) from ``C_FACES``;
- ``st`` (:data:`ST_SIZE`,) per env (``(N, ST_SIZE)`` batched): the identified mass box (m1_lo, m1_hi,
  m2_lo, m2_hi) kg, the previous tick (q1, q2, w1, w2, u0, u1) and whether there is one, the tick
  counter of the identification schedule, and the counters not_converged, infeasible, exchange_rounds;
- scratch ``work`` (1-D, :func:`make_work`): ``act`` (5, ACT_W) (the active functionals: 6 mass-free
  pieces, the bound A*, the drift-margin terms, the screening constant and the first round's value; see
  :data:`ACT_W`), ``poly`` (2, 64, 2) (clipping buffers), ``rows`` (4 + 5 (max_exchange + 1), 3)
  (torque box + cuts); :func:`work_views` unpacks it. Few arrays per call: the dispatch costs per array.

Speed without changing a decision: the helpers of the tick are compiled with ``inline="always"`` (numba
inlines them into their callers at the IR level: the same floating-point operations in the same order,
without the ~50-100 ns a call between compiled functions that passes arrays costs here, measured); rows
that the screening bound (:func:`screened_out`) shows to hold skip their exact worst case; the projection
(:func:`.qp2.project_polygon_rows`) keeps its candidate order. Outputs are bit-identical to the kernel
without these (tests/cbf/test_arm_screening.py). The identification and the projection stay separate
calls (rarer; inlining them too would lengthen the first compile by ~40 %).
"""

from __future__ import annotations

import math

import numpy as np

from ._jit import njit
from .braking import max_face_acceleration
from .qp2 import project_polygon_rows

# ---- cfg indices
C_L, C_G, C_U0, C_U1, C_DT, C_AB, C_LAM, C_HS, C_EPSD, C_EPSV, C_DRIFT, C_LAMV, C_MAXEX, C_IDENT = range(14)
C_HASVEL, C_VAXIS, C_VMAX, C_BOX0 = 14, 15, 16, 17  # C_BOX0..C_BOX0 + 3: the declared mass box
C_FACES = 21  # 4 faces x (k, sigma, bound)
C_SCREEN = C_FACES + 12  # 1.0: skip the exact worst case of rows the screening bound clears (same decisions)
CFG_SIZE = C_FACES + 13
# ---- per-env state indices
S_BOX, S_PREV, S_HASPREV, S_TICKNO, S_NOTCONV, S_INFEAS, S_ROUNDS = 0, 4, 10, 11, 12, 13, 14
ST_SIZE = 15
N_ACT = 5  # at most 4 faces + 1 velocity limit
#: the identification skips a tick when (|qdot0| + |qdot1|) dt exceeds this (rad): a chosen validity bound
#: of its integration-error model (was 0.04: at 100 Hz a light arm's first tick exceeded it, the mass box
#: never narrowed and the braking problem over the declared box became infeasible). With 0.2 the true
#: masses stayed inside the identified box at every step of 480 adversarial episodes per rate, 50-1000 Hz,
#: with the plant integrated at the tick and at 1e-4 s (measured, not proven).
ID_MAX_TURN = 0.2
POLY_CAP = 64  # Sutherland-Hodgman on 4 strips: at most doubles per strip from 4 vertices
#: per active functional: 6 pieces of (A2), A*, S(u) = s0 + s1 |u0| + s2 |u1|, margin ka, kb, then the
#: mass-only part of the screening bound (:func:`screen_ranges`) and the exact left side at the clipped
#: reference (NaN where it was screened out)
ACT_W = 14
A_SCREEN, A_LHS0 = 12, 13
W_ACT, W_POLY, W_ROWS = 0, N_ACT * ACT_W, N_ACT * ACT_W + 4 * POLY_CAP


def make_cfg(length, g, u_max, dt, a_b, lam, h_smooth, eps_d, eps_v, drift, lam_v, max_exchange, identify,
             velocity, box0, faces, screen: bool = True) -> np.ndarray:
    """The settings array (see the module docstring). velocity: (axis, v_max) or None; faces: 4 rows of
    (axis k, sigma, bound m); screen: use :func:`screened_out` (False: every row's exact worst case is
    evaluated; the decisions are the same, tests compare the two)."""
    cfg = np.zeros(CFG_SIZE)
    cfg[:14] = (length, g, u_max[0], u_max[1], dt, a_b, lam, h_smooth, eps_d, eps_v, drift, lam_v, max_exchange,
                1.0 if identify else 0.0)
    if velocity is not None:
        cfg[C_HASVEL], cfg[C_VAXIS], cfg[C_VMAX] = 1.0, velocity[0], velocity[1]
    cfg[C_BOX0:C_BOX0 + 4] = box0
    cfg[C_FACES:C_FACES + 12] = np.asarray(faces, dtype=np.float64).reshape(12)
    cfg[C_SCREEN] = 1.0 if screen else 0.0
    return cfg


def make_work(max_exchange: int) -> np.ndarray:
    """The scratch array for one env at a time (see :func:`work_views`)."""
    return np.zeros(W_ROWS + 3 * (4 + N_ACT * (max_exchange + 1)))


@njit(error_model="numpy", inline="always")
def work_views(cfg, work):
    """(faces (4, 3), act (5, ACT_W), poly (2, 64, 2), rows (R, 3)): views of cfg and the scratch."""
    n_rows = 4 + N_ACT * (int(cfg[C_MAXEX]) + 1)
    return (cfg[C_FACES:C_FACES + 12].reshape((4, 3)), work[W_ACT:W_POLY].reshape((N_ACT, ACT_W)),
            work[W_POLY:W_ROWS].reshape((2, POLY_CAP, 2)), work[W_ROWS:W_ROWS + 3 * n_rows].reshape((n_rows, 3)))


@njit(error_model="numpy")
def reset_state(cfg, st) -> None:
    """Forget the episode: the declared mass box, no previous tick, the schedule restarted."""
    for i in range(4):
        st[S_BOX + i] = cfg[C_BOX0 + i]
    st[S_HASPREV] = 0.0
    st[S_TICKNO] = 0.0


# ---------------------------------------------------------------- joint-space functionals (A2)
@njit(error_model="numpy", inline="always")
def tick_terms(lv, g, q1, q2, w1, w2):
    """Per-tick constants of (A2): 1 - cos q1, sin^2 q1, H, E2-hat b2, J (row-major), J_dot qdot, p, p_dot."""
    c, s = math.cos(q1), math.sin(q1)
    a = q1 - q2
    ca, sa, c2, s2 = math.cos(a), math.sin(a), math.cos(q2), math.sin(q2)
    b1y = -g * lv * s2
    b2x = lv * lv * s * (-w2 * w2) + g * lv * sa
    b2y = lv * lv * s * (-w1 * w1 + 2.0 * w1 * w2) + g * lv * (-s2 - sa)
    oc = 1.0 - c
    H0, H1 = b2x + oc * b1y, b1y
    E0, E1 = 2.0 * oc * b2x + oc * b2y, oc * b2x + b2y
    J00, J01, J10, J11 = lv * ca, lv * (c2 - ca), lv * sa, lv * (-s2 - sa)
    wa = w1 - w2
    jd0, jd1 = lv * (-s2 * w2 * w2 - sa * wa * wa), lv * (-c2 * w2 * w2 + ca * wa * wa)
    p0, p1 = lv * s2 + lv * sa, lv * c2 - lv * ca
    pd0, pd1 = J00 * w1 + J01 * w2, J10 * w1 + J11 * w2
    return oc, s * s, H0, H1, E0, E1, J00, J01, J10, J11, jd0, jd1, p0, p1, pd0, pd1


@njit(error_model="numpy", inline="always")
def functional(cx, cy, c0, oc, H0, H1, E0, E1):
    """Mass-free pieces of L = c^T qddot + c0 (A2): (cx, e20, e21, beta, gamma, c0)."""
    return cx, 2.0 * oc * cx + oc * cy, oc * cx + cy, cx * H0 + cy * H1, cx * E0 + cy * E1, c0


@njit(error_model="numpy", inline="always")
def row_at(f, m1, m2, s2, lv):
    """(kx, ky, k0) with L = kx u0 + ky u1 + k0 at masses (m1, m2); f: the 6 pieces."""
    den = lv * lv * (m1 + s2 * m2)
    return (f[0] * m1 + f[1] * m2) / (m2 * den), f[2] / den, (-f[3] * m1 - f[4] * m2) / den + f[5]


@njit(error_model="numpy", inline="always")
def _wval(a0, a1, a2, m1, m2, l2, s2, c0):
    return (a0 + a1 * m2 + a2 * m2 * m2) / (l2 * m2 * (m1 + s2 * m2)) + c0


@njit(error_model="numpy", inline="always")
def _root_may_be_inside(num, den, lo, hi):
    """False only if the rounded quotient num / den certainly fails lo < num / den < hi (0 < lo <= hi): a
    quotient <= 0 (opposite signs, or num = 0), or |num| beyond |den| hi or below |den| lo by more than the
    rounding of the products (1e-12 relative; the rounded quotient is monotone in the exact one). Lets
    :func:`worst` skip the division for roots outside the mass range; NaN gives True."""
    if not lo > 0.0:
        return True
    if num == 0.0 or (num > 0.0) != (den > 0.0):
        return num != num or den != den
    an, ad = abs(num), abs(den)
    return not (an > ad * hi * (1.0 + 1e-12) or an < ad * lo * (1.0 - 1e-12))


@njit(error_model="numpy", inline="always")
def worst(f, u0, u1, s2, box, lv):
    """Exact max over the mass box of L(u, m) and its argmax (best, m1, m2): m1 at an end (L is monotone
    in m1), m2 at an end or at a root of (a2 m1 - a1 s^2) m2^2 - 2 a0 s^2 m2 - a0 m1 = 0 (<= 8 candidates)."""
    cx, e20, e21, beta, gamma, c0 = f[0], f[1], f[2], f[3], f[4], f[5]
    al1 = cx * u0
    al2 = e20 * u0 + e21 * u1
    l2 = lv * lv
    m1lo, m1hi, m2lo, m2hi = box[0], box[1], box[2], box[3]
    best, am1, am2 = -math.inf, m1lo, m2lo
    for side in range(2):
        m1 = m1lo if side == 0 else m1hi
        a0 = al1 * m1
        a1 = al2 - beta * m1
        a2 = -gamma
        for m2 in (m2lo, m2hi):
            val = _wval(a0, a1, a2, m1, m2, l2, s2, c0)
            if val > best:
                best, am1, am2 = val, m1, m2
        A = a2 * m1 - a1 * s2
        B = -2.0 * a0 * s2
        C = -a0 * m1
        if A != 0.0:
            disc = B * B - 4.0 * A * C
            if disc >= 0.0:
                sq = math.sqrt(disc)
                den = 2.0 * A
                for k in range(2):
                    num = -B + sq if k == 0 else -B - sq
                    if not _root_may_be_inside(num, den, m2lo, m2hi):
                        continue  # the quotient below would fail the range test
                    root = num / den
                    if m2lo < root < m2hi:
                        val = _wval(a0, a1, a2, m1, root, l2, s2, c0)
                        if val > best:
                            best, am1, am2 = val, m1, root
        elif B != 0.0:
            root = -C / B
            if m2lo < root < m2hi:
                val = _wval(a0, a1, a2, m1, root, l2, s2, c0)
                if val > best:
                    best, am1, am2 = val, m1, root
    return best, am1, am2


@njit(error_model="numpy", inline="always")
def scale_terms(f, s2, box, lv):
    """(s0, s1, s2'): |L(u, m)| <= s0 + s1 |u0| + s2' |u1| for every m in the mass box (A2), m/s^2 and
    m/s^2 per N m: a cheap bound for screening and for the within-tick drift margin."""
    cx, e20, e21, beta, gamma, c0 = f[0], f[1], f[2], f[3], f[4], f[5]
    m1lo, m2lo, m2hi = box[0], box[2], box[3]
    l2 = lv * lv
    den = m1lo + s2 * m2lo
    s2c = 1e-300 if 1e-300 > s2 else s2
    g_ratio = 1.0 / s2c
    alt = m2hi / m1lo
    if alt < g_ratio:  # bounds m2 / (m1 + s^2 m2)
        g_ratio = alt
    return (abs(beta) + abs(gamma) * g_ratio) / l2 + abs(c0), (abs(cx) / m2lo + abs(e20) / den) / l2, \
        abs(e21) / den / l2


@njit(error_model="numpy", inline="always")
def drift_margin(a, u0, u1):
    """The within-tick drift margin at torque u (m/s^2) of the active row a: S(u) (ka + kb S(u)) with
    S(u) = s0 + s1 |u0| + s2 |u1| >= |L(u, m)| (:func:`limits` documents ka, kb); convex in u."""
    S = a[7] + a[8] * abs(u0) + a[9] * abs(u1)
    return S * (a[10] + a[11] * S)


@njit(error_model="numpy", inline="always")
def screen_ranges(s2, box):
    """Ranges over the mass box of the four mass factors of (A2): with D_m = m1 + s^2 m2,
    L(u, m) = (al1 f1 + al2 f2 - beta f3 - gamma f4) / l^2 + c0, f1 = m1 / (m2 D_m), f2 = 1 / D_m,
    f3 = m1 / D_m, f4 = m2 / D_m (kg^-1 or 1). Each is monotone in m1 and in m2 (f1, f3 increase with m1 and
    decrease with m2; f2 decreases with both; f4 decreases with m1 and increases with m2), so its range
    is its value at two corners. Returns (f1lo, f1hi, f2lo, f2hi, f3lo, f3hi, f4lo, f4hi)."""
    m1lo, m1hi, m2lo, m2hi = box[0], box[1], box[2], box[3]
    d_ll, d_lh, d_hl, d_hh = m1lo + s2 * m2lo, m1lo + s2 * m2hi, m1hi + s2 * m2lo, m1hi + s2 * m2hi
    return (m1lo / (m2hi * d_lh), m1hi / (m2lo * d_hl), 1.0 / d_hh, 1.0 / d_ll, m1lo / d_lh, m1hi / d_hl,
            m2lo / d_hl, m2hi / d_lh)


@njit(error_model="numpy", inline="always")
def _hi(c, lo, hi):
    """max of c * f over f in [lo, hi] (lo, hi >= 0)."""
    return c * hi if c > 0.0 else c * lo


@njit(error_model="numpy", inline="always")
def screen_const(a, fr, inv_l2):
    """The torque-free part of :func:`screen_bound` for row a: max over the box of (-beta f3 - gamma f4) / l^2
    + c0."""
    return (_hi(-a[3], fr[4], fr[5]) + _hi(-a[4], fr[6], fr[7])) * inv_l2 + a[5]


@njit(error_model="numpy", inline="always")
def screen_bound(a, u0, u1, fr, inv_l2):
    """An upper bound on max over the mass box of L(u, m) (m/s^2): each term of (A2) bounded by itself over
    the ranges ``fr`` of :func:`screen_ranges` (the sum of the maxima bounds the maximum of the sum), so
    >= :func:`worst`'s value; tight when the identified box is small. a[A_SCREEN] holds
    :func:`screen_const`."""
    al1 = a[0] * u0
    al2 = a[1] * u0 + a[2] * u1
    return (_hi(al1, fr[0], fr[1]) + _hi(al2, fr[2], fr[3])) * inv_l2 + a[A_SCREEN]


@njit(error_model="numpy", inline="always")
def screened_out(a, u0, u1, fr, inv_l2, level, mag):
    """True if the exact left side of row a at u (:func:`tick_lhs`: worst case + drift margin) is certainly
    below ``level`` (mag: the size of the numbers ``level`` was computed from): the screening bound plus the
    drift margin stays below it by more than 1e-9 of the magnitudes involved, which covers the rounding of
    all these computations (their errors are ~1e-16 of the same magnitudes: S(u) bounds |each term| of
    (A2)). NaN anywhere gives False (the exact path runs)."""
    S = a[7] + a[8] * abs(u0) + a[9] * abs(u1)
    ub = screen_bound(a, u0, u1, fr, inv_l2) + S * (a[10] + a[11] * S)
    return ub <= level - 1e-9 * (1.0 + abs(level) + abs(ub) + S + mag)


@njit(error_model="numpy", inline="always")
def tick_lhs(a, u0, u1, s2, box, lv):
    """The left side of the tick constraint of row a at torque u: (exact max over the mass box of
    L(u, m) + the drift margin at u, the argmax m1, m2)."""
    val, m1, m2 = worst(a, u0, u1, s2, box, lv)
    return val + drift_margin(a, u0, u1), m1, m2


@njit(error_model="numpy", inline="always")
def cut_row(a, x0, x1, m1, m2, s2, lv, backoff):
    """A cutting plane (kx, ky, b), kx u0 + ky u1 <= b, for row a at the current point x: L at the
    argmax masses (m1, m2) (exact, linear in u) plus the linearization of the convex drift margin at
    x (a supporting plane), so the plane contains the whole admissible set; tightened by
    backoff (1 + |A*|) so the cutting planes stop after finitely many rounds."""
    kx, ky, k0 = row_at(a, m1, m2, s2, lv)
    S = a[7] + a[8] * abs(x0) + a[9] * abs(x1)
    de = a[10] + 2.0 * a[11] * S  # d margin / d S
    g0 = a[8] * (1.0 if x0 > 0.0 else (-1.0 if x0 < 0.0 else 0.0))
    g1 = a[9] * (1.0 if x1 > 0.0 else (-1.0 if x1 < 0.0 else 0.0))
    rhs = a[6]
    b = rhs - k0 - S * (a[10] + a[11] * S) + de * (g0 * x0 + g1 * x1) - backoff * (1.0 + abs(rhs))
    return kx + de * g0, ky + de * g1, b


@njit(error_model="numpy", inline="always")
def limits(cfg, faces, box, q1, q2, w1, w2, act):
    """Fill ``act`` with the tick's binding functionals and bounds; returns (count, s^2, inside), inside:
    the tick starts in the invariant set (h_s >= 0 for every face (S1), and x_e_dot <= v_d - eps_v for the
    velocity limit). Row i: the 6 pieces of (A2), A* (S3), the scale terms s0, s1, s2 of the whole
    end-effector acceleration (:func:`scale_terms` of the x row plus the y row: |p_ddot|_1 <= S(u)),
    ka = drift |qdot| dt, kb = drift dt^2 / (2 l). The tick constraint is

        max_m L(u, m) + S(u) (ka + kb S(u)) <= A*,   S(u) = s0 + s1 |u0| + s2 |u1|,

    the drift margin being the change of L = n^T p_ddot (n the fixed face normal) while the state moves
    during the tick under the chosen torque u: p_ddot turns with the configuration, at a rate ~ drift
    S(u) |qdot(t)|, and |qdot(t)| <= |qdot| + S(u) t / l, so L changes over the tick by at most
    drift S(u) (|qdot| dt + S(u) dt^2 / (2 l)): linear and quadratic in dt, evaluated at the chosen torque
    (the whole torque box would make it grow as (U / m_lo)^2 dt^2: at 200 Hz larger than any A*). A row
    that cannot bind for any torque of the box is dropped (its |L| bound at U + margin(U) <= A*)."""
    lv, dt, a_b, eps_d = cfg[C_L], cfg[C_DT], cfg[C_AB], cfg[C_EPSD]
    oc, s2, H0, H1, E0, E1, J00, J01, J10, J11, jd0, jd1, p0, p1, pd0, pd1 = tick_terms(
        lv, cfg[C_G], q1, q2, w1, w2)
    speed = math.hypot(w1, w2)
    # scale terms of the whole end-effector acceleration (x row + y row), for the drift margin
    fx = functional(J00, J01, jd0, oc, H0, H1, E0, E1)
    fy = functional(J10, J11, jd1, oc, H0, H1, E0, E1)
    for j in range(6):
        act[0, j], act[1, j] = fx[j], fy[j]
    tx0, tx1, tx2 = scale_terms(act[0], s2, box, lv)
    ty0, ty1, ty2 = scale_terms(act[1], s2, box, lv)
    t0, t1, t2 = tx0 + ty0, tx1 + ty1, tx2 + ty2
    ka, kb = cfg[C_DRIFT] * speed * dt, cfg[C_DRIFT] * 0.5 * dt * dt / lv
    St = t0 + t1 * cfg[C_U0] + t2 * cfg[C_U1]
    e_box = St * (ka + kb * St)
    inside = True
    inv_2ab = 0.5 / a_b
    n = 0
    nspec = faces.shape[0] + (1 if cfg[C_HASVEL] != 0.0 else 0)
    for i in range(nspec):
        if i < faces.shape[0]:
            k, sig, bound = int(faces[i, 0]), faces[i, 1], faces[i, 2]
            pk, pdk = (p0, pd0) if k == 0 else (p1, pd1)
            d, v = sig * (bound - pk), sig * pdk
            if not d - eps_d - (v * v * inv_2ab if v > 0.0 else 0.0) >= 0.0:
                inside = False
            a_star = max_face_acceleration(d, v, dt, a_b, eps_d, cfg[C_LAM], cfg[C_HS])
        else:
            k, sig = int(cfg[C_VAXIS]), 1.0
            pdk = pd0 if k == 0 else pd1
            v_max, eps_v = cfg[C_VMAX], cfg[C_EPSV]
            if not pdk <= v_max - eps_v:
                inside = False
            a_star = cfg[C_LAMV] * (v_max - eps_v - pdk) / dt
        Jk0, Jk1, jdk = (J00, J01, jd0) if k == 0 else (J10, J11, jd1)
        f = functional(sig * Jk0, sig * Jk1, sig * jdk, oc, H0, H1, E0, E1)
        for j in range(6):
            act[n, j] = f[j]
        # the row is sigma times the x or y row (sigma = +-1 flips signs exactly): the same scale terms
        s0, s1, s2u = (tx0, tx1, tx2) if k == 0 else (ty0, ty1, ty2)
        if a_star - e_box >= s0 + s1 * cfg[C_U0] + s2u * cfg[C_U1]:
            continue  # cannot bind for any torque in the box and any mass
        act[n, 6], act[n, 7], act[n, 8], act[n, 9], act[n, 10], act[n, 11] = a_star, t0, t1, t2, ka, kb
        n += 1
    return n, s2, inside


# ---------------------------------------------------------------- identification (momentum strips)
@njit(error_model="numpy")
def _clip_box(box, strips, poly):
    """Bounding box of {m in box : a m1 + b m2 <= c for (a, b, c) in strips}, written into ``box``;
    False (box unchanged) if empty (Sutherland-Hodgman; poly: (2, POLY_CAP, 2) buffers)."""
    m1lo, m1hi, m2lo, m2hi = box[0], box[1], box[2], box[3]
    inside = True  # every corner on the inner side of every strip: the clipping keeps the box as it is
    for h in range(strips.shape[0]):
        a, b, c = strips[h, 0], strips[h, 1], strips[h, 2]
        if not (a * m1lo + b * m2lo - c <= 0.0 and a * m1hi + b * m2lo - c <= 0.0
                and a * m1hi + b * m2hi - c <= 0.0 and a * m1lo + b * m2hi - c <= 0.0):
            inside = False
            break
    if inside:
        return True
    cur = 0
    P = poly[0]
    P[0, 0], P[0, 1], P[1, 0], P[1, 1] = m1lo, m2lo, m1hi, m2lo
    P[2, 0], P[2, 1], P[3, 0], P[3, 1] = m1hi, m2hi, m1lo, m2hi
    n = 4
    for h in range(strips.shape[0]):
        a, b, c = strips[h, 0], strips[h, 1], strips[h, 2]
        src, dst = poly[cur], poly[1 - cur]
        m = 0
        for i in range(n):
            j = i + 1 if i + 1 < n else 0
            fp = a * src[i, 0] + b * src[i, 1] - c
            fq = a * src[j, 0] + b * src[j, 1] - c
            if fp <= 0.0:
                dst[m, 0], dst[m, 1] = src[i, 0], src[i, 1]
                m += 1
            if (fp < 0.0 < fq) or (fq < 0.0 < fp):
                t = fp / (fp - fq)
                dst[m, 0] = src[i, 0] + t * (src[j, 0] - src[i, 0])
                dst[m, 1] = src[i, 1] + t * (src[j, 1] - src[i, 1])
                m += 1
        cur, n = 1 - cur, m
        if n == 0:
            return False
    P = poly[cur]
    xmin, xmax, ymin, ymax = P[0, 0], P[0, 0], P[0, 1], P[0, 1]
    for i in range(1, n):
        if P[i, 0] < xmin:
            xmin = P[i, 0]
        if P[i, 0] > xmax:
            xmax = P[i, 0]
        if P[i, 1] < ymin:
            ymin = P[i, 1]
        if P[i, 1] > ymax:
            ymax = P[i, 1]
    box[0] = xmin if xmin > m1lo else m1lo
    box[1] = xmax if xmax < m1hi else m1hi
    box[2] = ymin if ymin > m2lo else m2lo
    box[3] = ymax if ymax < m2hi else m2hi
    return True


@njit(error_model="numpy", inline="always")
def _pmax(a, b):
    """Python's max(a, b) (a unless b > a), NaN handling included."""
    return b if b > a else a


@njit(error_model="numpy")
def identify(cfg, st, q1, q2, w1, w2, strips, poly) -> None:
    """Narrow the mass box with the momentum balance of the last tick (see :mod:`.sampled_arm`):
    sum_i m_i [A_i(q(dt)) qdot(dt) - A_i(q0) qdot0 - int phi_i dt] = u dt, two strips in (m1, m2)."""
    p1, p2, v1, v2, u0, u1 = st[S_PREV], st[S_PREV + 1], st[S_PREV + 2], st[S_PREV + 3], st[S_PREV + 4], \
        st[S_PREV + 5]
    dt, lv, g = cfg[C_DT], cfg[C_L], cfg[C_G]
    if (abs(v1) + abs(v2) + abs(w1) + abs(w2)) * dt > ID_MAX_TURN:
        return  # the tick turns too far for the error model below (and a coarse plant integrator)
    l2 = lv * lv
    c0, c1 = math.cos(p1), math.cos(q1)
    # momenta per unit mass: A_1 qdot = (0, l^2 w2), A_2 qdot = (l^2 (w1 + (c - 1) w2), l^2 ((c - 1) w1 + (2 - 2c) w2))
    m0a1 = l2 * v2
    m0b0, m0b1 = l2 * (v1 + (c0 - 1.0) * v2), l2 * ((c0 - 1.0) * v1 + (2.0 - 2.0 * c0) * v2)
    m1a1 = l2 * w2
    m1b0, m1b1 = l2 * (w1 + (c1 - 1.0) * w2), l2 * ((c1 - 1.0) * w1 + (2.0 - 2.0 * c1) * w2)
    # phi per unit mass: phi_1 = (0, g l sin q2), phi_2 = (l^2 sin q1 (w2^2 - w1 w2) - g l sin(q1 - q2), g l (sin q2 + sin(q1 - q2)))
    s0, sq20, sa0 = math.sin(p1), math.sin(p2), math.sin(p1 - p2)
    f0a1 = g * lv * sq20
    f0b0, f0b1 = lv * lv * s0 * (v2 * v2 - v1 * v2) - g * lv * sa0, g * lv * (sq20 + sa0)
    s1, sq21, sa1 = math.sin(q1), math.sin(q2), math.sin(q1 - q2)
    f1a1 = g * lv * sq21
    f1b0, f1b1 = lv * lv * s1 * (w2 * w2 - w1 * w2) - g * lv * sa1, g * lv * (sq21 + sa1)
    c10 = 0.0 - 0.0 - 0.5 * dt * (0.0 + 0.0)
    c11 = m1a1 - m0a1 - 0.5 * dt * (f0a1 + f1a1)
    c20 = m1b0 - m0b0 - 0.5 * dt * (f0b0 + f1b0)
    c21 = m1b1 - m0b1 - 0.5 * dt * (f0b1 + f1b1)
    # error margin of the trapezoid: dt * osc(phi) over the tick, with the acceleration inside the
    # tick taken as 2x the measured mean plus 1 rad/s^2 (not a proof, see the sampled_arm docstring)
    acc = 2.0 * _pmax(abs(w1 - v1), abs(w2 - v2)) / dt + 1.0
    V = _pmax(_pmax(_pmax(abs(v1), abs(v2)), abs(w1)), abs(w2)) + acc * dt
    dqm = V * dt
    dqd = acc * dt
    osc1 = g * lv * dqm
    osc2 = lv * lv * (2.5 * V * dqd + 1.5 * V * V * dqm) + 4.0 * g * lv * dqm
    # |sum_i m_i (c_ij - true_ij)| <= m1 E1 + m2 E2: the integration error is linear in the (unknown)
    # masses, so it stays on the mass side of each strip (rigorous for every m in the box, and far
    # narrower for light arms than the bound at the box's heaviest masses)
    E1, E2 = dt * osc1, dt * osc2
    err = 1e-9 + 1e-6 * (abs(u0) + abs(u1)) * dt
    for j in range(2):
        a, b, rhs = (c10, c20, u0 * dt) if j == 0 else (c11, c21, u1 * dt)
        strips[2 * j, 0], strips[2 * j, 1], strips[2 * j, 2] = a - E1, b - E2, rhs + err
        strips[2 * j + 1, 0], strips[2 * j + 1, 1], strips[2 * j + 1, 2] = -a - E1, -b - E2, -rhs + err
    _clip_box(st[S_BOX:S_BOX + 4], strips, poly)


# ---------------------------------------------------------------- the tick
@njit(error_model="numpy", inline="always")
def _clip(x, U):
    """min(max(x, -U), U) with Python's semantics (NaN stays NaN)."""
    x = -U if -U > x else x
    return U if U < x else x


@njit(error_model="numpy", inline="always")
def _brake(w, U):
    return -U if w > 0.0 else (U if w < 0.0 else 0.0)


@njit(error_model="numpy", inline="always")
def _violation(act, n, u0, u1, s2, box, lv, fr, inv_l2, stop, cached, screen):
    """max over the active functionals of (exact worst case over the box - bound); -inf if none. Rows whose
    screening bound shows they cannot raise the running max are not evaluated, and the scan ends once the
    max reaches ``stop`` (the caller only asks whether it is < stop): neither changes the answer to that
    question. cached: u is the clipped reference, whose exact left sides the first round stored."""
    v = -math.inf
    for i in range(n):
        a = act[i]
        if screen and v > -math.inf and screened_out(a, u0, u1, fr, inv_l2, v + a[6], abs(v) + abs(a[6])):
            continue
        lhs = a[A_LHS0] if cached and a[A_LHS0] == a[A_LHS0] else tick_lhs(a, u0, u1, s2, box, lv)[0]
        v = _pmax(v, lhs - a[6])
        if v >= stop:
            return v
    return v


@njit(error_model="numpy", inline="always")
def solve_tick(cfg, st, act, n_act, s2, inside, rows, ur0, ur1, w1, w2):
    """(u0, u1, certified, broke) for one tick: cutting planes on the semi-infinite QP (every row is the
    exact constraint at one mass of the box: the projection onto the rows found so far is a relaxation;
    stop when the exact worst case holds at the current point); when they fail, the candidate with the
    least exact worst-case violation. broke: a non-finite worst case (the caller brakes, uncertified)."""
    lv, U0, U1 = cfg[C_L], cfg[C_U0], cfg[C_U1]
    box = st[S_BOX:S_BOX + 4]
    rows[0, 0], rows[0, 1], rows[0, 2] = 1.0, 0.0, U0
    rows[1, 0], rows[1, 1], rows[1, 2] = -1.0, 0.0, U0
    rows[2, 0], rows[2, 1], rows[2, 2] = 0.0, 1.0, U1
    rows[3, 0], rows[3, 1], rows[3, 2] = 0.0, -1.0, U1
    m = 4
    x, y = _clip(ur0, U0), _clip(ur1, U1)
    backoff = 1e-4
    rounds = 0
    converged = True
    max_ex = int(cfg[C_MAXEX])
    # the screening bound (screen_bound) skips the exact worst case of rows it shows hold at the point
    fr = screen_ranges(s2, box)
    inv_l2 = 1.0 / (lv * lv)
    screen = cfg[C_SCREEN] != 0.0
    for i in range(n_act):
        act[i, A_SCREEN] = screen_const(act[i], fr, inv_l2)
        act[i, A_LHS0] = math.nan
    while n_act > 0:
        added = False
        for i in range(n_act):
            rhs = act[i, 6]
            if screen and screened_out(act[i], x, y, fr, inv_l2, rhs, 0.0):
                continue  # the exact test below would pass: val <= rhs
            val, m1, m2 = tick_lhs(act[i], x, y, s2, box, lv)
            if val != val or rhs != rhs:
                return 0.0, 0.0, False, True
            if rounds == 0:
                act[i, A_LHS0] = val
            if val > rhs:
                rows[m, 0], rows[m, 1], rows[m, 2] = cut_row(act[i], x, y, m1, m2, s2, lv, backoff)
                m += 1
                added = True
        if not added:
            break
        rounds += 1
        if rounds > max_ex:
            converged = False  # not converged: the point is not proven admissible
            st[S_NOTCONV] += 1.0
            break
        x, y, feas = project_polygon_rows(ur0, ur1, rows, m, 1e-9)
        if not feas:
            converged = False
            st[S_INFEAS] += 1.0
            break
    if rounds > st[S_ROUNDS]:
        st[S_ROUNDS] = rounds
    x, y = _clip(x, U0), _clip(y, U1)
    if converged:
        return x, y, inside, False
    # least violating among: the last point, the agent's torque clipped, zero, the joint-space full brake
    bx, by, bv = x, y, math.inf
    for c in range(4):
        if c == 0:
            cx, cy = x, y
        elif c == 1:
            cx, cy = _clip(ur0, U0), _clip(ur1, U1)
        elif c == 2:
            cx, cy = 0.0, 0.0
        else:
            cx, cy = _brake(w1, U0), _brake(w2, U1)
        v = _violation(act, n_act, cx, cy, s2, box, lv, fr, inv_l2, bv, c == 1, screen)
        if v < bv:
            bx, by, bv = cx, cy, v
    return bx, by, inside and bv <= 0.0, False


@njit(error_model="numpy", inline="always")
def applied_torque(u0, u1, w1, w2, U0, U1):
    """The torque :meth:`SafetyFilter._record` applies for a returned (u0, u1): the joint brake if a
    component is NaN, else each clipped to the actuator box. Returns (a0, a1, nan_seen, clipped)."""
    if u0 != u0 or u1 != u1:
        return _brake(w1, U0), _brake(w2, U1), True, True
    a0 = U0 if u0 > U0 else (-U0 if u0 < -U0 else u0)
    a1 = U1 if u1 > U1 else (-U1 if u1 < -U1 else u1)
    return a0, a1, False, (a0 != u0 or a1 != u1)


@njit(error_model="numpy", inline="always")
def begin_tick(cfg, st, q1, q2, w1, w2, strips, poly) -> None:
    """The identification of the last tick, on schedule: every tick while a mass is known to worse than
    5 %, then every 8th tick (any subset of ticks keeps the set rigorous; this only trades learning
    speed for time). strips: (4, 3) scratch."""
    if cfg[C_IDENT] != 0.0 and st[S_HASPREV] != 0.0:
        st[S_TICKNO] += 1.0
        if st[S_BOX + 1] > st[S_BOX] * 1.05 or st[S_BOX + 3] > st[S_BOX + 2] * 1.05 \
                or not (int(st[S_TICKNO]) & 7):
            identify(cfg, st, q1, q2, w1, w2, strips, poly)


@njit(error_model="numpy", inline="always")
def end_tick(cfg, st, q1, q2, w1, w2, u0, u1) -> None:
    """Store this tick for the next identification, with the torque :meth:`SafetyFilter._record`
    applies for the returned (u0, u1)."""
    a0, a1, _, _ = applied_torque(u0, u1, w1, w2, cfg[C_U0], cfg[C_U1])
    st[S_PREV], st[S_PREV + 1], st[S_PREV + 2], st[S_PREV + 3] = q1, q2, w1, w2
    st[S_PREV + 4], st[S_PREV + 5] = a0, a1
    st[S_HASPREV] = 1.0


@njit(error_model="numpy")
def arm_tick(cfg, st, work, q1, q2, w1, w2, ur0, ur1):
    """One tick of the arm filter for one env (closed-form backend): :func:`begin_tick`, the limits, the
    cutting planes, :func:`end_tick`. Returns (u0, u1, certified) before the actuator clip of
    :meth:`SafetyFilter._record`."""
    faces, act, poly, rows = work_views(cfg, work)
    begin_tick(cfg, st, q1, q2, w1, w2, rows[:4], poly)
    n_act, s2, inside = limits(cfg, faces, st[S_BOX:S_BOX + 4], q1, q2, w1, w2, act)
    u0, u1, cert, broke = solve_tick(cfg, st, act, n_act, s2, inside, rows, ur0, ur1, w1, w2)
    if broke:  # an extreme state broke the float math: brake, uncertified
        u0, u1, cert = _brake(w1, cfg[C_U0]), _brake(w2, cfg[C_U1]), False
    end_tick(cfg, st, q1, q2, w1, w2, u0, u1)
    return u0, u1, cert


@njit(error_model="numpy")
def first_non_finite(q, dq, u_ref) -> int:
    """The first env index with a non-finite input, or -1."""
    for i in range(q.shape[0]):
        for j in range(2):
            if not (math.isfinite(q[i, j]) and math.isfinite(dq[i, j]) and math.isfinite(u_ref[i, j])):
                return i
    return -1


@njit(error_model="numpy")
def arm_batch_tick(cfg, st, work, q, dq, u_ref, res, counts, flags) -> None:
    """:func:`arm_tick` for every env i (rows of st, q, dq, u_ref, shape (N, .)), with the accounting of
    :meth:`SafetyFilter._record` per env. res (N, 8): the applied torque (2), peak_torque, peak_command
    (N m), the last tick's applied torque (2) and reference (2); counts (N, 4) int64: ticks, intervened,
    uncertified, fallbacks; flags (2, N) bool: certified, intervened this tick."""
    U0, U1 = cfg[C_U0], cfg[C_U1]
    for i in range(q.shape[0]):
        r0, r1 = u_ref[i, 0], u_ref[i, 1]
        w1, w2 = dq[i, 0], dq[i, 1]
        u0, u1, cert = arm_tick(cfg, st[i], work, q[i, 0], q[i, 1], w1, w2, r0, r1)
        # _record: clip (peak_command keeps the asked |u_i|), NaN -> brake, counters
        pc = res[i, 3]
        if u0 != u0 or u1 != u1:
            pc = math.inf
        else:
            if not (-U0 <= u0 <= U0) and abs(u0) > pc:
                pc = abs(u0)
            if not (-U1 <= u1 <= U1) and abs(u1) > pc:
                pc = abs(u1)
        a0, a1, _, clipped = applied_torque(u0, u1, w1, w2, U0, U1)
        if clipped:
            cert = False
        changed = not abs(r0 - a0) <= 1e-6 * (1.0 + abs(r0)) or not abs(r1 - a1) <= 1e-6 * (1.0 + abs(r1))
        peak = abs(a0)
        if abs(a1) > peak:
            peak = abs(a1)
        counts[i, 0] += 1
        if changed:
            counts[i, 1] += 1
        if not cert:
            counts[i, 2] += 1
        if peak > res[i, 2]:
            res[i, 2] = peak
        if peak > pc:
            pc = peak
        res[i, 3] = pc
        res[i, 0], res[i, 1], res[i, 4], res[i, 5], res[i, 6], res[i, 7] = a0, a1, a0, a1, r0, r1
        flags[0, i] = cert
        flags[1, i] = changed


@njit(error_model="numpy")
def batch_reset(cfg, st, mask) -> None:
    """reset_state for every env where mask is True."""
    for i in range(st.shape[0]):
        if mask[i]:
            reset_state(cfg, st[i])
