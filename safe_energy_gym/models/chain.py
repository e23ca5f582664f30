"""Planar serial chain of n revolute links with unknown link masses (one scale per link).

Joint angles q (rad) are relative; link k's absolute angle is phi_k = q_0 + ... + q_k, measured from the
+x axis, gravity g along -y. Joint k sits at p_k = sum_{i<k} l_i e_i, e_i = (cos phi_i, sin phi_i); the
task point is the tip p_n (the end effector).

Links (``link``):
- ``"point"``: a point mass m_k at the end of link k (massless links);
- ``"rod"``: a uniform rod of mass m_k: centre of mass at l_k / 2, inertia m_k l_k^2 / 12 about it.

With r_k the mass point of link k (at distance a_k = l_k or l_k / 2 from joint k), J_k = dr_k/dq (2, n)
and w_k = (1, ..., 1, 0, ..., 0) (k + 1 ones, so phi_k_dot = w_k^T qdot), the Lagrange equations
(the paper's (1)) are affine in the masses:

    D(q, m) = A I + sum_k m_k D_k,   D_k = J_k^T J_k + I_k w_k w_k^T   (I_k = 0 or l_k^2 / 12),
    b(q, qd, m) = beta qd + sum_k m_k b_k,   b_k = J_k^T (J_k_dot qd + g e_y),

with armature A (kg m^2, scalar or per joint) and viscous damping beta (N m s/rad) known. Each D_k is PSD
by construction (``psd_basis = True``). C(q, qd) = sum_k m_k J_k^T J_k_dot gives D_dot - 2C skew
(Property 1), G = sum_k m_k g J_k^T e_y.

Shapes: q, dq (n,); D (n, n); b, G (n,); task point (2,), Jacobian (2, n).
"""

from __future__ import annotations

import math

import numpy as np

from ..cbf._jit import njit
from ..errors import InvalidParameterError
from .interval import iv_add, iv_add_f, iv_cos, iv_mul, iv_mul_f, iv_sin, iv_sq, iv_sub
from .kernels import KIND_CHAIN, CompiledTerms, ModelKernels

# ---- compiled terms (:mod:`.kernels` for the layouts) ----
# P = (g, lengths l (n), mass-point distances a (n), inertias about the mass point per kg I (n),
#      armature (n), damping (n)): size 1 + 5 n.


@njit
def _n_of(P):
    return (P.shape[0] - 1) // 5


@njit
def _trig(P, q, dq):
    """cos / sin of the absolute angles phi_k = q_0 + ... + q_k and omega_k^2 (omega_k = phi_k_dot), each (n,)."""
    n = _n_of(P)
    c, s, om2 = np.empty(n), np.empty(n), np.empty(n)
    phi, om = 0.0, 0.0
    for k in range(n):
        phi = q[k] + phi if k else q[0]
        om = dq[k] + om if k else dq[0]
        c[k], s[k], om2[k] = math.cos(phi), math.sin(phi), om * om
    return c, s, om2


@njit
def _columns(P, c, s, k, cx, cy):
    """Columns j <= k of J_k = dr_k/dq (r_k link k's mass point) into cx, cy: a_k (-s_k, c_k) + sum_{j<=i<k}
    l_i (-s_i, c_i)."""
    L, a = P[1:], P[1 + _n_of(P):]
    tx, ty = -a[k] * s[k], a[k] * c[k]
    for j in range(k, -1, -1):
        cx[j], cy[j] = tx, ty
        if j:
            tx = tx - L[j - 1] * s[j - 1]
            ty = ty + L[j - 1] * c[j - 1]


@njit
def _fill_links(P, c, s, om2, Ds, bs, want_D, want_b):
    """D_k = J_k^T J_k + I_k w_k w_k^T into Ds (n, n, n), b_k = J_k^T (J_k_dot qd + g e_y) into bs (n, n)."""
    n = _n_of(P)
    g, L, a, I = P[0], P[1:], P[1 + n:], P[1 + 2 * n:]
    cx, cy = np.empty(n), np.empty(n)
    for k in range(n):
        _columns(P, c, s, k, cx, cy)
        if want_D:
            for j in range(n):
                for m in range(n):
                    Ds[k, j, m] = cx[j] * cx[m] + cy[j] * cy[m] + I[k] if (j <= k and m <= k) else 0.0
        if want_b:
            ax = -a[k] * c[k] * om2[k]
            ay = -a[k] * s[k] * om2[k] + g
            for i in range(k):
                ax = ax - L[i] * c[i] * om2[i]
                ay = ay - L[i] * s[i] * om2[i]
            for j in range(n):
                bs[k, j] = cx[j] * ax + cy[j] * ay if j <= k else 0.0


