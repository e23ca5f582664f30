"""A certified braking authority a_b: a proven lower bound by branch and bound over state boxes.

The braking barrier of every position face (:mod:`safe_energy_gym.cbf.braking`, (S1)),
h_s = d - eps_d - v_+^2 / (2 a_b), needs, from every state it admits, a torque of the actuator box
|u_i| <= u_max_i whose face acceleration (notes, section 1)

    L(u, s; x) = c(x)^T qdd + c0(x),   qdd = D(q, s)^-1 (u - b(q, qd, s))

is <= -a_b for EVERY scale vector s of the box S. This module computes

    a_cert <= min over x in R of  max over u in U_cand of  min over s in S of  -L(u, s; x)        (A1)

rigorously, for each position face f (and for pairs of faces, one torque for both), where (notation of
the general filter, :mod:`.general`; task face: c = sigma J_k^T, c0 = sigma (J_dot qd)_k; joint face:
c = sigma e_j, c0 = 0)

- R = R(a_reg): the region the barrier admits at the braking rate a_reg: q in the position set (joint
  limits, task point in the task box), and for every position face g its speed v_g <= sqrt(2 a_reg
  max(d_g - eps_d, 0)) (so v = 0 at a face); joint speeds are enclosed by the joint faces' own bounds or,
  for a model with n = k (task point of n coordinates, e.g. the arm), by Cramer's rule J qd = v on each
  q-box (a box whose det J encloses 0 is split further);
- U_cand: the torques u_max * t, t in {-1, 0, 1}^n \\ {0} (the vertices of the torque box, where each
  fixed-s optimum lies, and the edge and face midpoints, for pairs), and per face (and per pair, the sum
  of the normals) the largest torque of the box along -c(x_c) at shares 1, 1/2, 1/4 (a task-space force
  along the normal: it excites no light mode of the inertia); for a pair, also the LP torque that
  maximizes the smaller deceleration of the two faces at the box centre (from the Bernstein rows there);
- the minimum over x is bounded by branch and bound over boxes X = Q x V (joint angles, joint speeds):
  boxes are bisected (the widest dimension; joint speeds, rad/s, weighted by ``speed_weight`` against
  rad, and only once the angles are narrower than 0.04 rad) while their bound is below the target (or
  below (1 - rel_tol) x the smallest value found at box centres), until a budget ends: the minimum over
  the leaves is a valid bound whenever it stops. A centre value below the target proves the target
  unreachable with these candidates and stops early.

The bound on one box, ``form="centred"`` (default, :class:`_CentredEvaluator`), (A4):
  (i) at the centre angles q0 and EVERY speed of V: b(q0, qd, s) and J_dot qd are quadratic in qd
  (Coriolis, centrifugal, viscous; checked on the model at construction), so the Bernstein coefficients
  (bernstein.py, (B1)-(B2)) of the det-scaled face condition

      Q(s; x) = c^T adj(D(s)) (u - b(s)) + (c0 + a) det D(s) <= 0   <=>   L(u, s; x) <= -a   (det D > 0)   (A2)

  are quadratic in qd; their monomial coefficients come exactly from the model at 1 + 4n + n(n-1)/2
  speed points (polarization) and each coefficient's maximum over V from the monomials' exact ranges:
  max over each scale sub-box and V of L(u, s; q0, qd) by the mediant bound max_k num_k / det_k;
  (ii) from q0 to any q of Q at the same qd, the filter's (M4')-(M5) (:func:`.margins.capped_tick_margins`):
  qdd(q, qd) - qdd(q0, qd) = -D(q, s)^-1 (dD qdd(q0, qd) + db) holds for one torque at any two states, with
  the caps |qdd_j(q0, qd, u, s)| over V from (i), dD from ``model.enclose`` over Q, and db, d(J_dot qd)
  bounded uniformly over V from the enclosures over Q at the polarization points (the quadratic
  coefficients' points at speed 1e3 rad/s, so the speed-free part leaks in divided by 1e6).
  ``form="interval"`` (:class:`_Evaluator`, (A3)): interval arithmetic on the enclosure over X of the grid
  values of Q itself (looser: the adjugate's entries are enclosed independently).
  Either way the box's value for a candidate is the largest a with (A2) on every sub-box of S.

**Fixed point in a_b.** R grows with a_reg, so the certified value m(a_reg) over R(a_reg) does not
increase with a_reg. If m(a_reg) >= a_reg, a_b = a_reg is certified; if 0 < m(a_reg) < a_reg, a_b = m(a_reg)
is certified too (R(m) is inside R(a_reg), where the bound holds). :func:`certified_braking_authority`
verifies a target a_reg (boxes are refined only while their bound is below it, so a target well below
the true authority is cheap) or, without one, tries increasing shares of a sampled estimate.

**What is proven** (assumptions: the model's enclosures are rigorous, D_i PSD, s > 0, float rounding
covered by a relative 1e-12 per interval operation, 1e-10 on the Bernstein transform and 1e-9 on the
float64 Bernstein coefficients at the centre, not interval-verified, as in the filter):
- single faces: from every state of R(a_b), some torque of the box decelerates toward the face by at
  least a_b for every s in S, at the tick start state;
- pairs (``pairs="near"``): on the part of R(a_b) where both faces are approached (v > 0) and their
  barriers are nearly tight, h_s <= ``pair_distance`` for both (a box corner approached diagonally, a joint limit with a task face,
  two joint limits: where both may demand braking at once), ONE torque decelerates toward both by at
  least a_b for every s. Pairs whose near set is empty (opposite faces of one axis) are reported as such.

**What is not proven here**: how much L changes during the tick (the filter's within-tick margin e, a
separate condition: the filter needs a_b <= a_cert - e for its brake, which is why it should use a share
kappa < 1 of a_cert); triples of faces; that the brake respects the one-tick condition of the faces it
does not brake (e.g. the opposite face within one tick at the light corner, where a full-torque brake
reaches 1e4 m/s^2); velocity faces (VelocityLimit, JointVelocityLimits), which only shrink R and are
ignored (conservative). Joints without limits on a model with n > k have speeds the barrier does not
bound: such a region is rejected with an error.

**Measured** (ArmReach-v0 defaults: box (-0.4, 0.8)-(0.4, 1.6) m, 0.1-10 kg per link, u_max 1000 N m; a
loaded 2-core machine): single faces verified at a_b = 3 m/s^2 (6,771 boxes, about 100 s; sampled
authority over R(3): 41.7 m/s^2) and not within 20,000 boxes at 10; upper box corners (pairs) verified at
0.5, 1.0 and 1.5, not within budget at 3; lower corners (x face + y lower face) not verified at 0.5, 1.0
or 1.5 (240-300 s per pair; the best centre values stay at 1.66 m/s^2, the box bounds below 0), and the
sampled authority of one torque for both there is 1.9 m/s^2 (so a_b = 3 has no pair authority there). The
3-link ChainReach-v0 chain (0.1-10 kg per rod, armature 0.01) is not certified: the relative drift
bound over a 0.002 rad box already exceeds the light corners' margin. Cache the result
(:func:`certified_braking_authority_for_spec` with ``cache_dir``): it is far above 10 s.
"""

from __future__ import annotations

import itertools
import math
import os
import time

import numpy as np

from ...errors import InvalidParameterError
from ..constraints import JointLimits, PositionLimits
from .bernstein import BernsteinGrid, split_box

SLACK = 1e-12
TINY = 1e-300
TRANSFORM_SLACK = 1e-10


# ---------------------------------------------------------------------- interval arrays (lo, hi)
def _widen(lo, hi):
    return lo - (SLACK * np.abs(lo) + TINY), hi + (SLACK * np.abs(hi) + TINY)


def _add(a, b):
    return _widen(a[0] + b[0], a[1] + b[1])


def _sub(a, b):
    return _widen(a[0] - b[1], a[1] - b[0])


def _mul(a, b):
    p1, p2, p3, p4 = a[0] * b[0], a[0] * b[1], a[1] * b[0], a[1] * b[1]
    return _widen(np.minimum(np.minimum(p1, p2), np.minimum(p3, p4)), np.maximum(np.maximum(p1, p2), np.maximum(p3, p4)))


def _scale(a, k):
    """k * a for a real array k (any sign)."""
    x, y = a[0] * k, a[1] * k
    return _widen(np.minimum(x, y), np.maximum(x, y))


