"""The bundled models' enclosures as the package computed them before they were compiled: plain-Python
interval arithmetic (:class:`safe_energy_gym.models.interval.Interval`) over the same formulas. Kept only
as the oracle of the compiled enclosures' tests (``test_model_kernels.py``): the compiled ones must be no
looser than these by more than rounding."""

from __future__ import annotations

import numpy as np

from safe_energy_gym.models import Pendulum, PlanarChain, TwoLinkArm
from safe_energy_gym.models.interval import Interval, icos, interval_pair, isin, isq


def _pendulum(m: Pendulum, q_lo, q_hi):
    th = Interval(float(q_lo[0]), float(q_hi[0]))
    sb = isin(th) * (-(m.g / m.length))
    return dict(D0=np.zeros((1, 1)), Ds=[np.ones((1, 1))], b0=np.zeros(1), bs=[(np.array([sb.lo]), np.array([sb.hi]))],
                p=(np.array([th.lo]), np.array([th.hi])), J=np.ones((1, 1)), jd=np.zeros(1))


def _arm(m: TwoLinkArm, q_lo, q_hi, dq_lo, dq_hi):
    q1, q2 = Interval(float(q_lo[0]), float(q_hi[0])), Interval(float(q_lo[1]), float(q_hi[1]))
    w1, w2 = Interval(float(dq_lo[0]), float(dq_hi[0])), Interval(float(dq_lo[1]), float(dq_hi[1]))
    lv, g = m.length, m.g
    l2 = lv * lv
    a, wa = q1 - q2, w1 - w2
    c, s = icos(q1), isin(q1)
    ca, sa, c2, s2 = icos(a), isin(a), icos(q2), isin(q2)
    w2s, was = isq(w2), isq(wa)
    Z = Interval(0.0)
    off = (c - 1.0) * l2
    return dict(
        D0=np.zeros((2, 2)),
        Ds=[interval_pair([[Z, Z], [Z, Interval(l2)]]), interval_pair([[Interval(l2), off], [off, (2.0 - 2.0 * c) * l2]])],
        b0=np.zeros(2),
        bs=[interval_pair([Z, s2 * (-g * lv)]),
            interval_pair([s * (-l2) * w2s + sa * (g * lv), s * l2 * (w2s - was) + (-s2 - sa) * (g * lv)])],
        p=interval_pair([(s2 + sa) * lv, (c2 - ca) * lv]),
        J=interval_pair([[ca * lv, (c2 - ca) * lv], [sa * lv, (-s2 - sa) * lv]]),
        jd=interval_pair([(-s2 * w2s - sa * was) * lv, (-c2 * w2s + ca * was) * lv]),
    )


def _chain(m: PlanarChain, q_lo, q_hi, dq_lo, dq_hi):
    n, ls = m.n, m.lengths
    a = ls if m.link == "point" else tuple(v / 2.0 for v in ls)
    inertia = (0.0,) * n if m.link == "point" else tuple(v * v / 12.0 for v in ls)
    q = [Interval(float(x), float(y)) for x, y in zip(q_lo, q_hi, strict=True)]
    dq = [Interval(float(x), float(y)) for x, y in zip(dq_lo, dq_hi, strict=True)]
    phi, om = [q[0]], [dq[0]]
    for k in range(1, n):
        phi.append(q[k] + phi[-1])
        om.append(dq[k] + om[-1])
    c, s, om2 = [icos(v) for v in phi], [isin(v) for v in phi], [isq(v) for v in om]
    Z = Interval(0.0)
    Ds, bs = [], []
    for k in range(n):
        cols = [None] * (k + 1)
        tx, ty = -a[k] * s[k], a[k] * c[k]
        for j in range(k, -1, -1):
            cols[j] = (tx, ty)
            if j:
                tx = tx - ls[j - 1] * s[j - 1]
                ty = ty + ls[j - 1] * c[j - 1]
        ax = -a[k] * c[k] * om2[k]
        ay = -a[k] * s[k] * om2[k] + m.g
        for i in range(k):
            ax = ax - ls[i] * c[i] * om2[i]
            ay = ay - ls[i] * s[i] * om2[i]
        D = [[Z] * n for _ in range(n)]
        b = [Z] * n
        for j in range(k + 1):
            for i in range(j, k + 1):
                D[j][i] = D[i][j] = cols[j][0] * cols[i][0] + cols[j][1] * cols[i][1] + inertia[k]
            b[j] = cols[j][0] * ax + cols[j][1] * ay
        Ds.append(interval_pair(D))
        bs.append(interval_pair(b))
    px = sum(ls[i] * c[i] for i in range(1, n)) + ls[0] * c[0]
    py = sum(ls[i] * s[i] for i in range(1, n)) + ls[0] * s[0]
    Jx, Jy = [None] * n, [None] * n
    tx, ty = -ls[n - 1] * s[n - 1], ls[n - 1] * c[n - 1]
    for j in range(n - 1, -1, -1):
        Jx[j], Jy[j] = tx, ty
        if j:
            tx = tx - ls[j - 1] * s[j - 1]
            ty = ty + ls[j - 1] * c[j - 1]
    jx, jy = -ls[0] * c[0] * om2[0], -ls[0] * s[0] * om2[0]
    for i in range(1, n):
        jx = jx - ls[i] * c[i] * om2[i]
        jy = jy - ls[i] * s[i] * om2[i]
    b0 = [Interval(d) * x for d, x in zip(m.damping, dq, strict=True)]
    return dict(D0=np.diag(m.armature), Ds=Ds, b0=interval_pair(b0), bs=bs, p=interval_pair([px, py]),
                J=interval_pair([Jx, Jy]), jd=interval_pair([jx, jy]))


def reference_enclosure(model, q_lo, q_hi, dq_lo, dq_hi) -> dict:
    """{name: (lo, hi)} for D0, Ds (list), b0, bs (list), p, J, jd; a point array stands for (x, x)."""
    if isinstance(model, Pendulum):
        out = _pendulum(model, q_lo, q_hi)
    elif isinstance(model, TwoLinkArm):
        out = _arm(model, q_lo, q_hi, dq_lo, dq_hi)
    elif isinstance(model, PlanarChain):
        out = _chain(model, q_lo, q_hi, dq_lo, dq_hi)
    else:
        raise TypeError(f"reference_enclosure: got {type(model).__name__}; expected a bundled model.")

    def pair(v):
        return v if isinstance(v, tuple) else (v, v)

    return {k: ([pair(x) for x in v] if isinstance(v, list) else pair(v)) for k, v in out.items()}
