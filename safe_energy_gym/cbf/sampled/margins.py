"""Within-tick margins: the tick's reachable state box and the model's enclosure over it.

Torque u held over the tick [0, dt] (zero-order hold), scales s in the box S (s >= 0), u in the actuator
box. If |qdd| <= abar on a state box X around x0 = (q0, qd0) with

    X = [q0 -+ (|qd0| dt + abar dt^2 / 2)] x [qd0 -+ abar dt],                                     (M1)

then the trajectory stays in X for the whole tick (a priori bound; checked as a fixed point: abar is
computed over X, X is grown until abar dt fits), with, for every s in a sub-box of S (D_i PSD, s >= 0),

    lambda_min(D(x, s)) >= lambda_min(D(x0, s)) - dD(s),   |b(x, s)| <= |b0|_mag + sum_i s_i |b_i|_mag,
    abar = max over the sub-box's vertices of (|u_max|_2 + |b|max(s)) / (lambda_min(D(x0, s)) - dD(s))   (M2)

(dD(s) = |dD0|_F + sum_i s_i |dD_i|_F with dD_i the entrywise radius of D_i's enclosure about its value at
x0; the ratio is quasi-convex in s). The enclosures' radii over X are what the filter carries through
the det-scaled face condition (:mod:`.midrad`, :mod:`.general`) so that its rows hold on the whole tick
(M3). Rigorous given the enclosures (``model.enclose``). A model without ``enclose`` gets an *estimated*
enclosure (the functions at 2n + 1 points of X, radius doubled): not a proof, and the filter says so.

**Drift relative to the chosen acceleration** (:func:`capped_tick_margins`, which uses the diagonally scaled
form (M4') of the bound below). The bound above uses the
whole torque box (abar ~ |u_max| / lambda_min), which at a light corner (0.1 kg, 1 ms) is 8-40x the
braking deceleration. The exact identity (torque held: D(t) qdd(t) + b(t) = u = D(0) qdd(0) + b(0))

    qdd(t) - qdd(0) = -D(x(t), s)^-1 (dD qdd(0) + db),   dD = D(x(t), s) - D(x0, s),  db = b(x(t), s) - b(x0, s)

gives, for a torque whose tick-start acceleration is capped, |qdd_j(x0, u, s)| <= Q for every j and s
(rows linear in u, added by the filter), Q2 = sqrt(n) Q >= |qdd(0)|_2 and

    |qdd(t)|_2 <= Qbar_B = Q2 (1 + t_D,B) + t_b,B,     t_D,B = max_B dD(s) / lambda(s),  t_b,B = max_B db(s) / lambda(s)   (M4)

over the reachable box X(a) of (M1) with a = max_B Qbar_B (fixed point: X is grown until Qbar fits).
dD0 = 0 when the known inertia D0 does not depend on q (constant armature), so t_D is a *relative*
change, invariant to a common scale of the masses: the light corner is not penalised. Then for a face
L = c^T qdd + c0 (notes, section 1)

    L(t) - L(0) = (c(t) - c(0))^T qdd(t) + c(0)^T (qdd(t) - qdd(0)) + c0(t) - c0(0),
    |L(t) - L(0)| <= |dc| Qbar_B + |c| (t_D,B Q2 + t_b,B) + |dc0|                                     (M5)

(|dc|, |dc0|: the radii of the face's Jacobian row and J_dot qd over X). (M3) is (M5) with Q2 = abar.
"""

from __future__ import annotations

import math

import numpy as np

from ...models.protocol import Enclosure
from . import kernels as _k
from .kernels import estimated_margins