def _neg(a):
    return (-a[1], -a[0])


def _det(M):
    """Interval determinant of a small matrix (nested list of interval pairs) by Laplace expansion."""
    n = len(M)
    if n == 1:
        return M[0][0]
    if n == 2:
        return _sub(_mul(M[0][0], M[1][1]), _mul(M[0][1], M[1][0]))
    out = None
    for j in range(n):
        minor = [[M[i][m] for m in range(n) if m != j] for i in range(1, n)]
        term = _mul(M[0][j], _det(minor))
        if j % 2:
            term = _neg(term)
        out = term if out is None else _add(out, term)
    return out


def _adjugate(M):
    """Interval adjugate adj(M)[i][j] = (-1)^(i+j) det(minor_ji)."""
    n = len(M)
    if n == 1:
        one = np.ones_like(M[0][0][0])
        return [[(one, one)]]
    adj = [[None] * n for _ in range(n)]
    for i in range(n):
        for j in range(n):
            minor = [[M[r][m] for m in range(n) if m != i] for r in range(n) if r != j]
            d = _det(minor)
            adj[i][j] = _neg(d) if (i + j) % 2 else d
    return adj


# ---------------------------------------------------------------------- faces and the region
def position_faces(spec) -> list[tuple]:
    """The position faces of a :class:`~safe_energy_gym.cbf.spec.SafetySpec` in the general filter's layout
    (kind 0 = position, task axis k or None, joint j or None, sigma, bound): every PositionLimits face of the
    constraints and the workspace (d = sigma (bound - p_k)) and every finite JointLimits face (d = sigma (bound - q_j))."""
    cons = list(spec.constraints)
    if spec.workspace is not None and spec.workspace not in cons:
        cons.append(spec.workspace)
    faces = []
    for c in cons:
        if isinstance(c, PositionLimits):
            for k in range(c.dim):
                faces.append((0, k, None, 1.0, float(c.upper[k])))
                faces.append((0, k, None, -1.0, float(c.lower[k])))
        elif isinstance(c, JointLimits):
            for j in range(c.dim):
                if math.isfinite(c.upper[j]):
                    faces.append((0, None, j, 1.0, float(c.upper[j])))
                if math.isfinite(c.lower[j]):
                    faces.append((0, None, j, -1.0, float(c.lower[j])))
    return faces


def _face_name(f) -> str:
    _, k, j, sg, bound = f
    side = "upper" if sg > 0 else "lower"
    return f"task axis {k} {side} ({bound:g})" if k is not None else f"joint {j} {side} ({bound:g})"


class _Boxes:
    """A batch of N state boxes and their stacked enclosures (all (lo, hi) pairs of arrays)."""

    def __init__(self, model, qlo, qhi, dqlo, dqhi):
        self.qlo, self.qhi, self.dqlo, self.dqhi = qlo, qhi, dqlo, dqhi
        encs = [model.enclose(a, b, c, d) for a, b, c, d in zip(qlo, qhi, dqlo, dqhi, strict=True)]

        def st(get):
            return (np.array([np.asarray(get(e)[0], dtype=float) for e in encs]),
                    np.array([np.asarray(get(e)[1], dtype=float) for e in encs]))

        self.D0 = st(lambda e: e.D0)  # (N, n, n)
        p = len(encs[0].D) if encs else 0
        self.D = [st(lambda e, i=i: e.D[i]) for i in range(p)]  # p x (N, n, n)
        self.b0 = st(lambda e: e.b0)  # (N, n)
        self.b = [st(lambda e, i=i: e.b[i]) for i in range(p)]
        self.p = st(lambda e: e.p)  # (N, k)
        self.J = st(lambda e: e.J)  # (N, k, n)
        self.jd = st(lambda e: e.jd)  # (N, k)


def _face_terms(boxes: _Boxes, face, n: int):
    """(c (lo, hi) each (N, n), c0 (lo, hi) each (N,), d (lo, hi), v (lo, hi)) of a face over the boxes."""
    _, k, j, sg, bound = face
    N = boxes.qlo.shape[0]
    if k is not None:
        c = _scale((boxes.J[0][:, k, :], boxes.J[1][:, k, :]), sg)
        c0 = _scale((boxes.jd[0][:, k], boxes.jd[1][:, k]), sg)
        d = _scale(_sub((np.full(N, bound), np.full(N, bound)), (boxes.p[0][:, k], boxes.p[1][:, k])), sg)
        v = (np.zeros(N), np.zeros(N))
        for m in range(n):
            v = _add(v, _mul((c[0][:, m], c[1][:, m]), (boxes.dqlo[:, m], boxes.dqhi[:, m])))
    else:
        e = np.zeros((N, n))
        e[:, j] = sg
        c = (e, e.copy())
        c0 = (np.zeros(N), np.zeros(N))
        if sg > 0:
            d = (bound - boxes.qhi[:, j], bound - boxes.qlo[:, j])
            v = (boxes.dqlo[:, j], boxes.dqhi[:, j])
        else:
            d = (boxes.qlo[:, j] - bound, boxes.qhi[:, j] - bound)
            v = (-boxes.dqhi[:, j], -boxes.dqlo[:, j])
    return c, c0, d, v


# ---------------------------------------------------------------------- the bound on one batch of boxes
class _Evaluator:
    """Certified decelerations (A3) of the candidate torques over batches of state boxes."""

    def __init__(self, model, u_max, scale_lo, scale_hi, splits: int):
        self.model = model
        self.n = int(model.n)
        self.pn = int(model.n_params)
        self.U = np.asarray(u_max, dtype=float)
        self.grid = BernsteinGrid(self.pn, self.n)
        self.sub_lo, self.sub_hi = split_box(scale_lo, scale_hi, splits)
        self.K = self.sub_lo.shape[0]
        self.S = self.grid.points(self.sub_lo, self.sub_hi)  # (KG, p)
        t = [v for v in itertools.product((-1.0, 0.0, 1.0), repeat=self.n) if any(v)]
        self.cands = np.array(t) * self.U[None, :]  # (C, n)

    def _candidates(self, boxes: _Boxes, face_list) -> list:
        """Candidate torques, each (n,) or per box (n, N): the fixed set ``cands`` and, per face of
        ``face_list`` and for their sum, the largest torque of the box along -c(x_c) (c at the box centre's
        enclosure midpoint): a task-space force along the face normal, which excites no light mode."""
        out = [u for u in self.cands]
        mids = []
        for face in face_list:
            c = _face_terms(boxes, face, self.n)[0]
            mids.append(0.5 * (c[0] + c[1]))  # (N, n)
        dirs = mids + ([sum(mids)] if len(mids) > 1 else [])
        for cm in dirs:
            with np.errstate(divide="ignore"):
                t = np.min(np.where(np.abs(cm) > 0.0, self.U[None, :] / np.abs(cm), np.inf), axis=1)  # (N,)
            t = np.where(np.isfinite(t), t, 0.0)
            for share in (1.0, 0.5, 0.25):
                out.append((-share * t[:, None] * cm).T)  # (n, N)
        return out

    def _matrices(self, boxes: _Boxes):
        """Interval D(x, s_g) (n x n nested, each (KG, N)) and b(x, s_g) (n, each (KG, N))."""
        n, S = self.n, self.S
        D = [[None] * n for _ in range(n)]
        for i in range(n):
            for j in range(n):
                lo = np.broadcast_to(boxes.D0[0][None, :, i, j], (S.shape[0], boxes.D0[0].shape[0])).copy()
                hi = np.broadcast_to(boxes.D0[1][None, :, i, j], lo.shape).copy()
                for m, Dm in enumerate(boxes.D):  # s >= 0: s * [lo, hi] = [s lo, s hi]
                    lo = lo + S[:, m, None] * Dm[0][None, :, i, j]
                    hi = hi + S[:, m, None] * Dm[1][None, :, i, j]
                D[i][j] = _widen(lo, hi)
        b = []
        for i in range(n):
            lo = np.broadcast_to(boxes.b0[0][None, :, i], (S.shape[0], boxes.b0[0].shape[0])).copy()
            hi = np.broadcast_to(boxes.b0[1][None, :, i], lo.shape).copy()
            for m, bm in enumerate(boxes.b):
                lo = lo + S[:, m, None] * bm[0][None, :, i]
                hi = hi + S[:, m, None] * bm[1][None, :, i]
            b.append(_widen(lo, hi))
        return D, b

    def _bernstein(self, val):
        """Enclosure (lo, hi) of the Bernstein coefficients (KG, N) from enclosed grid values (KG, N)."""
        mid = 0.5 * (val[0] + val[1])
        rad = 0.5 * (val[1] - val[0])
        bm = self.grid.transform(mid, self.K)
        br = self.grid.transform(rad, self.K, absolute=True)
        br = br + TRANSFORM_SLACK * self.grid.transform(np.abs(mid) + rad, self.K, absolute=True) + TINY
        return bm - br, bm + br

    def decelerations(self, boxes: _Boxes, face_list, groups=None) -> np.ndarray:
        """(F, C, N): for each face of ``face_list``, candidate torque and box, the largest a proven by (A2)
        (-inf where det D > 0 is not proven on the box)."""
        n = self.n
        D, b = self._matrices(boxes)
        adj = _adjugate(D)
        det = _det(D)
        Bdet = self._bernstein(det)
        det_ok = np.all(Bdet[0] > 0.0, axis=0)  # (N,)
        cands = self._candidates(boxes, face_list)
        N = boxes.qlo.shape[0]
        #: the candidate torques of the last call, per box (C, n) (for checks)
        self.last_candidates = [np.array([np.broadcast_to(np.asarray(u).T if np.ndim(u) == 2 else u, (N, self.n))[b]
                                          for u in cands]) for b in range(N)]
        out = np.full((len(face_list), len(cands), N), np.inf)
        for fi, face in enumerate(face_list):
            c, c0, _, _ = _face_terms(boxes, face, n)
            # w = c^T adj(D): interval row (n entries, each (KG, N))
            w = []
            for j in range(n):
                acc = None
                for i in range(n):
                    ci = (c[0][None, :, i], c[1][None, :, i])
                    if face[1] is None and np.all(c[0][:, i] == 0.0) and np.all(c[1][:, i] == 0.0):
                        continue
                    term = _mul(ci, adj[i][j])
                    acc = term if acc is None else _add(acc, term)
                w.append(acc if acc is not None else (np.zeros_like(det[0]), np.zeros_like(det[0])))
            c0det = _mul((c0[0][None, :], c0[1][None, :]), det)
            for ci, u in enumerate(cands):
                val = c0det
                for j in range(n):
                    val = _add(val, _mul(w[j], _sub((u[j], u[j]), b[j])))
                BN = self._bernstein(val)
                hi_n = BN[1]
                with np.errstate(divide="ignore", invalid="ignore"):
                    a_row = np.where(hi_n <= 0.0, -hi_n / Bdet[1], -hi_n / np.where(Bdet[0] > 0.0, Bdet[0], np.nan))
                a_row = np.where(np.isnan(a_row), -np.inf, a_row)
                # round toward safety: a relative 1e-9 back-off of the division
                a_row = a_row - 1e-9 * np.abs(a_row)
                out[fi, ci] = a_row.min(axis=0)
        out[:, :, ~det_ok] = -np.inf
        return out