@njit
def _fill_tip(P, c, s, om2, p, J, jd):
    """Tip p = sum_i l_i (c_i, s_i), J = dp/dq (2, n), J_dot qd = -sum_i l_i omega_i^2 (c_i, s_i)."""
    n = _n_of(P)
    L = P[1:]
    px, py = 0.0, 0.0
    for i in range(1, n):
        px += L[i] * c[i]
        py += L[i] * s[i]
    p[0], p[1] = px + L[0] * c[0], py + L[0] * s[0]
    tx, ty = -L[n - 1] * s[n - 1], L[n - 1] * c[n - 1]
    for j in range(n - 1, -1, -1):
        J[0, j], J[1, j] = tx, ty
        if j:
            tx = tx - L[j - 1] * s[j - 1]
            ty = ty + L[j - 1] * c[j - 1]
    jx, jy = -L[0] * c[0] * om2[0], -L[0] * s[0] * om2[0]
    for i in range(1, n):
        jx = jx - L[i] * c[i] * om2[i]
        jy = jy - L[i] * s[i] * om2[i]
    jd[0], jd[1] = jx, jy


@njit
def _known(P, dq):
    """D0 = diag(armature) (n, n), b0 = damping * dq (n,)."""
    n = _n_of(P)
    D0, b0 = np.zeros((n, n)), np.empty(n)
    for j in range(n):
        D0[j, j] = P[1 + 3 * n + j]
        b0[j] = P[1 + 4 * n + j] * dq[j]
    return D0, b0


@njit
def chain_inertia(P, q):
    """(D0 (n, n), Ds (n, n, n)), kg m^2 (per kg)."""
    n = _n_of(P)
    c, s, om2 = _trig(P, q, q)
    Ds = np.empty((n, n, n))
    _fill_links(P, c, s, om2, Ds, Ds[0], True, False)
    return _known(P, q)[0], Ds


@njit
def chain_bias(P, q, dq):
    """(b0 (n,), bs (n, n)), N m (per kg)."""
    n = _n_of(P)
    c, s, om2 = _trig(P, q, dq)
    bs = np.empty((n, n))
    _fill_links(P, c, s, om2, np.empty((1, 1, 1)), bs, False, True)
    return _known(P, dq)[1], bs


@njit
def chain_task(P, q, dq):
    """(p (2,), J (2, n), jd (2,)) of the tip, m, m/rad, m/s^2."""
    n = _n_of(P)
    c, s, om2 = _trig(P, q, dq)
    p, J, jd = np.empty(2), np.empty((2, n)), np.empty(2)
    _fill_tip(P, c, s, om2, p, J, jd)
    return p, J, jd


@njit
def chain_tick_terms(P, q, dq):
    """(D0, Ds, b0, bs, p, J, jd) at (q, dq) (:mod:`.kernels`), the trigonometry computed once."""
    n = _n_of(P)
    c, s, om2 = _trig(P, q, dq)
    Ds, bs = np.empty((n, n, n)), np.empty((n, n))
    _fill_links(P, c, s, om2, Ds, bs, True, True)
    p, J, jd = np.empty(2), np.empty((2, n)), np.empty(2)
    _fill_tip(P, c, s, om2, p, J, jd)
    D0, b0 = _known(P, dq)
    return D0, Ds, b0, bs, p, J, jd


@njit
def chain_potential(P, q):
    """(V0, Vs (n,)): V0 = 0, V_k = g y_k of link k's mass point, J per kg."""
    n = _n_of(P)
    g, L, a = P[0], P[1:], P[1 + n:]
    Vs = np.empty(n)
    phi, y = 0.0, 0.0
    for k in range(n):
        phi = q[k] + phi if k else q[0]
        sk = math.sin(phi)
        Vs[k] = g * (y + a[k] * sk)
        y += L[k] * sk
    return 0.0, Vs