def estimated_enclosure(model, q_lo, q_hi, dq_lo, dq_hi) -> Enclosure:
    """Enclosure *estimated* from the model's functions at the box centre and the 2n axis points of X,
    with every radius doubled (for models without ``enclose``; not rigorous)."""
    q0, dq0 = 0.5 * (q_lo + q_hi), 0.5 * (dq_lo + dq_hi)
    n = q0.shape[0]
    pts = [(q0, dq0)]
    for j in range(n):
        for sg in (-1.0, 1.0):
            q = q0.copy()
            q[j] = q0[j] + sg * 0.5 * (q_hi[j] - q_lo[j])
            dq = dq0.copy()
            dq[j] = dq0[j] + sg * 0.5 * (dq_hi[j] - dq_lo[j])
            pts.append((q, dq))
    vals = []
    for q, dq in pts:
        D0, Ds = model.inertia_basis(q)
        b0, bs = model.bias_basis(q, dq)
        vals.append([np.asarray(D0, float)] + [np.asarray(v, float) for v in Ds] + [np.asarray(b0, float)]
                    + [np.asarray(v, float) for v in bs] + [np.asarray(model.task_point(q), float),
                                                            np.asarray(model.task_jacobian(q), float),
                                                            np.asarray(model.task_jdot_qdot(q, dq), float)])
    out = []
    for i in range(len(vals[0])):
        arr = np.array([v[i] for v in vals])
        mid = arr[0]
        rad = 2.0 * np.max(np.abs(arr - mid), axis=0) + 1e-12 * (np.abs(mid) + 1.0)
        out.append((mid - rad, mid + rad))
    p = len(model.inertia_basis(q0)[1])
    return Enclosure(D0=out[0], D=out[1:1 + p], b0=out[1 + p], b=out[2 + p:2 + 2 * p], p=out[2 + 2 * p],
                     J=out[3 + 2 * p], jd=out[4 + 2 * p])


class TickMargins:
    """Result of :func:`tick_margins`, per sub-box B of the scale box: ``ok`` (K,) (the fixed point
    converged with lambda > 0), ``abar`` (K,) (bound of |qdd| over B's reachable box, rad/s^2), ``rung`` (K,)
    (index into ``radii``: the enclosure of B's reachable box), ``radii``: list of dicts with the radii
    about the tick-start values: ``D0`` (n, n), ``D`` (p, n, n), ``b0`` (n,), ``b`` (p, n), ``J`` (k, n),
    ``jd`` (k,)."""

    __slots__ = ("Sinv", "abar", "cap", "dJ", "djd", "gbias", "k", "ok", "radii", "rung", "t_D", "t_b", "tau")

    def __init__(self, K: int = 0, k: int = 1) -> None:
        self.ok = np.zeros(K, dtype=bool)
        self.abar = np.full(K, np.inf)
        self.rung = np.zeros(K, dtype=int)
        self.radii = []
        self.cap = None  # (K,) bound of |qdd(0)|_2 imposed by rows (M4), or None (the whole torque box)
        self.tau = None  # (K,) scaled change bound of (M4') (capped margins only)
        self.Sinv = None  # (K, n) the diagonal scaling of (M4')
        self.k = k
        self.gbias = None

    def prepare(self, verts: np.ndarray, mu0_vertices: np.ndarray) -> None:
        """Per sub-box constants of (M3): t_b = max_v db(s_v) / lambda(s_v), t_D = max_v dD(s_v) / lambda(s_v)
        (affine over concave: quasi-convex, the maximum over the sub-box is at a vertex), dJ (K, k) the row
        radii of J, djd (K, k) the radii of J_dot qd (:func:`.kernels.prepare_rung`, per rung used)."""
        K = self.ok.shape[0]
        self.t_b = np.full(K, np.inf)
        self.t_D = np.full(K, np.inf)
        k = self.k
        self.dJ = np.full((K, k), np.inf)
        self.djd = np.full((K, k), np.inf)
        for i, r in enumerate(self.radii):
            sel = np.flatnonzero(self.ok & (self.rung == i))
            if not sel.size:
                continue
            _k.prepare_rung(sel, verts, mu0_vertices, r["dD0"], r["dDi"], r["db0"], r["dbi"], self.t_b, self.t_D)
            self.dJ[sel] = r["dJ"]
            self.djd[sel] = r["jd"]

    def face_drift(self, c_norm: float, task_axis: int | None, c=None) -> np.ndarray:
        """(M3) / (M5) per sub-box: a bound on |L(x(t)) - L(x0)| over the tick for every scale of the sub-box
        and every torque of the box (``cap`` None) or every torque whose rows cap |qdd_j(0)| (capped margins,
        with the face's normal ``c`` (n,) for the scaled term |S^-1 c| tau), for a face with |c(x0)| = c_norm
        (task_axis None: a joint face, dc = dc0 = 0) (:func:`.kernels.rigorous_thresholds` at A* = 0)."""
        if c is None:
            c = np.zeros(self.dJ.shape[1] if self.Sinv is None else self.Sinv.shape[1])
            c[0] = c_norm
        thr, _ = self.thresholds(np.asarray(c, dtype=float).reshape(1, -1), np.zeros(1), np.zeros(1),
                                 np.array([-1 if task_axis is None else task_axis], dtype=np.int64))
        return -thr[0]

    def thresholds(self, C, c0, a_star, axes):
        """thr (F, K) = A* - drift of the faces (C (F, n), c0 (F,), A* (F,), task axes (F,) or -1) and
        which may bind (F,) (:func:`.kernels.rigorous_thresholds`)."""
        K = self.ok.shape[0]
        capped = self.tau is not None
        none = np.zeros(K)
        n = C.shape[1]
        dJ = self.dJ if self.dJ is not None else np.full((K, 1), np.inf)
        return _k.rigorous_thresholds(C, c0, a_star, axes, self.ok, self.abar,
                                      none if capped else self.t_b, none if capped else self.t_D, dJ,
                                      self.djd if self.djd is not None else dJ, capped,
                                      self.cap if capped else none, self.tau if capped else none,
                                      self.Sinv if capped else np.zeros((K, n)))