def _polarization(n: int, t_lin: float = 1.0, t_quad: float = 1.0):
    """Joint-speed points P and the map alpha (M, |P|) from a function's values at them to the coefficients of
    its monomials in qd (1, qd_i, qd_i^2, qd_i qd_j for i < j), exact for a function at most quadratic in qd.
    The linear terms use the points +-t_lin e_i, the quadratic ones +-t_quad e_i and t_quad (e_i + e_j): with
    enclosures at those points (computed independently), the q-dependent rest of the function leaks into a
    quadratic coefficient's radius only divided by t_quad^2. Returns (points (|P|, n), alpha (M, |P|),
    monomials [(i, j)]: (-1, -1) the constant, (i, -1) qd_i, (i, i) qd_i^2, (i, j) qd_i qd_j)."""
    eye = np.eye(n)
    pts = [np.zeros(n)]
    for i in range(n):
        pts += [t_lin * eye[i], -t_lin * eye[i]]
    for i in range(n):
        pts += [t_quad * eye[i], -t_quad * eye[i]]
    pairs = list(itertools.combinations(range(n), 2))
    for i, j in pairs:
        pts.append(t_quad * (eye[i] + eye[j]))
    P = len(pts)
    lin = lambda i: 1 + 2 * i  # noqa: E731
    quad = lambda i: 1 + 2 * n + 2 * i  # noqa: E731
    mons, rows = [(-1, -1)], [np.eye(P)[0]]
    for i in range(n):
        r = np.zeros(P)
        r[lin(i)], r[lin(i) + 1] = 0.5 / t_lin, -0.5 / t_lin
        mons.append((i, -1))
        rows.append(r)
    t2 = t_quad * t_quad
    for i in range(n):
        r = np.zeros(P)
        r[quad(i)], r[quad(i) + 1], r[0] = 0.5 / t2, 0.5 / t2, -1.0 / t2
        mons.append((i, i))
        rows.append(r)
    for m, (i, j) in enumerate(pairs):
        r = np.zeros(P)
        # f(t(e_i + e_j)) - f(t e_i) - f(t e_j) + f(0) = 2 W_ij t^2 (linear terms cancel)
        r[1 + 4 * n + m], r[quad(i)], r[quad(j)], r[0] = 1.0 / t2, -1.0 / t2, -1.0 / t2, 1.0 / t2
        mons.append((i, j))
        rows.append(r)
    return np.array(pts), np.array(rows), mons


def _monomial_ranges(mons, dlo, dhi):
    """(lo, hi) (M,) of each monomial over the joint-speed box [dlo, dhi] (exact ranges)."""
    lo, hi = [], []
    for i, j in mons:
        if i < 0:
            a, b = 1.0, 1.0
        elif j < 0:
            a, b = dlo[i], dhi[i]
        elif i == j:
            a = 0.0 if dlo[i] <= 0.0 <= dhi[i] else min(dlo[i] ** 2, dhi[i] ** 2)
            b = max(dlo[i] ** 2, dhi[i] ** 2)
        else:
            pr = (dlo[i] * dlo[j], dlo[i] * dhi[j], dhi[i] * dlo[j], dhi[i] * dhi[j])
            a, b = min(pr), max(pr)
        lo.append(a)
        hi.append(b)
    return np.array(lo), np.array(hi)