@njit
def chain_energies(P, q, dq):
    """(e0, es (n,)): e0 = dq^T D0 dq / 2, es_k = dq^T D_k dq / 2 + V_k, J (per kg)."""
    n = _n_of(P)
    D0, Ds = chain_inertia(P, q)
    V0, es = chain_potential(P, q)
    e0 = V0
    for j in range(n):
        e0 += 0.5 * D0[j, j] * dq[j] * dq[j]
    for k in range(n):
        t = 0.0
        for j in range(n):
            for m in range(n):
                t += dq[j] * Ds[k, j, m] * dq[m]
        es[k] += 0.5 * t
    return e0, es


@njit
def chain_enclose(P, q_lo, q_hi, dq_lo, dq_hi):
    """Enclosures over the state box (:mod:`.kernels`): the formulas of :func:`chain_tick_terms` in interval
    arithmetic (:mod:`.interval`), in the same order of operations."""
    n = _n_of(P)
    g, L, a, I = P[0], P[1:], P[1 + n:], P[1 + 2 * n:]
    cl, ch, sl, sh, ol, oh = np.empty(n), np.empty(n), np.empty(n), np.empty(n), np.empty(n), np.empty(n)
    pl, ph, wl, wh = q_lo[0], q_hi[0], dq_lo[0], dq_hi[0]
    for k in range(n):
        if k:
            pl, ph = iv_add(q_lo[k], q_hi[k], pl, ph)
            wl, wh = iv_add(dq_lo[k], dq_hi[k], wl, wh)
        cl[k], ch[k] = iv_cos(pl, ph)
        sl[k], sh[k] = iv_sin(pl, ph)
        ol[k], oh[k] = iv_sq(wl, wh)
    Dl, Dh, bl, bh = np.zeros((n, n, n)), np.zeros((n, n, n)), np.zeros((n, n)), np.zeros((n, n))
    xl, xh, yl, yh = np.empty(n), np.empty(n), np.empty(n), np.empty(n)
    for k in range(n):
        txl, txh = iv_mul_f(sl[k], sh[k], -a[k])
        tyl, tyh = iv_mul_f(cl[k], ch[k], a[k])
        for j in range(k, -1, -1):
            xl[j], xh[j], yl[j], yh[j] = txl, txh, tyl, tyh
            if j:
                u, v = iv_mul_f(sl[j - 1], sh[j - 1], L[j - 1])
                txl, txh = iv_sub(txl, txh, u, v)
                u, v = iv_mul_f(cl[j - 1], ch[j - 1], L[j - 1])
                tyl, tyh = iv_add(tyl, tyh, u, v)
        u, v = iv_mul_f(cl[k], ch[k], -a[k])
        axl, axh = iv_mul(u, v, ol[k], oh[k])
        u, v = iv_mul_f(sl[k], sh[k], -a[k])
        u, v = iv_mul(u, v, ol[k], oh[k])
        ayl, ayh = iv_add_f(u, v, g)
        for i in range(k):
            u, v = iv_mul_f(cl[i], ch[i], L[i])
            u, v = iv_mul(u, v, ol[i], oh[i])
            axl, axh = iv_sub(axl, axh, u, v)
            u, v = iv_mul_f(sl[i], sh[i], L[i])
            u, v = iv_mul(u, v, ol[i], oh[i])
            ayl, ayh = iv_sub(ayl, ayh, u, v)
        for j in range(k + 1):
            for m in range(j, k + 1):
                u, v = iv_mul(xl[j], xh[j], xl[m], xh[m])
                x, y = iv_mul(yl[j], yh[j], yl[m], yh[m])
                u, v = iv_add(u, v, x, y)
                u, v = iv_add_f(u, v, I[k])
                Dl[k, j, m], Dh[k, j, m] = u, v
                Dl[k, m, j], Dh[k, m, j] = u, v
            u, v = iv_mul(xl[j], xh[j], axl, axh)
            x, y = iv_mul(yl[j], yh[j], ayl, ayh)
            bl[k, j], bh[k, j] = iv_add(u, v, x, y)
    p_lo, p_hi = np.empty(2), np.empty(2)
    for r in range(2):
        fl, fh = (cl, ch) if r == 0 else (sl, sh)
        u, v = iv_mul_f(fl[0], fh[0], L[0])
        if n > 1:
            tl, th = iv_mul_f(fl[1], fh[1], L[1])
            tl, th = iv_add_f(tl, th, 0.0)  # the sum's start (0 + t) widens as the Python sum did
            for i in range(2, n):
                x, y = iv_mul_f(fl[i], fh[i], L[i])
                tl, th = iv_add(tl, th, x, y)
            p_lo[r], p_hi[r] = iv_add(tl, th, u, v)
        else:
            p_lo[r], p_hi[r] = iv_add_f(u, v, 0.0)
    Jl, Jh = np.empty((2, n)), np.empty((2, n))
    txl, txh = iv_mul_f(sl[n - 1], sh[n - 1], -L[n - 1])
    tyl, tyh = iv_mul_f(cl[n - 1], ch[n - 1], L[n - 1])
    for j in range(n - 1, -1, -1):
        Jl[0, j], Jh[0, j], Jl[1, j], Jh[1, j] = txl, txh, tyl, tyh
        if j:
            u, v = iv_mul_f(sl[j - 1], sh[j - 1], L[j - 1])
            txl, txh = iv_sub(txl, txh, u, v)
            u, v = iv_mul_f(cl[j - 1], ch[j - 1], L[j - 1])
            tyl, tyh = iv_add(tyl, tyh, u, v)
    jd_lo, jd_hi = np.empty(2), np.empty(2)
    for r in range(2):
        fl, fh = (cl, ch) if r == 0 else (sl, sh)
        u, v = iv_mul_f(fl[0], fh[0], -L[0])
        jl, jh = iv_mul(u, v, ol[0], oh[0])
        for i in range(1, n):
            u, v = iv_mul_f(fl[i], fh[i], L[i])
            u, v = iv_mul(u, v, ol[i], oh[i])
            jl, jh = iv_sub(jl, jh, u, v)
        jd_lo[r], jd_hi[r] = jl, jh
    D0 = np.zeros((n, n))
    b0l, b0h = np.empty(n), np.empty(n)
    for j in range(n):
        D0[j, j] = P[1 + 3 * n + j]
        b0l[j], b0h[j] = iv_mul_f(dq_lo[j], dq_hi[j], P[1 + 4 * n + j])
    return D0, D0.copy(), Dl, Dh, b0l, b0h, bl, bh, p_lo, p_hi, Jl, Jh, jd_lo, jd_hi