def enclosure_arrays(E) -> tuple:
    """The 14 arrays (D0 lo, hi, Ds lo, hi, b0 lo, hi, bs lo, hi, p lo, hi, J lo, hi, jd lo, hi) of an
    :class:`Enclosure` (or such a tuple, returned as it is)."""
    if not isinstance(E, Enclosure):
        return E
    f = np.ascontiguousarray
    return (f(E.D0[0], dtype=float), f(E.D0[1], dtype=float), f([e[0] for e in E.D], dtype=float),
            f([e[1] for e in E.D], dtype=float), f(E.b0[0], dtype=float), f(E.b0[1], dtype=float),
            f([e[0] for e in E.b], dtype=float), f([e[1] for e in E.b], dtype=float), f(E.p[0], dtype=float),
            f(E.p[1], dtype=float), f(E.J[0], dtype=float), f(E.J[1], dtype=float), f(E.jd[0], dtype=float),
            f(E.jd[1], dtype=float))


def _radii(E, x0_terms) -> dict:
    """Entrywise radii of an enclosure (an :class:`Enclosure` or its 14 arrays) about the tick-start values
    and their norms (dict, :func:`.kernels.enclosure_radii`)."""
    a = enclosure_arrays(E)
    f = np.ascontiguousarray
    D0, Ds, b0, bs, J, jd = (f(x, dtype=float) for x in x0_terms)
    out = _k.enclosure_radii(a[0], a[1], a[2], a[3], a[4], a[5], a[6], a[7], a[10], a[11], a[12], a[13],
                             D0, Ds, b0, bs, J.reshape(-1, D0.shape[0]), jd.reshape(-1))
    keys = ("D0", "D", "b0", "b", "jd", "dD0", "dDi", "db0", "dbi", "dJ", "bmag0", "bmag")
    return dict(zip(keys, out, strict=True))


def _vertices(sub_lo, sub_hi) -> np.ndarray:
    p = sub_lo.shape[1]
    corners = np.array(list(np.ndindex(*(2,) * p)), dtype=float)
    return sub_lo[:, None, :] + corners[None, :, :] * (sub_hi - sub_lo)[:, None, :]  # (K, 2^p, p)