class _CentredEvaluator(_Evaluator):
    """Certified decelerations by the centred form (A4) on a box X = Q x V (joint angles, joint speeds).

    At the centre angles q0, for every joint speed of V: b(q0, qd, s) and J_dot qd are quadratic in qd
    (Coriolis/centrifugal, viscous damping: the protocol's Euler-Lagrange form; checked at construction),
    so the det-scaled face condition's Bernstein coefficients are quadratic in qd: their coefficients come
    exactly from the model at 1 + 2n + n(n - 1)/2 joint-speed points (polarization) and each coefficient's
    maximum over V is bounded by the exact ranges of the monomials (qd_i, qd_i^2, qd_i qd_j). That gives
    max over s in each sub-box and qd in V of L(u, s; q0, qd), with no dependency loss in qd.

    The change from q0 to any q of Q at the same qd is bounded by the filter's (M4')-(M5)
    (:func:`.margins.capped_tick_margins`): the identity qdd(q, qd) - qdd(q0, qd) = -D(q, s)^-1 (dD qdd(q0, qd)
    + db) holds for one torque at any two states; the caps bound |qdd_j(q0, qd, u, s)| over V (from the same
    quadratic coefficients), dD from the enclosure of D over Q, and db, d(J_dot qd) uniformly over V from the
    enclosures over Q of the monomial coefficients (the model's enclosures at the polarization points)."""

    top = 1  # candidates per face group and family kept
    t_quad = 1e3  # rad/s: the speed of the quadratic polarization points

    def __init__(self, model, u_max, scale_lo, scale_hi, splits: int):
        super().__init__(model, u_max, scale_lo, scale_hi, splits)
        self.pts, self.alpha, self.mons = _polarization(self.n, 0.7, 3.0)
        self._check_quadratic()

    def _check_quadratic(self) -> None:
        """b and J_dot qd at most quadratic in qd (else the polarization is not exact): checked at 4 states."""
        rng = np.random.default_rng(12345)
        m, n = self.model, self.n
        for _ in range(4):
            q = rng.uniform(-math.pi, math.pi, n)
            dq = rng.normal(size=n) * 2.0
            vals = []
            for pt in self.pts:
                b0, bs = m.bias_basis(q, pt)
                vals.append(np.concatenate([np.ravel(b0), np.ravel(bs), np.ravel(m.task_jdot_qdot(q, pt))]))
            comp = self.alpha @ np.array(vals)
            lo, _ = _monomial_ranges(self.mons, dq, dq)
            b0, bs = m.bias_basis(q, dq)
            want = np.concatenate([np.ravel(b0), np.ravel(bs), np.ravel(m.task_jdot_qdot(q, dq))])
            got = lo @ comp
            if not np.allclose(got, want, rtol=1e-7, atol=1e-7 * (1.0 + float(np.abs(want).max()))):
                raise InvalidParameterError(
                    f"certified_braking_authority: the model {type(m).__name__}'s bias_basis / task_jdot_qdot is not "
                    "quadratic in the joint speeds (Coriolis, centrifugal and viscous terms only); the centred form "
                    "needs that. Use form='interval'.")

    def decelerations(self, boxes: _Boxes, face_list, groups=None) -> np.ndarray:
        from ...models.protocol import Enclosure
        from .bernstein import face_coefficients
        from .margins import capped_tick_margins

        n, K, m, p = self.n, self.K, self.model, self.pn
        groups = groups or [(i,) for i in range(len(face_list))]
        N = boxes.qlo.shape[0]
        F = len(face_list)
        mons = self.mons
        Mn = len(mons)
        results = []
        Cc = None
        self.last_candidates = []
        for bi in range(N):
            qlo, qhi = boxes.qlo[bi], boxes.qhi[bi]
            dlo, dhi = boxes.dqlo[bi], boxes.dqhi[bi]
            q0 = 0.5 * (qlo + qhi)
            D0, Ds = m.inertia_basis(q0)
            D0, Ds = np.asarray(D0, dtype=float), np.asarray(Ds, dtype=float)
            J = np.asarray(m.task_jacobian(q0), dtype=float)
            # values at q0 and enclosures over Q at the polarization speeds; t_lin balances the leak of the
            # speed-free part (radius g) and of the quadratic part (radius w per unit speed^2) into the linear terms
            E0 = m.enclose(qlo, qhi, np.zeros(n), np.zeros(n))
            b00, bs0 = m.bias_basis(q0, np.zeros(n))
            g_rad = float(np.max(_radius(E0.b0, np.asarray(b00, dtype=float)))) + max(
                float(np.max(_radius(e, np.asarray(v, dtype=float)))) for e, v in zip(E0.b, bs0, strict=True))
            Eq = m.enclose(qlo, qhi, np.full(n, self.t_quad), np.full(n, self.t_quad))
            bq0, bqs = m.bias_basis(q0, np.full(n, self.t_quad))
            w_rad = (float(np.max(_radius(Eq.b0, np.asarray(bq0, dtype=float)))) + max(
                float(np.max(_radius(e, np.asarray(v, dtype=float)))) for e, v in zip(Eq.b, bqs, strict=True))) \
                / (n * self.t_quad) ** 2
            t_lin = float(np.clip(math.sqrt(g_rad / w_rad), 1e-3, self.t_quad)) if w_rad > 0.0 else 1.0
            pts, alpha, _ = _polarization(n, t_lin, self.t_quad)
            vb0, vbs, vjd, rb0, rbs, rjd = [], [], [], [], [], []
            for pt in pts:
                b0, bs = m.bias_basis(q0, pt)
                b0, bs = np.asarray(b0, dtype=float), np.asarray(bs, dtype=float)
                jd = np.asarray(m.task_jdot_qdot(q0, pt), dtype=float)
                E = E0 if not pt.any() else m.enclose(qlo, qhi, pt, pt)
                vb0.append(b0)
                vbs.append(bs)
                vjd.append(jd)
                rb0.append(_radius(E.b0, b0))
                rbs.append(np.array([_radius(e, v) for e, v in zip(E.b, bs, strict=True)]))
                rjd.append(_radius(E.jd, jd))
            cb0 = np.tensordot(alpha, np.array(vb0), axes=(1, 0))  # (M, n)
            cbs = np.tensordot(alpha, np.array(vbs), axes=(1, 0))  # (M, p, n)
            cjd = np.tensordot(alpha, np.array(vjd), axes=(1, 0))  # (M, k)
            aa = np.abs(alpha)
            crb0 = np.tensordot(aa, np.array(rb0), axes=(1, 0))
            crbs = np.tensordot(aa, np.array(rbs), axes=(1, 0))
            crjd = np.tensordot(aa, np.array(rjd), axes=(1, 0))
            mlo, mhi = _monomial_ranges(mons, dlo, dhi)
            mmag = np.maximum(np.abs(mlo), np.abs(mhi))
            cs, c0s, ks = [], [], []
            for _, k, j, sg, _bound in face_list:
                if k is not None:
                    cs.append(sg * J[k])
                    c0s.append(sg * cjd[:, k])
                else:
                    e = np.zeros(n)
                    e[j] = sg
                    cs.append(e)
                    c0s.append(np.zeros(Mn))
                ks.append(k)
            C = np.hstack([np.stack(cs, axis=1), np.eye(n)])  # (n, F + n)
            c0m = np.vstack([np.array(c0s), np.zeros((n, Mn))])  # (F + n, M)
            BA, Ba0, Bd = face_coefficients(self.grid, D0, Ds, cb0[0], cbs[0], C, self.sub_lo, self.sub_hi)[:3]
            Bam = [Ba0] + [face_coefficients(self.grid, D0, Ds, cb0[i], cbs[i], C, self.sub_lo, self.sub_hi)[1]
                           for i in range(1, Mn)]
            cands = list(self.cands)
            dirs = cs + [np.sum([cs[i] for i in g], axis=0) for g in groups if len(g) > 1]
            for cm in dirs:
                nz = np.abs(cm) > 0.0
                if nz.any():
                    t = float(np.min(self.U[nz] / np.abs(cm[nz])))
                    cands += [-share * t * cm for share in (1.0, 0.5, 0.25)]
            for g in groups:  # a pair: the torque of the LP max t s.t. every Bernstein row of both faces at the
                if len(g) > 1:  # centre state gives L <= -t (the best robust torque there, up to the rows' slack)
                    u_lp = _lp_brake(self.U, BA, Bam, Bd, c0m, mons, 0.5 * (dlo + dhi), list(g))
                    if u_lp is not None:
                        cands.append(u_lp)
            Uc = np.array(cands)
            self.last_candidates.append(Uc)
            if Cc is None:
                Cc = Uc.shape[0]
            out = np.full((F, Cc, 1), -np.inf)
            if np.any(Bd <= 0.0):
                results.append(out)
                continue
            base = (np.einsum("rnf,cn->rfc", BA, Uc) - Ba0[:, :, None]) / Bd[:, None, None] \
                + c0m[None, :, 0, None]  # (R, F + n, Cc)
            w = np.stack([c0m[None, :, i] - Bam[i] / Bd[:, None] for i in range(1, Mn)], axis=2)  # (R, F + n, M - 1)
            up = np.sum(np.maximum(w * mlo[None, None, 1:], w * mhi[None, None, 1:]), axis=2)  # (R, F + n)
            dn = np.sum(np.minimum(w * mlo[None, None, 1:], w * mhi[None, None, 1:]), axis=2)
            hi = base + up[:, :, None]
            lo = base + dn[:, :, None]
            slack = 1e-9 * (np.abs(hi) + np.abs(lo) + 1.0)
            hi, lo = hi + slack, lo - slack
            hiK = hi.reshape(K, -1, F + n, Cc).max(axis=1)  # (K, F + n, Cc)
            loK = lo.reshape(K, -1, F + n, Cc).min(axis=1)
            lmax = hiK[:, :F, :]
            qcap = np.maximum(np.abs(hiK[:, F:, :]), np.abs(loK[:, F:, :]))  # (K, n, Cc)
            at0 = -lmax.max(axis=0)  # (F, Cc)
            pick = set()
            nv = len(self.cands)
            for g in groups:  # per group: the best torque-box vertex (or midpoint) and the best force along -c
                score = at0[list(g)].min(axis=0)
                pick.update(int(i) for i in np.argsort(-score[:nv])[: self.top])
                pick.update(nv + int(i) for i in np.argsort(-score[nv:])[: self.top])
            pick = sorted(pick)
            # the synthetic enclosure: values at (q0, centre speed) +- the radii uniform over V
            dq0 = 0.5 * (dlo + dhi)
            lo0, _ = _monomial_ranges(mons, dq0, dq0)
            b0x = lo0 @ cb0
            bsx = np.tensordot(lo0, cbs, axes=(0, 0))
            jdx = lo0 @ cjd
            r_b0 = mmag @ crb0
            r_bs = np.tensordot(mmag, crbs, axes=(0, 0))
            r_jd = mmag @ crjd
            rD0 = _radius(E0.D0, D0)
            rDs = [_radius(e, v) for e, v in zip(E0.D, Ds, strict=True)]
            rJ = _radius(E0.J, J)
            Es = Enclosure(D0=(D0 - rD0, D0 + rD0), D=[(v - r, v + r) for v, r in zip(Ds, rDs, strict=True)],
                           b0=(b0x - r_b0, b0x + r_b0), b=[(bsx[i] - r_bs[i], bsx[i] + r_bs[i]) for i in range(p)],
                           p=E0.p, J=(J - rJ, J + rJ), jd=(jdx - r_jd, jdx + r_jd))
            terms = (D0, Ds, b0x, bsx, J, jdx)
            for ci in pick:
                caps = qcap[:, :, ci] * (1.0 + 1e-9) + 1e-12
                with np.errstate(over="ignore", invalid="ignore"):
                    marg = capped_tick_margins(q0, dq0, terms, self.sub_lo, self.sub_hi, caps, 0.0,
                                               lambda *_a, _e=Es: _e, grow=64.0, ladder=1e12)
                if not marg.ok.all():
                    continue
                for fi in range(F):
                    e = marg.face_drift(float(np.linalg.norm(cs[fi])), ks[fi], cs[fi])
                    a = -(lmax[:, fi, ci] + e)
                    out[fi, ci, 0] = float((a - 1e-9 * np.abs(a)).min())
            results.append(out)
        if not results:
            return np.full((F, 1, 0), -np.inf)
        return np.concatenate(results, axis=2)