CHAIN_KERNELS = ModelKernels(chain_tick_terms, chain_inertia, chain_bias, chain_task, chain_potential,
                             chain_energies, chain_enclose)


def _check_lengths(lengths) -> tuple[float, ...]:
    try:
        ls = tuple(float(v) for v in lengths)
    except (TypeError, ValueError) as exc:
        raise InvalidParameterError(
            f"PlanarChain.lengths: got {lengths!r}; expected a sequence of link lengths in m, e.g. (0.5, 0.4, 0.3)."
        ) from exc
    if not ls or any(not (math.isfinite(v) and v > 0.0) for v in ls):
        raise InvalidParameterError(
            f"PlanarChain.lengths: got {lengths!r}; expected one or more finite lengths > 0 (m), one per link."
        )
    return ls


def _per_joint(value, n: int, name: str, unit: str) -> tuple[float, ...]:
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError) as exc:
        raise InvalidParameterError(f"PlanarChain.{name}: got {value!r}; expected a number >= 0 ({unit}).") from exc
    if arr.ndim == 0:
        arr = np.full(n, float(arr))
    if arr.shape != (n,) or not np.all(np.isfinite(arr)) or np.any(arr < 0):
        raise InvalidParameterError(
            f"PlanarChain.{name}: got {value!r}; expected a finite number >= 0 ({unit}) or {n} of them (one per joint)."
        )
    return tuple(float(v) for v in arr)