def capped_tick_margins(q0, dq0, x0_terms, sub_lo, sub_hi, caps, dt: float, enclose, grow: float = 1.25,
                        ladder: float = 2.0, max_iter: int = 8) -> TickMargins:
    """(M4)-(M5) per sub-box B = [sub_lo, sub_hi] (K, p) for torques with |qdd_j(x0, u, s)| <= caps[B, j]
    (rad/s^2, ``caps`` (K, n)) for every s of B (the filter adds the rows that impose them).

    Diagonal scaling (any fixed positive S_B is exact): D^-1 = S^-1 (S^-1 D S^-1)^-1 S^-1 with S_B =
    diag(D(x0, s_B))^(1/2) at B's geometric centre, so with R_D(s), r_b(s) the entrywise radii of D and b
    over the reachable box X (affine in s, from the enclosure),

        qdd(t) - qdd(0) = -S^-1 y,   |y|_2 <= tau_B = max_{v in B's vertices} |S^-1 (R_D(s_v) caps_B + r_b(s_v))|_2 / lam_v,
        lam_v = lambda_min(S^-1 D(x0, s_v) S^-1) - |S^-1 R_D(s_v) S^-1|_F                                  (M4')

    (numerator convex, lam concave in s: the ratio is quasi-convex and its maximum over B is at a vertex). The
    scaling removes the spread of D's eigenvalues over the joints (a chain's distal rod), which Weyl's bound
    on the unscaled D pays for in full. Then |qdd(t)|_2 <= Qbar_B = |caps_B|_2 + tau_B max_j 1/S_j and, for a
    face L = c^T qdd + c0, |L(t) - L(0)| <= |dc| Qbar_B + |S^-1 c|_2 tau_B + |dc0| (M5). Each B gets a
    reachable box X(a_B) (M1) with a_B on a geometric ladder (one enclosure per rung used), starting at
    ``grow`` x |caps_B|_2, moved up until Qbar_B <= a_B (then its trajectory stays in X(a_B) for the whole
    tick) or lam fails. ``ok``: converged. Returns a :class:`TickMargins` with ``cap``, ``tau``, ``Sinv`` set."""
    D0, Ds, _b0, _bs, J, _jd = x0_terms
    D0 = np.ascontiguousarray(D0, dtype=float)
    Ds = np.ascontiguousarray(Ds, dtype=float)
    K = sub_lo.shape[0]
    k = int(np.asarray(J).shape[0])
    caps = np.ascontiguousarray(caps, dtype=float)
    cap2 = np.linalg.norm(caps, axis=1)
    verts = _vertices(sub_lo, sub_hi)  # (K, V, p)
    out = TickMargins(K, k)
    out.cap = cap2
    out.tau = np.full(K, np.inf)
    out.dJ = np.full((K, k), np.inf)
    out.djd = np.full((K, k), np.inf)
    if not np.all(np.isfinite(caps)):
        return out
    good, Sinv, lam0 = _k.capped_setup(D0, Ds, sub_lo, sub_hi, verts)
    if not good:
        return out
    out.Sinv = Sinv
    smax = Sinv.max(axis=1)
    adq = np.abs(dq0)
    base = max(float(cap2.min()), 1e-6) * grow
    rung = np.maximum(np.ceil(np.log(grow * np.maximum(cap2, 1e-6) / base) / math.log(ladder) - 1e-12), 0).astype(np.int64)
    todo = np.ones(K, dtype=bool)
    cache: dict = {}
    for _ in range(max_iter):
        if not todo.any():
            break
        for r in np.unique(rung[todo]):
            sel = todo & (rung == r)
            a = base * ladder ** int(r)
            if r not in cache:
                dqr = adq * dt + 0.5 * a * dt * dt
                cache[r] = _radii(enclose(q0 - dqr, q0 + dqr, dq0 - a * dt, dq0 + a * dt), x0_terms)
            rad = cache[r]
            idx = np.flatnonzero(sel)
            tau = _k.capped_rung(verts, idx, rad["D0"], rad["D"], rad["b0"], rad["b"], Sinv, lam0, caps)
            _k.capped_update(idx, tau, cap2, smax, a, grow, base, ladder, rad["dJ"], rad["jd"], out.ok, out.abar,
                             out.tau, out.dJ, out.djd, todo, rung)
    return out