def _lp_brake(U, BA, Bam, Bd, c0m, mons, dq0, cols):
    """argmax over the torque box of min over the Bernstein rows of the faces ``cols`` at the state (q0, dq0) of
    -L (an LP in (u, t), scipy HiGHS); None if it fails. Only a candidate: its bound is then proven like any other."""
    from scipy.optimize import linprog

    mono, _ = _monomial_ranges(mons, dq0, dq0)
    Ba = np.tensordot(mono, np.array(Bam), axes=(0, 0))  # (R, F + n)
    c0 = c0m @ mono  # (F + n,)
    A_ub, b_ub = [], []
    for f in cols:
        A_ub.append(np.hstack([BA[:, :, f] / Bd[:, None], np.ones((Bd.shape[0], 1))]))
        b_ub.append(Ba[:, f] / Bd - c0[f])
    n = U.shape[0]
    res = linprog(np.concatenate([np.zeros(n), [-1.0]]), A_ub=np.vstack(A_ub), b_ub=np.concatenate(b_ub),
                  bounds=[(-u, u) for u in U] + [(None, None)], method="highs")
    if res.status != 0 or not np.all(np.isfinite(res.x)):
        return None
    return np.clip(res.x[:n], -U, U)


def _radius(pair, x0) -> np.ndarray:
    """sup |x - x0| over an enclosure (lo, hi) (x0 need not be inside)."""
    lo, hi = np.asarray(pair[0], dtype=float), np.asarray(pair[1], dtype=float)
    return np.maximum(np.abs(hi - x0), np.abs(x0 - lo))


# ---------------------------------------------------------------------- branch and bound
def _initial_q_box(model, faces):
    n = int(model.n)
    lo = np.full(n, -math.pi)
    hi = np.full(n, math.pi)
    limited = np.zeros(n, dtype=bool)
    for _, k, j, sg, bound in faces:
        if k is None:
            limited[j] = True
            if sg > 0:
                hi[j] = min(hi[j], bound)
            else:
                lo[j] = max(lo[j], bound)
    return lo, hi, limited


class _Region:
    """The barrier's region R(a_reg) (module docstring) and its tests on batches of boxes."""

    def __init__(self, model, faces, a_reg: float, eps_d: float, near=None, near_dist: float = math.inf):
        self.model, self.faces, self.a_reg, self.eps_d = model, faces, float(a_reg), float(eps_d)
        self.n = int(model.n)
        self.k = int(np.asarray(model.task_point(np.zeros(self.n))).shape[0])
        self.near, self.near_dist = near or (), near_dist
        self.q_eval = 0.04  # rad: q-boxes wider than this are split before the deceleration is bounded
        self.qlo0, self.qhi0, self.limited = _initial_q_box(model, faces)
        self.cramer = self.n == self.k
        axes = {f[1] for f in faces if f[1] is not None}
        self.task_axes_boxed = all(any(f[1] == a and f[3] > 0 for f in faces) and any(f[1] == a and f[3] < 0 for f in faces)
                                   for a in range(self.k))
        if not self.limited.all() and not (self.cramer and self.task_axes_boxed and len(axes) == self.k):
            free = [int(j) for j in np.flatnonzero(~self.limited)]
            raise InvalidParameterError(
                f"certified_braking_authority: joints {free} have no JointLimits and the task box does not bound their "
                f"speed (model with n = {self.n}, task point of {self.k} coordinates); the barrier admits unbounded joint "
                "speeds there. Add JointLimits for those joints or a task box on every task axis of an n = k model.")

    def vmax(self, d_hi):
        return np.sqrt(2.0 * self.a_reg * np.maximum(d_hi - self.eps_d, 0.0))

    def joint_speed_caps(self, qlo, qhi):
        """Per box (N, n) bounds (lo, hi) on qd from the joint faces (inf where a joint is not limited)."""
        N = qlo.shape[0]
        lo = np.full((N, self.n), -np.inf)
        hi = np.full((N, self.n), np.inf)
        for _, k, j, sg, bound in self.faces:
            if k is not None:
                continue
            if sg > 0:
                hi[:, j] = np.minimum(hi[:, j], self.vmax(bound - qlo[:, j]))
            else:
                lo[:, j] = np.maximum(lo[:, j], -self.vmax(qhi[:, j] - bound))
        return lo, hi

    def prune(self, boxes: _Boxes, speeds: bool = True):
        """keep (N,) bool: the box may meet R (and the near set; the speed tests only with ``speeds``); the
        boxes' joint speed boxes (N, n) x 2 intersected with the joint faces' caps and (n = k) Cramer's rule
        J qd = v on the task speed box; finite (N,) bool: those speed boxes are bounded. Without ``speeds``
        the boxes' own speed boxes are ignored (taken as unbounded)."""
        N, n = boxes.qlo.shape
        keep = np.ones(N, dtype=bool)
        vlo = np.full((N, self.k), -np.inf)
        vhi = np.full((N, self.k), np.inf)
        for f in self.faces:
            _, d, v = _face_terms(boxes, f, n)[1:]
            keep &= d[1] >= 0.0
            vm = self.vmax(d[1])
            if speeds:
                keep &= v[0] <= vm
            if f in self.near and speeds:  # the barrier near tight: h_s = d - eps_d - v_+^2 / (2 a_reg) <= near_h
                vp = np.maximum(v[1], 0.0)
                h_lo = d[0] - self.eps_d - (vp * vp / (2.0 * self.a_reg) if self.a_reg > 0.0 else np.where(vp > 0.0, np.inf, 0.0))
                keep &= (h_lo <= self.near_dist) & (v[1] > 0.0)  # and approached (only then braking is demanded)
            if f[1] is not None:
                if f[3] > 0:
                    vhi[:, f[1]] = np.minimum(vhi[:, f[1]], vm)
                else:
                    vlo[:, f[1]] = np.maximum(vlo[:, f[1]], -vm)
        if speeds:
            dlo, dhi = boxes.dqlo.copy(), boxes.dqhi.copy()
        else:
            dlo, dhi = np.full((N, n), -np.inf), np.full((N, n), np.inf)
        jlo, jhi = self.joint_speed_caps(boxes.qlo, boxes.qhi)
        dlo, dhi = np.maximum(dlo, jlo), np.minimum(dhi, jhi)
        if self.cramer and np.all(np.isfinite(vlo)) and np.all(np.isfinite(vhi)):
            Jm = [[(boxes.J[0][:, r, m], boxes.J[1][:, r, m]) for m in range(n)] for r in range(n)]
            dJ = _det(Jm)
            nz = (dJ[0] > 0.0) | (dJ[1] < 0.0)
            adj = _adjugate(Jm)
            inv_det = (np.where(nz, 1.0 / np.where(nz, dJ[1], 1.0), -np.inf),
                       np.where(nz, 1.0 / np.where(nz, dJ[0], 1.0), np.inf))
            inv_det = _widen(*inv_det)
            for m in range(n):
                acc = (np.zeros(N), np.zeros(N))
                for r in range(n):
                    acc = _add(acc, _mul(adj[m][r], (vlo[:, r], vhi[:, r])))
                with np.errstate(invalid="ignore"):
                    qd = _mul(acc, inv_det)
                qd = (np.where(nz, qd[0], -np.inf), np.where(nz, qd[1], np.inf))
                dlo[:, m] = np.maximum(dlo[:, m], qd[0])
                dhi[:, m] = np.minimum(dhi[:, m], qd[1])
        keep &= np.all(dlo <= dhi, axis=1)
        finite = np.all(np.isfinite(dlo) & np.isfinite(dhi), axis=1)
        return keep, dlo, dhi, finite

    def contains_point(self, q, dq) -> bool:
        """x = (q, dq) in R (and the near set), evaluated in floats (for the centre values only)."""
        p = np.asarray(self.model.task_point(q), dtype=float)
        J = np.asarray(self.model.task_jacobian(q), dtype=float)
        for f in self.faces:
            _, k, j, sg, bound = f
            d = sg * (bound - (p[k] if k is not None else q[j]))
            v = sg * (float(J[k] @ dq) if k is not None else dq[j])
            if d < 0.0 or v > math.sqrt(2.0 * self.a_reg * max(d - self.eps_d, 0.0)):
                return False
            if f in self.near and (v <= 0.0 or d - self.eps_d - v * v / (2.0 * self.a_reg) > self.near_dist):
                return False
        return True