class PlanarChain(CompiledTerms):
    """n-link planar chain (see the module docstring). ``lengths`` (m), ``link`` ("point" | "rod"),
    ``armature`` (kg m^2, scalar or per joint), ``damping`` (N m s/rad, scalar or per joint), ``g`` (m/s^2)."""

    psd_basis = True
    kernels = CHAIN_KERNELS  # compiled terms (:mod:`.kernels`); kernel_params: see the layout above them
    kernel_kind = KIND_CHAIN

    def __init__(self, lengths=(0.5, 0.4, 0.3), link: str = "point", armature=0.0, damping=0.0, g: float = 9.81):
        self.lengths = _check_lengths(lengths)
        n = len(self.lengths)
        if link not in ("point", "rod"):
            raise InvalidParameterError(f"PlanarChain.link: got {link!r}; expected 'point' or 'rod'.")
        self.link = link
        self.armature = _per_joint(armature, n, "armature", "kg m^2")
        self.damping = _per_joint(damping, n, "damping", "N m s/rad")
        if not (isinstance(g, (int, float)) and math.isfinite(g) and g >= 0.0):
            raise InvalidParameterError(f"PlanarChain.g: got {g!r}; expected a finite number >= 0 (m/s^2).")
        self.g = float(g)
        self.n = n
        self.n_params = n
        self.n_masses = n
        if link == "point":
            self._a = self.lengths
            self._I = (0.0,) * n
        else:
            self._a = tuple(v / 2.0 for v in self.lengths)
            self._I = tuple(v * v / 12.0 for v in self.lengths)
        self.reach = sum(self.lengths)
        self.kernel_params = np.array([self.g, *self.lengths, *self._a, *self._I, *self.armature, *self.damping])

    def __repr__(self) -> str:
        return (f"PlanarChain(lengths={self.lengths}, link={self.link!r}, armature={self.armature}, "
                f"damping={self.damping}, g={self.g})")

    # The protocol (:mod:`.protocol`: inertia_basis (D0 = diag(armature), D_k = J_k^T J_k + I_k w_k w_k^T),
    # bias_basis (b0 = damping * dq, b_k = J_k^T (J_k_dot dq + g e_y)), task_point / task_jacobian /
    # task_jdot_qdot of the tip, potential_basis (V_k = g y_k), enclose) comes from
    # :class:`.kernels.CompiledTerms` over the kernels above.

    # ------------------------------------------------------------------ inertial truth (simulator only)
    def inertia(self, q, masses) -> np.ndarray:
        """D(q, m), kg m^2, shape (n, n)."""
        D0, Ds = self.inertia_basis(q)
        return D0 + sum(float(m) * D for m, D in zip(masses, Ds, strict=True))

    def coriolis(self, q, dq, masses) -> np.ndarray:
        """C(q, qd) = sum_k m_k J_k^T J_k_dot (+ nothing for the rotation: phi_k_dot = w_k^T qd), shape (n, n),
        with D_dot - 2C skew-symmetric (Property 1)."""
        n, ls, a = self.n, self.lengths, self._a
        phi = np.cumsum(np.asarray(q, dtype=float))
        om = np.cumsum(np.asarray(dq, dtype=float))
        c, s = np.cos(phi), np.sin(phi)
        C = np.zeros((n, n))
        for k in range(n):
            Jk = np.zeros((2, n))
            Jd = np.zeros((2, n))
            for j in range(k + 1):
                Jk[:, j] = a[k] * np.array([-s[k], c[k]]) + sum(ls[i] * np.array([-s[i], c[i]]) for i in range(j, k))
                Jd[:, j] = a[k] * om[k] * np.array([-c[k], -s[k]]) + sum(
                    ls[i] * om[i] * np.array([-c[i], -s[i]]) for i in range(j, k))
            C += float(masses[k]) * Jk.T @ Jd
        return C

    def gravity(self, q, masses) -> np.ndarray:
        """G(q) = dV/dq, N m, shape (n,)."""
        _, bs = self.bias_basis(q, np.zeros(self.n))
        return sum(float(m) * b for m, b in zip(masses, bs, strict=True))

    def forward_dynamics(self, q, dq, u, masses) -> np.ndarray:
        """qdd = D^-1 (u - b), rad/s^2, shape (n,)."""
        D = self.inertia(q, masses)
        b0, bs = self.bias_basis(q, dq)
        b = b0 + sum(float(m) * v for m, v in zip(masses, bs, strict=True))
        return np.linalg.solve(D, np.asarray(u, dtype=float) - b)

    def kinetic_energy(self, q, dq, masses) -> float:
        """T = 1/2 qd^T D qd, J."""
        dq = np.asarray(dq, dtype=float)
        return 0.5 * float(dq @ self.inertia(q, masses) @ dq)

    def potential_energy(self, q, masses) -> float:
        """V = sum_k m_k g y_k, J."""
        _, Vs = self.potential_basis(q)
        return float(sum(float(m) * v for m, v in zip(masses, Vs, strict=True)))

    def joint_positions(self, q) -> np.ndarray:
        """Positions of the base, every joint and the tip, shape (n + 1, 2), m (for rendering)."""
        phi = np.cumsum(np.asarray(q, dtype=float))
        steps = np.stack([np.cos(phi), np.sin(phi)], axis=1) * np.asarray(self.lengths)[:, None]
        return np.vstack([np.zeros(2), np.cumsum(steps, axis=0)])


__all__ = ["PlanarChain"]
