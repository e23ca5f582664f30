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

**Drift relative to the chosen acceleration** (:func:`capped_tick_margins`). The bound above uses the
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


def _rad(pair, x0) -> np.ndarray:
    lo, hi = pair
    return np.maximum(np.abs(hi - x0), np.abs(x0 - lo))


def _mag(pair) -> np.ndarray:
    lo, hi = pair
    return np.maximum(np.abs(lo), np.abs(hi))


class TickMargins:
    """Result of :func:`tick_margins`, per sub-box B of the scale box: ``ok`` (K,) (the fixed point
    converged with lambda > 0), ``abar`` (K,) (bound of |qdd| over B's reachable box, rad/s^2), ``rung`` (K,)
    (index into ``radii``: the enclosure of B's reachable box), ``radii``: list of dicts with the radii
    about the tick-start values: ``D0`` (n, n), ``D`` (p, n, n), ``b0`` (n,), ``b`` (p, n), ``J`` (k, n),
    ``jd`` (k,)."""

    __slots__ = ("abar", "cap", "dJ", "djd", "gbias", "k", "ok", "radii", "rung", "t_D", "t_b")

    def __init__(self, K: int = 0, k: int = 1) -> None:
        self.ok = np.zeros(K, dtype=bool)
        self.abar = np.full(K, np.inf)
        self.rung = np.zeros(K, dtype=int)
        self.radii = []
        self.cap = None  # Q2 of (M4) (bound of |qdd(0)|_2 imposed by rows) or None (the whole torque box)
        self.k = k
        self.gbias = None

    def prepare(self, verts: np.ndarray, mu0_vertices: np.ndarray) -> None:
        """Per sub-box constants of (M3): t_b = max_v db(s_v) / lambda(s_v), t_D = max_v dD(s_v) / lambda(s_v)
        (affine over concave: quasi-convex, the maximum over the sub-box is at a vertex), dJ (K, k) the row
        radii of J, djd (K, k) the radii of J_dot qd."""
        K = self.ok.shape[0]
        self.t_b = np.full(K, np.inf)
        self.t_D = np.full(K, np.inf)
        k = self.radii[0]["J"].shape[0] if self.radii else self.k
        self.dJ = np.full((K, k), np.inf)
        self.djd = np.full((K, k), np.inf)
        for i, r in enumerate(self.radii):
            sel = self.ok & (self.rung == i)
            if not sel.any():
                continue
            dD0 = float(np.linalg.norm(r["D0"]))
            dDi = np.linalg.norm(r["D"], axis=(1, 2))
            db0 = float(np.linalg.norm(r["b0"]))
            dbi = np.linalg.norm(r["b"], axis=1)
            V = verts[sel]
            lam_v = mu0_vertices[sel] - dD0 - V @ dDi
            with np.errstate(divide="ignore", invalid="ignore"):
                inv = np.where(lam_v > 0.0, 1.0 / lam_v, np.inf)
            self.t_b[sel] = ((db0 + V @ dbi) * inv).max(axis=1)
            self.t_D[sel] = ((dD0 + V @ dDi) * inv).max(axis=1)
            self.dJ[sel] = np.linalg.norm(r["J"], axis=1)
            self.djd[sel] = r["jd"]

    def face_drift(self, c_norm: float, task_axis: int | None) -> np.ndarray:
        """(M3) / (M5) per sub-box: a bound on |L(x(t)) - L(x0)| over the tick for every scale of the sub-box
        and every torque of the box (``cap`` None) or every torque whose rows cap |qdd(0)|_2 by ``cap``,
        for a face with |c(x0)| = c_norm (task_axis None: a joint face, dc = dc0 = 0)."""
        dc = self.dJ[:, task_axis] if task_axis is not None else 0.0
        dc0 = self.djd[:, task_axis] if task_axis is not None else 0.0
        q0 = self.abar if self.cap is None else self.cap
        with np.errstate(invalid="ignore"):
            e = dc * self.abar + c_norm * (self.t_b + self.t_D * q0) + dc0
        return np.where(self.ok, e, np.inf)

    def accel_bound0(self) -> np.ndarray:
        """Bound of |qdd(x0)|_2 at the tick start per sub-box (K,) (rad/s^2): the cap, or abar."""
        return self.abar if self.cap is None else np.where(self.ok, self.cap, np.inf)


def _radii(E, x0_terms) -> dict:
    """Entrywise radii of an enclosure about the tick-start values (dict of :class:`TickMargins`)."""
    D0, Ds, b0, bs, J, jd = x0_terms
    return {"D0": _rad(E.D0, D0), "D": np.array([_rad(e, v) for e, v in zip(E.D, Ds, strict=True)]),
            "b0": _rad(E.b0, b0), "b": np.array([_rad(e, v) for e, v in zip(E.b, bs, strict=True)]),
            "J": _rad(E.J, J), "jd": _rad(E.jd, jd)}


def _vertices(sub_lo, sub_hi) -> np.ndarray:
    p = sub_lo.shape[1]
    corners = np.array(list(np.ndindex(*(2,) * p)), dtype=float)
    return sub_lo[:, None, :] + corners[None, :, :] * (sub_hi - sub_lo)[:, None, :]  # (K, 2^p, p)