def _split(node, n: int, q_eval: float, speed_weight: float):
    """Bisect a node (val, qlo, qhi, dlo, dhi, known) along its widest (weighted) dimension: two children."""
    a, b, c, d, kn = node[1:6]
    wq = b - a
    w = np.concatenate([wq, speed_weight * (d - c) if (kn and wq.max() <= q_eval) else np.zeros(n)])
    ax = int(np.argmax(w))
    out = []
    for half in (0, 1):
        a2, b2, c2, d2 = a.copy(), b.copy(), c.copy(), d.copy()
        lo, hi = (a2, b2) if ax < n else (c2, d2)
        j = ax % n
        m = 0.5 * (lo[j] + hi[j])
        if half:
            lo[j] = m
        else:
            hi[j] = m
        out.append((a2, b2, c2, d2, kn))
    return out


def _group_values(a, groups) -> np.ndarray:
    """(N,): min over the groups (tuples of face indices) of the best candidate's min over the group's faces,
    from the per-face values a (F, C, N)."""
    return np.min([a[list(g)].min(axis=0).max(axis=0) for g in groups], axis=0)


def _evaluate(ev: _Evaluator, region: _Region, face_list, groups, kids, target: float | None = None):
    """Evaluate new boxes: (open nodes [(value, qlo, qhi, dlo, dhi, known)], best centre value, boxes enclosed)."""
    model = region.model
    out = []
    best_pt = math.inf
    count = 0
    fresh = [kd for kd in kids if not kd[4]]
    ready = [kd for kd in kids if kd[4]]
    if fresh:  # speed boxes not derived yet: positions only, then the joint caps / Cramer's rule
        qlo = np.array([kd[0] for kd in fresh])
        qhi = np.array([kd[1] for kd in fresh])
        z = np.zeros_like(qlo)
        bx = _Boxes(model, qlo, qhi, z, z)
        count += qlo.shape[0]
        keep, dlo, dhi, fin = region.prune(bx, speeds=False)
        for i in range(qlo.shape[0]):
            if keep[i] and fin[i]:
                ready.append((qlo[i], qhi[i], dlo[i], dhi[i], True))
            elif keep[i]:
                out.append((-math.inf, qlo[i], qhi[i], dlo[i], dhi[i], False, np.full(len(face_list), -np.inf)))
    wide = [kd for kd in ready if float(np.max(kd[1] - kd[0])) > region.q_eval]
    ready = [kd for kd in ready if float(np.max(kd[1] - kd[0])) <= region.q_eval]
    if wide:  # positions and speeds only: too wide to bound usefully, split first
        qlo = np.array([kd[0] for kd in wide])
        qhi = np.array([kd[1] for kd in wide])
        bx = _Boxes(model, qlo, qhi, np.array([kd[2] for kd in wide]), np.array([kd[3] for kd in wide]))
        count += qlo.shape[0]
        keep, dlo, dhi, _fin = region.prune(bx, speeds=True)
        for i in np.flatnonzero(keep):
            out.append((-math.inf, qlo[i], qhi[i], dlo[i], dhi[i], True, np.full(len(face_list), -np.inf)))
    if ready:
        qlo = np.array([kd[0] for kd in ready])
        qhi = np.array([kd[1] for kd in ready])
        bx = _Boxes(model, qlo, qhi, np.array([kd[2] for kd in ready]), np.array([kd[3] for kd in ready]))
        count += qlo.shape[0]
        keep, dlo, dhi, _fin = region.prune(bx, speeds=True)
        if keep.any():
            sub = _Boxes.__new__(_Boxes)
            for name in ("D0", "b0", "p", "J", "jd"):
                pr = getattr(bx, name)
                setattr(sub, name, (pr[0][keep], pr[1][keep]))
            sub.D = [(pr[0][keep], pr[1][keep]) for pr in bx.D]
            sub.b = [(pr[0][keep], pr[1][keep]) for pr in bx.b]
            sub.qlo, sub.qhi = qlo[keep], qhi[keep]
            # the speed box tightened by the region (every state of R in the box has its speeds in it); the
            # stacked enclosure was taken over the untightened box, a superset
            sub.dqlo, sub.dqhi = dlo[keep], dhi[keep]
            a = ev.decelerations(sub, face_list, groups)
            vals = _group_values(a, groups)
            per_face = a.max(axis=1)  # (F, N): each face's best candidate
            for m, i in enumerate(np.flatnonzero(keep)):
                out.append((float(vals[m]), qlo[i], qhi[i], dlo[i], dhi[i], True, per_face[:, m]))
            cq = 0.5 * (sub.qlo + sub.qhi)
            cd = 0.5 * (dlo[keep] + dhi[keep])
            inside = [m for m in range(cq.shape[0]) if (target is None or vals[m] < target)
                      and region.contains_point(cq[m], cd[m])]  # verifying: only where the box fails
            if inside:
                ins = np.array(inside)
                pb = _Boxes(model, cq[ins], cq[ins], cd[ins], cd[ins])
                best_pt = float(_group_values(ev.decelerations(pb, face_list, groups), groups).min())
    return out, best_pt, count