def tick_margins(q0, dq0, x0_terms, sub_lo, sub_hi, mu0_vertices, u_norm: float, dt: float, enclose,
                 ladder_factor: float = 2.0, max_levels: int = 10) -> TickMargins:
    """Reachable state boxes (M1) per sub-box B = [sub_lo, sub_hi] (K, p) of the scale box.

    lambda(s) = lambda_min(D(x0, s)) - dD(s) <= lambda_min(D(x, s)) on X(a) is concave in s
    (``mu0_vertices`` (K, 2^p): lambda_min(D(x0, s_v)) at B's vertices; dD(s) = |dD0|_F + sum_i s_i |dD_i|_F
    from the enclosure's radii), so (|u_max| + bmax(s)) / lambda(s), affine over concave, is quasi-convex:
    its maximum over B is at a vertex: abar_B. The boxes X(a) are shared through a geometric ladder of a
    (one enclosure per rung): B takes the first rung a with abar_B <= a, and then the trajectory cannot
    leave X(a) within the tick for any s in B (a priori bound).

    x0_terms: (D0, Ds, b0, bs, J, jd) at x0; enclose(q_lo, q_hi, dq_lo, dq_hi) -> Enclosure (or its 14 arrays,
    :func:`enclosure_arrays`; the per-rung math is compiled: :func:`.kernels.box_margin_level`).
    """
    _D0, _Ds, b0, bs, J, _jd = x0_terms
    K = sub_lo.shape[0]
    out = TickMargins(K, int(np.asarray(J).shape[0]))
    mu_min = mu0_vertices.min(axis=1)  # (K,)
    if not np.all(np.isfinite(mu_min)):
        return out
    bnorm = np.linalg.norm(bs, axis=1)
    with np.errstate(divide="ignore", invalid="ignore"):
        crude = (u_norm + np.linalg.norm(b0) + sub_hi @ bnorm) / np.where(mu_min > 0, mu_min, np.nan)
    if not np.any(np.isfinite(crude)):
        return out
    a = 1.1 * float(np.nanmin(crude))
    adq = np.abs(dq0)
    todo = np.isfinite(crude)
    verts = _vertices(sub_lo, sub_hi)
    for _ in range(max_levels):
        if not todo.any():
            break
        dv = a * dt
        dqr = adq * dt + 0.5 * a * dt * dt
        rad = _radii(enclose(q0 - dqr, q0 + dqr, dq0 - dv, dq0 + dv), x0_terms)
        abar = _k.box_margin_level(mu0_vertices, verts, rad["D0"], rad["D"], rad["bmag0"], rad["bmag"], u_norm)
        good = todo & (abar <= a)
        if good.any():
            out.ok[good] = True
            out.abar[good] = abar[good]
            out.rung[good] = len(out.radii)
            out.radii.append(rad)
            todo &= ~good
        if not todo.any():
            break
        nxt = abar[todo]
        nxt = nxt[np.isfinite(nxt)]
        a = max(a * ladder_factor, 1.1 * float(nxt.min())) if nxt.size else a * ladder_factor
    out.prepare(verts, mu0_vertices)
    return out


def tick_margins_estimated(x0_terms, sub_lo, sub_hi, mu0_vertices, u_norm: float, growth: float = 1.25) -> TickMargins:
    """*Estimated* per-sub-box acceleration bound, from the tick-start state only (no enclosure, no fixed
    point): abar_B = growth x max over B's vertices of (|u_max| + |b(x0, s_v)|) / lambda_min(D(x0, s_v))
    (the ratio is quasi-convex in s, so this is the maximum over B *at x0*; how much it grows inside the
    tick is not bounded, hence ``growth``). Compiled: :func:`.kernels.estimated_margins`."""
    b0, bs = x0_terms[2], x0_terms[3]
    out = TickMargins(sub_lo.shape[0], int(np.asarray(x0_terms[4]).shape[0]))
    out.ok, out.abar, out.gbias = estimated_margins(np.asarray(b0, dtype=float), np.asarray(bs, dtype=float),
                                                    sub_lo, sub_hi, mu0_vertices, float(u_norm), float(growth))
    return out


__all__ = ["TickMargins", "capped_tick_margins", "estimated_enclosure", "tick_margins", "tick_margins_estimated"]