def capped_tick_margins(q0, dq0, x0_terms, sub_lo, sub_hi, mu0_vertices, cap, dt: float, enclose,
                        grow: float = 1.25, ladder: float = 2.0, max_iter: int = 8) -> TickMargins:
    """(M4) per sub-box B = [sub_lo, sub_hi] (K, p) for torques with |qdd(x0, u, s)|_2 <= cap_B (rad/s^2,
    ``cap`` (K,) or a scalar) for every s of B (the filter adds the rows that impose it).

    Each B gets a reachable box X(a_B) (M1); the a_B live on a geometric ladder (ratio ``ladder``, one
    enclosure per rung used) and start at ``grow`` x cap_B; B moves up the ladder until
    Qbar_B = cap_B (1 + t_D,B) + t_b,B <= a_B (then its trajectory stays in X(a_B) for the whole tick, the
    a priori argument of (M1)) or its lambda bound fails. ``ok``: converged; ``abar`` = Qbar_B bounds
    |qdd(t)|_2 over the tick. Returns a prepared :class:`TickMargins` with ``cap`` (K,) set."""
    K = sub_lo.shape[0]
    k = int(np.asarray(x0_terms[4]).shape[0])
    cap = np.broadcast_to(np.asarray(cap, dtype=float), (K,)).copy()
    verts = _vertices(sub_lo, sub_hi)
    adq = np.abs(dq0)
    out = TickMargins(K, k)
    out.cap = cap
    good_in = np.isfinite(cap) & (cap >= 0.0) & np.all(np.isfinite(mu0_vertices), axis=1)
    if not good_in.any():
        out.prepare(verts, mu0_vertices)
        return out
    base = max(float(cap[good_in].min()), 1e-6) * grow
    rung = np.zeros(K, dtype=int)
    rung[good_in] = np.maximum(np.ceil(np.log(grow * np.maximum(cap[good_in], 1e-6) / base) / math.log(ladder) - 1e-12), 0)
    todo = good_in.copy()
    cache: dict = {}
    for _ in range(max_iter):
        if not todo.any():
            break
        for r in np.unique(rung[todo]):
            sel = todo & (rung == r)
            a = base * ladder ** int(r)
            if r not in cache:
                dqr = adq * dt + 0.5 * a * dt * dt
                E = enclose(q0 - dqr, q0 + dqr, dq0 - a * dt, dq0 + a * dt)
                cache[r] = _radii(E, x0_terms)
            trial = TickMargins(K, k)
            trial.ok = sel.copy()
            trial.rung = np.zeros(K, dtype=int)
            trial.radii = [cache[r]]
            trial.prepare(verts, mu0_vertices)
            qbar = cap * (1.0 + trial.t_D) + trial.t_b
            fit = sel & np.isfinite(qbar) & (qbar <= a)
            dead = sel & ~np.isfinite(qbar)
            out.ok[fit] = True
            out.abar[fit] = qbar[fit]
            out.rung[fit] = len(out.radii)
            if fit.any():
                out.radii.append(cache[r])
            todo &= ~(fit | dead)
            grow_sel = sel & ~fit & ~dead
            if grow_sel.any():
                need = np.log(np.maximum(qbar[grow_sel], a) * grow / base) / math.log(ladder)
                rung[grow_sel] = np.maximum(rung[grow_sel] + 1, np.ceil(need - 1e-12)).astype(int)
    out.prepare(verts, mu0_vertices)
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

    x0_terms: (D0, Ds, b0, bs, J, jd) at x0; enclose(q_lo, q_hi, dq_lo, dq_hi) -> Enclosure.
    """
    D0, Ds, b0, bs, J, jd = x0_terms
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
        E = enclose(q0 - dqr, q0 + dqr, dq0 - dv, dq0 + dv)
        rad = _radii(E, x0_terms)
        dD0 = float(np.linalg.norm(rad["D0"]))
        dDi = np.linalg.norm(rad["D"], axis=(1, 2))
        bmag0 = float(np.linalg.norm(_mag(E.b0)))
        bmag = np.array([np.linalg.norm(_mag(e)) for e in E.b])
        lam_v = mu0_vertices - dD0 - verts @ dDi  # (K, 2^p)
        num_v = u_norm + bmag0 + verts @ bmag
        with np.errstate(divide="ignore", invalid="ignore"):
            abar = np.where(lam_v.min(axis=1) > 0.0, (num_v / np.where(lam_v > 0.0, lam_v, 1.0)).max(axis=1), np.inf)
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
    tick is not bounded, hence ``growth``)."""
    b0, bs = x0_terms[2], x0_terms[3]
    K = sub_lo.shape[0]
    verts = _vertices(sub_lo, sub_hi)
    bv = b0 + verts @ bs  # (K, 2^p, n)
    num = u_norm + np.linalg.norm(bv, axis=2)
    out = TickMargins(K, int(np.asarray(x0_terms[4]).shape[0]))
    out.ok = mu0_vertices.min(axis=1) > 0.0
    with np.errstate(divide="ignore", invalid="ignore"):
        inv = 1.0 / np.where(mu0_vertices > 0, mu0_vertices, 1.0)
        out.abar = np.where(out.ok, growth * (num * inv).max(axis=1), np.inf)
        out.gbias = np.where(out.ok, (np.linalg.norm(bv, axis=2) * inv).max(axis=1), np.inf)
    return out


__all__ = ["TickMargins", "capped_tick_margins", "estimated_enclosure", "tick_margins", "tick_margins_estimated"]