def _branch_and_bound(ev: _Evaluator, region: _Region, face_list, groups, rel_tol: float, max_boxes: int,
                      deadline: float, speed_weight: float, target: float | None, batch: int = 256):
    """Certified min over R of the best candidate's deceleration (A1) for the faces of ``face_list`` (one torque
    for all of them): (bound, stats). Anytime: the minimum over the open leaves is valid when it stops."""
    n = region.n
    root = (region.qlo0.copy(), region.qhi0.copy(), np.zeros(n), np.zeros(n), False)
    nodes, best_pt, evaluated = _evaluate(ev, region, face_list, groups, [root], target)
    exhausted = False
    while nodes:
        thresh = best_pt * (1.0 - rel_tol) if math.isfinite(best_pt) else math.inf
        if target is not None:
            thresh = min(thresh, target)
        order = sorted(range(len(nodes)), key=lambda i: nodes[i][0])
        todo = [i for i in order[:batch] if nodes[i][0] < thresh]
        if not todo:
            break
        if target is not None and best_pt < target:
            break  # a state of R where no candidate reaches the target: it cannot be verified
        if evaluated >= max_boxes or time.perf_counter() > deadline:
            exhausted = True
            break
        chosen = set(todo)
        kids = [kid for i in todo for kid in _split(nodes[i], n, region.q_eval, speed_weight)]
        nodes = [node for i, node in enumerate(nodes) if i not in chosen]
        new, bp, cnt = _evaluate(ev, region, face_list, groups, kids, target)
        nodes += new
        best_pt = min(best_pt, bp)
        evaluated += cnt
    bound = min((node[0] for node in nodes), default=math.inf)
    per_face = np.min([node[6] for node in nodes], axis=0) if nodes else np.full(len(face_list), np.inf)
    worst = min(nodes, key=lambda node: node[0]) if nodes else None
    stats = {"per_face": per_face.tolist(), "boxes_enclosed": evaluated, "leaves": len(nodes), "best_centre_value": best_pt,
             "budget_exhausted": exhausted,
             "worst_box": None if worst is None else {"q": (worst[1].tolist(), worst[2].tolist()),
                                                      "dq": (worst[3].tolist(), worst[4].tolist())}}
    return bound, stats


def sample_region(model, faces, a_reg: float, count: int, seed: int = 0, eps_d: float = 1e-4, edge_share: float = 0.5):
    """``count`` states (q (count, n), qd (count, n)) of the region R(a_reg) (module docstring), for sampled
    checks: q uniform in the joint box with the task point in the task box (rejection); speeds toward the
    faces uniform up to the barrier's caps sqrt(2 a_reg (d - eps_d)), a share ``edge_share`` of them exactly at
    the caps (the region's speed edge). For an n = k model the task velocity is sampled (qd = J^-1 v), else
    the joint speeds (inside the joint faces' caps, rejection on the task faces)."""
    rng = np.random.default_rng(seed)
    region = _Region(model, [f for f in faces if f[0] == 0], a_reg, eps_d)
    n, k = region.n, region.k
    qs, dqs = [], []
    tries = 0
    while len(qs) < count and tries < 5000 * count:
        tries += 1
        q = rng.uniform(region.qlo0, region.qhi0)
        if not region.contains_point(q, np.zeros(n)):
            continue
        pt = np.asarray(model.task_point(q), dtype=float)
        J = np.asarray(model.task_jacobian(q), dtype=float)
        edge = rng.uniform() < edge_share
        if region.cramer and region.task_axes_boxed:
            vlo, vhi = np.full(k, -np.inf), np.full(k, np.inf)
            for _, ax, _j, sg, bound in region.faces:
                if ax is None:
                    continue
                vm = math.sqrt(2.0 * a_reg * max(sg * (bound - pt[ax]) - eps_d, 0.0))
                if sg > 0:
                    vhi[ax] = min(vhi[ax], vm)
                else:
                    vlo[ax] = max(vlo[ax], -vm)
            t = rng.integers(0, 2, k).astype(float) if edge else rng.uniform(0.0, 1.0, k)
            v = vlo + t * (vhi - vlo)
            dq = np.linalg.solve(J, v)
        else:
            jlo, jhi = region.joint_speed_caps(q[None, :], q[None, :])
            t = rng.integers(0, 2, n).astype(float) if edge else rng.uniform(0.0, 1.0, n)
            dq = jlo[0] + t * (jhi[0] - jlo[0])
        if region.contains_point(q, dq * (1.0 - 1e-9)):
            qs.append(q)
            dqs.append(dq * (1.0 - 1e-9))
    return np.array(qs), np.array(dqs)


def sampled_braking_authority(model, faces, u_max, q, dq, scales) -> np.ndarray:
    """Per state (q (N, n), dq (N, n)): the largest a such that one torque of the box gives L_f(u, s) <= -a for
    every face f of ``faces`` (several: one torque for all) and every sampled scale vector of ``scales``
    (S, p): an LP per state (scipy HiGHS). With finitely many scales this is an UPPER bound of the robust
    authority max_u min_{s in S} -L at that state, so a certified lower bound must stay below it."""
    from scipy.optimize import linprog

    from ...models.protocol import bias, inertia

    U = np.asarray(u_max, dtype=float)
    n = U.shape[0]
    out = np.empty(q.shape[0])
    for i in range(q.shape[0]):
        J = np.asarray(model.task_jacobian(q[i]), dtype=float)
        jd = np.asarray(model.task_jdot_qdot(q[i], dq[i]), dtype=float)
        A_ub, b_ub = [], []
        for s in scales:
            D = inertia(model, q[i], s)
            b = bias(model, q[i], dq[i], s)
            for _, k, j, sg, _bound in faces:
                if k is not None:
                    c, c0 = sg * J[k], sg * jd[k]
                else:
                    c = np.zeros(n)
                    c[j] = sg
                    c0 = 0.0
                y = np.linalg.solve(D.T, c)  # c^T D^-1 = y^T
                A_ub.append(np.concatenate([y, [1.0]]))
                b_ub.append(float(y @ b) - c0)
        res = linprog(np.concatenate([np.zeros(n), [-1.0]]), A_ub=np.array(A_ub), b_ub=np.array(b_ub),
                      bounds=[(-u, u) for u in U] + [(None, None)], method="highs")
        out[i] = -res.fun if res.status == 0 else -math.inf
    return out


def certified_braking_authority(model, faces, u_max, scale_lo, scale_hi, *, a_reg: float | None = None,
                                eps_d: float = 1e-4, pairs: str = "near", pair_distance: float = 0.1,
                                rel_tol: float = 0.05, splits: int | None = None, max_boxes: int = 20000,
                                time_limit: float = 10.0, speed_weight: float = 0.02, shares=(0.25, 0.5),
                                form: str = "centred"):
    """Certified lower bound a_b (m/s^2 for task faces, rad/s^2 for joint faces) of the braking authority (A1)
    over the region R(a_b) the barrier admits (module docstring), and a report.

    model: a robot model of the protocol with ``enclose`` (rigorous enclosures over a state box).
    faces: the general filter's faces (kind, task axis k or None, joint j or None, sigma, bound); kind 0
    (position) faces are used, others ignored (:func:`position_faces` builds them from a SafetySpec).
    u_max (n,) N m; scale_lo, scale_hi (p,) the scale box (> 0); eps_d (m or rad) as the filter's.
    a_reg: the rate to verify (region R(a_reg), target a_reg); None: targets ``shares`` (ascending) x the
    smallest best candidate deceleration at 48 sampled states at rest, tried in turn while verified (the
    last verified one is returned).
    pairs: "near" (every pair of faces, one torque for both, on the part of R where both faces are approached
    and their barriers have h_s <= ``pair_distance`` (m or rad), verified at the single faces' a_b), "none",
    or a list of (i, j) index pairs into the position faces (those pairs only). rel_tol: boxes are
    refined while below the target or (1 - rel_tol) x the smallest centre value; splits: sub-boxes per scale
    (None: 4 for p <= 2, else 2); max_boxes, time_limit (s): budget per branch and bound (an exhausted budget
    still gives a valid, looser bound, reported); speed_weight: joint-speed widths (rad/s) count this much
    against joint-angle widths (rad) when choosing the dimension to bisect; form: "centred" (A4, default)
    or "interval" (A2-A3, plain interval evaluation: looser).

    Returns (a_b, report): a_b the certified bound (<= 0: none certified), report a dict with "status"
    ("certified", "no braking authority": some state of R where no candidate decelerates for every s, or
    "not certified within the budget"), "a_b", "single_faces" (bound, per-face bounds and statistics per
    target tried), "pairs" (per pair: bound, "empty", "verified", statistics), "covered", "not_covered",
    "time_s".
    """
    t0 = time.perf_counter()
    if not callable(getattr(model, "enclose", None)):
        raise InvalidParameterError(
            f"certified_braking_authority: got a {type(model).__name__} without enclose(q_lo, q_hi, dq_lo, dq_hi); "
            "expected a model with rigorous enclosures (robot-model protocol, optional part). Add enclose() "
            "(safe_energy_gym.models.interval helps) or use the filter's sampled estimate.")
    if isinstance(pairs, str):
        if pairs not in ("near", "none"):
            raise InvalidParameterError(
                f"certified_braking_authority.pairs: got {pairs!r}; expected 'near', 'none' or a list of (i, j) indices "
                "of position faces.")
    else:
        pairs = [tuple(int(v) for v in pr) for pr in pairs]
    scale_lo = np.asarray(scale_lo, dtype=float)
    scale_hi = np.asarray(scale_hi, dtype=float)
    if scale_lo.shape != (int(model.n_params),) or np.any(scale_lo <= 0.0) or np.any(scale_hi < scale_lo):
        raise InvalidParameterError(
            f"certified_braking_authority: got scale box {scale_lo.tolist()} .. {scale_hi.tolist()}; expected "
            f"{int(model.n_params)} scales with 0 < lo <= hi.")
    pos = [f for f in faces if f[0] == 0]
    if not pos:
        return math.inf, {"status": "certified", "a_b": math.inf, "why": "no position face: nothing to brake",
                          "time_s": time.perf_counter() - t0}
    if splits is None:
        splits = 4 if int(model.n_params) <= 2 else 2
    ev = (_CentredEvaluator if form == "centred" else _Evaluator)(model, u_max, scale_lo, scale_hi, int(splits))
    singles = [(i,) for i in range(len(pos))]
    if a_reg is None:  # targets from the best candidates at sampled states of the region at rest
        q, dq = sample_region(model, pos, 0.0, 48, seed=0, eps_d=eps_d)
        est = math.inf
        if q.shape[0]:
            pb = _Boxes(model, q, q, dq, dq)
            est = float(_group_values(ev.decelerations(pb, pos, singles), singles).min())
        targets = [share * est for share in shares] if est > 0.0 else []
    else:
        targets = [float(a_reg)]
    steps = []
    a_b = -math.inf
    for tgt in targets:  # ascending: the first (cheapest) success gives a bound, later ones raise it
        region = _Region(model, pos, tgt, eps_d)
        m, st = _branch_and_bound(ev, region, pos, singles, rel_tol, max_boxes, time.perf_counter() + time_limit,
                                  speed_weight, tgt)
        st.update({"target": tgt, "bound": m, "verified": m >= tgt})
        steps.append(st)
        if m < tgt:
            a_b = max(a_b, min(m, tgt))
            break
        a_b = tgt
    final = next((st for st in reversed(steps) if st["verified"]), steps[-1] if steps else None)
    report = {"single_faces": {"bound": a_b, "steps": steps,
                               "per_face": ({_face_name(f): v for f, v in zip(pos, final["per_face"], strict=True)}
                                            if final else {}),
                               "region_rate": final["target"] if final else None}}
    pair_rep = {}
    if pairs != "none" and a_b > 0.0:
        todo = itertools.combinations(range(len(pos)), 2) if pairs == "near" else pairs
        for i, j in todo:
            fi, fj = pos[i], pos[j]
            name = f"{_face_name(fi)} + {_face_name(fj)}"
            if fi[1] == fj[1] and fi[2] == fj[2] and fi[3] == -fj[3]:  # opposite faces: v_f = -v_g
                pair_rep[name] = {"bound": math.inf, "empty": True, "verified": True, "leaves": 0, "boxes_enclosed": 0,
                                  "budget_exhausted": False, "best_centre_value": math.inf,
                                  "why": "opposite faces of one axis: never both approached (v_f = -v_g)"}
                continue
            region = _Region(model, pos, a_b, eps_d, near=(fi, fj), near_dist=pair_distance)
            m, st = _branch_and_bound(ev, region, pos, [(i, j)], rel_tol, max_boxes,
                                      time.perf_counter() + time_limit, speed_weight, a_b)
            st.update({"bound": m, "empty": st["leaves"] == 0, "verified": m >= a_b})
            pair_rep[name] = st
        worst_pair = min([st["bound"] for st in pair_rep.values()], default=math.inf)
        if worst_pair < a_b:
            a_b = worst_pair  # valid on R(a_b) (the pairs' regions lie inside it)
    report["pairs"] = pair_rep
    report["a_b"] = a_b
    centre = min([st["best_centre_value"] for st in steps] + [st["best_centre_value"] for st in pair_rep.values()],
                 default=math.inf)
    if a_b > 0.0:
        report["status"] = "certified"
    elif centre <= 0.0 or not targets:
        report["status"] = "no braking authority"
    else:
        report["status"] = "not certified within the budget"
    report["best_centre_value"] = centre
    report["covered"] = ("single position faces over R(a_b)" + (
        f"; every pair of position faces on the part of R(a_b) where both are approached with h_s <= "
        f"{pair_distance:g} (m or rad; one torque for both)" + ("" if pairs == "near" else f" for the pairs {pairs}")
        if pairs != "none" else ""))
    report["not_covered"] = ("the change of L within a tick (the filter's drift margin); triples of faces; the "
                             "one-tick condition of the faces a brake does not brake (the opposite face within one "
                             "tick); velocity faces")
    report["time_s"] = time.perf_counter() - t0
    return a_b, report


#: bump when the bound's computation changes: cached results of other versions are ignored
CACHE_VERSION = 1


def _cache_key(spec, kwargs: dict) -> str | None:
    """File name (no folder) of a configuration's result: a hash of the model's repr, the position faces,
    u_max, the scale box, the keyword arguments and :data:`CACHE_VERSION`; None for a model whose repr names
    a memory address (no stable repr)."""
    import hashlib
    import json

    if " at 0x" in repr(spec.model):
        return None
    blob = json.dumps([CACHE_VERSION, type(spec.model).__name__, repr(spec.model), position_faces(spec),
                       list(spec.u_max), [list(b) for b in spec.scale_box], sorted((k, repr(v)) for k, v in kwargs.items())])
    return f"authority_{hashlib.sha256(blob.encode()).hexdigest()[:16]}.json"


def certified_braking_authority_for_spec(spec, cache_dir=None, **kwargs):
    """:func:`certified_braking_authority` for a :class:`~safe_energy_gym.cbf.spec.SafetySpec`: its model, position
    faces (:func:`position_faces`), u_max and scale box; keyword arguments as there (e.g. ``a_reg``, ``eps_d``).

    cache_dir: a folder for results (JSON, one file per configuration: the model's repr, faces, u_max, scale
    box, the keyword arguments and :data:`CACHE_VERSION`), so the branch and bound runs once per configuration;
    None: no cache. A model whose repr names a memory address (no stable repr) is never cached."""
    import json

    box = spec.scale_box
    name = _cache_key(spec, kwargs) if cache_dir is not None else None
    key = os.path.join(os.fspath(cache_dir), name) if name is not None else None
    if key is not None and os.path.exists(key):
        with open(key, encoding="utf-8") as fh:
            rep = json.load(fh)
        rep["cached"] = True
        return float(rep["a_b"]), rep
    a_b, rep = certified_braking_authority(spec.model, position_faces(spec), spec.u_max, [b[0] for b in box],
                                           [b[1] for b in box], **kwargs)
    if key is not None:
        os.makedirs(os.path.dirname(key), exist_ok=True)
        with open(key, "w", encoding="utf-8") as fh:
            json.dump(rep, fh, default=float)
    rep["cached"] = False
    return a_b, rep


#: folder of the certificates shipped with the package (computed offline by
#: ``certified_braking_authority_for_spec(spec, cache_dir=SHIPPED_DIR, a_reg=a_b, **SHIPPED_SETTINGS)``)
SHIPPED_DIR = os.path.join(os.path.dirname(os.path.abspath(__file__)), "certificates")
#: the settings every shipped certificate was computed with (a budget in boxes: the same result under any load)
SHIPPED_SETTINGS = {"pairs": "none", "max_boxes": 20000, "time_limit": 1e9}


def shipped_certificate(spec, a_b: float) -> dict | None:
    """The shipped single-face certificate of ``a_b`` for ``spec``'s configuration (its report, with
    ``status`` "certified" or not), or None when none was computed for it (nothing runs here: a lookup)."""
    import json

    name = _cache_key(spec, {"a_reg": float(a_b), **SHIPPED_SETTINGS})
    path = os.path.join(SHIPPED_DIR, name) if name is not None else None
    if path is None or not os.path.exists(path):
        return None
    with open(path, encoding="utf-8") as fh:
        return json.load(fh)


__all__ = ["SHIPPED_DIR", "SHIPPED_SETTINGS", "certified_braking_authority", "certified_braking_authority_for_spec",
           "position_faces", "shipped_certificate",
           "sample_region", "sampled_braking_authority"]
