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
from .kernels import (
    KIND_CHAIN,
    CompiledTerms,
    ModelKernels,
    enclosure_views,
    term_offsets,
    term_size,
    term_views,
)

# ---- compiled terms (:mod:`.kernels` for the layouts) ----
# P = (g, lengths l (n), mass-point distances a (n), inertias about the mass point per kg I (n),
#      armature (n), damping (n)): size 1 + 5 n, so l_i = P[1 + i], a_k = P[1 + n + k], I_k = P[1 + 2 n + k],
#      armature_j = P[1 + 3 n + j], damping_j = P[1 + 4 n + j]. The kernels index P, the flat output buffers
#      (at :func:`.kernels.term_offsets`) and their scratch directly: in compiled code every array view costs
#      an atomic reference count. T (3, n) rows: cos phi_k, sin phi_k, omega_k^2.


@njit
def _n_of(P):
    return (P.shape[0] - 1) // 5


@njit
def _trig(P, q, dq):
    """T (3, n): cos / sin of the absolute angles phi_k = q_0 + ... + q_k and omega_k^2 (omega_k = phi_k_dot)."""
    n = _n_of(P)
    T = np.empty((3, n))
    phi, om = 0.0, 0.0
    for k in range(n):
        phi = q[k] + phi if k else q[0]
        om = dq[k] + om if k else dq[0]
        T[0, k], T[1, k], T[2, k] = math.cos(phi), math.sin(phi), om * om
    return T


@njit
def _columns(P, T, k, ak, out, ox, oy):
    """Columns j <= k of dr/dq for the point r at distance ak along link k (its mass point, or the tip with
    ak = l_k): ak (-s_k, c_k) + sum_{j<=i<k} l_i (-s_i, c_i); x into out[ox + j], y into out[oy + j]."""
    tx, ty = -ak * T[1, k], ak * T[0, k]
    for j in range(k, -1, -1):
        out[ox + j], out[oy + j] = tx, ty
        if j:
            tx = tx - P[j] * T[1, j - 1]
            ty = ty + P[j] * T[0, j - 1]


@njit
def _fill_links(P, T, buf, oDs, obs, want_D, want_b):
    """D_k = J_k^T J_k + I_k w_k w_k^T into buf[oDs + (k n + j) n + i], b_k = J_k^T (J_k_dot qd + g e_y) into
    buf[obs + k n + j] (J_k: the Jacobian of link k's mass point)."""
    n = _n_of(P)
    g = P[0]
    cols = np.empty(2 * n)
    for k in range(n):
        ak = P[1 + n + k]
        _columns(P, T, k, ak, cols, 0, n)
        if want_D:
            Ik = P[1 + 2 * n + k]
            for j in range(n):
                for m in range(n):
                    v = cols[j] * cols[m] + cols[n + j] * cols[n + m] + Ik if (j <= k and m <= k) else 0.0
                    buf[oDs + (k * n + j) * n + m] = v
        if want_b:
            ax = -ak * T[0, k] * T[2, k]
            ay = -ak * T[1, k] * T[2, k] + g
            for i in range(k):
                ax = ax - P[1 + i] * T[0, i] * T[2, i]
                ay = ay - P[1 + i] * T[1, i] * T[2, i]
            for j in range(n):
                buf[obs + k * n + j] = cols[j] * ax + cols[n + j] * ay if j <= k else 0.0


@njit
def _fill_tip(P, T, buf, op, oJ, ojd, want_p, want_J, want_jd):
    """Tip p = sum_i l_i (c_i, s_i) into buf[op:op + 2], J = dp/dq into buf[oJ + r n + j], J_dot qd =
    -sum_i l_i omega_i^2 (c_i, s_i) into buf[ojd:ojd + 2]."""
    n = _n_of(P)
    if want_p:
        px, py = 0.0, 0.0
        for i in range(1, n):
            px += P[1 + i] * T[0, i]
            py += P[1 + i] * T[1, i]
        buf[op], buf[op + 1] = px + P[1] * T[0, 0], py + P[1] * T[1, 0]
    if want_J:
        _columns(P, T, n - 1, P[n], buf, oJ, oJ + n)
    if want_jd:
        jx, jy = -P[1] * T[0, 0] * T[2, 0], -P[1] * T[1, 0] * T[2, 0]
        for i in range(1, n):
            jx = jx - P[1 + i] * T[0, i] * T[2, i]
            jy = jy - P[1 + i] * T[1, i] * T[2, i]
        buf[ojd], buf[ojd + 1] = jx, jy


@njit
def _fill_known(P, dq, buf, oD0, ob0):
    """D0 = diag(armature) into buf[oD0 + j n + i], b0 = damping * dq into buf[ob0 + j]."""
    n = _n_of(P)
    for j in range(n):
        for i in range(n):
            buf[oD0 + j * n + i] = 0.0
        buf[oD0 + j * n + j] = P[1 + 3 * n + j]
        buf[ob0 + j] = P[1 + 4 * n + j] * dq[j]


@njit
def chain_tick_terms_into(P, q, dq, out):
    """The seven terms at (q, dq) into the flat buffer ``out`` (:func:`.kernels.term_size` (n, n, 2)), the
    trigonometry computed once."""
    n = _n_of(P)
    o1, o2, o3, o4, o5, o6 = term_offsets(n, n, 2)
    T = _trig(P, q, dq)
    _fill_links(P, T, out, o1, o3, True, True)
    _fill_tip(P, T, out, o4, o5, o6, True, True, True)
    _fill_known(P, dq, out, 0, o2)


@njit
def chain_tick_terms(P, q, dq):
    """(D0, Ds, b0, bs, p, J, jd) at (q, dq) (:mod:`.kernels`)."""
    n = _n_of(P)
    out = np.empty(term_size(n, n, 2))
    chain_tick_terms_into(P, q, dq, out)
    return term_views(out, n, n, 2)


@njit
def chain_potential(P, q):
    """(V0, Vs (n,)): V0 = 0, V_k = g y_k of link k's mass point, J per kg."""
    n = _n_of(P)
    g = P[0]
    Vs = np.empty(n)
    phi, y = 0.0, 0.0
    for k in range(n):
        phi = q[k] + phi if k else q[0]
        sk = math.sin(phi)
        Vs[k] = g * (y + P[1 + n + k] * sk)
        y += P[1 + k] * sk
    return 0.0, Vs


@njit
def chain_energies(P, q, dq):
    """(e0, es (n,)): e0 = dq^T D0 dq / 2, es_k = dq^T D_k dq / 2 + V_k, J (per kg)."""
    n = _n_of(P)
    D0, Ds = chain_tick_terms(P, q, dq)[:2]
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
def _iv_columns(P, W, k, ak, lo, hi, ox, oy):
    """:func:`_columns` in interval arithmetic (W rows: cos lo, hi, sin lo, hi of phi): x into
    (lo, hi)[ox + j], y into (lo, hi)[oy + j]."""
    txl, txh = iv_mul_f(W[2, k], W[3, k], -ak)
    tyl, tyh = iv_mul_f(W[0, k], W[1, k], ak)
    for j in range(k, -1, -1):
        lo[ox + j], hi[ox + j], lo[oy + j], hi[oy + j] = txl, txh, tyl, tyh
        if j:
            u, v = iv_mul_f(W[2, j - 1], W[3, j - 1], P[j])
            txl, txh = iv_sub(txl, txh, u, v)
            u, v = iv_mul_f(W[0, j - 1], W[1, j - 1], P[j])
            tyl, tyh = iv_add(tyl, tyh, u, v)


@njit
def chain_enclose_into(P, q_lo, q_hi, dq_lo, dq_hi, lo, hi):
    """Enclosures over the state box into the flat buffers lo, hi (:mod:`.kernels`): the formulas of
    :func:`chain_tick_terms` in interval arithmetic (:mod:`.interval`), in the same order of operations."""
    n = _n_of(P)
    g = P[0]
    o1, o2, o3, o4, o5, o6 = term_offsets(n, n, 2)
    lo[:] = 0.0
    hi[:] = 0.0
    W = np.empty((6, n))  # rows: cos phi (lo, hi), sin phi (lo, hi), omega^2 (lo, hi)
    pl, ph, wl, wh = q_lo[0], q_hi[0], dq_lo[0], dq_hi[0]
    for k in range(n):
        if k:
            pl, ph = iv_add(q_lo[k], q_hi[k], pl, ph)
            wl, wh = iv_add(dq_lo[k], dq_hi[k], wl, wh)
        W[0, k], W[1, k] = iv_cos(pl, ph)
        W[2, k], W[3, k] = iv_sin(pl, ph)
        W[4, k], W[5, k] = iv_sq(wl, wh)
    Xl, Xh = np.empty(2 * n), np.empty(2 * n)  # a link's columns: x at [j], y at [n + j]
    for k in range(n):
        ak, Ik = P[1 + n + k], P[1 + 2 * n + k]
        _iv_columns(P, W, k, ak, Xl, Xh, 0, n)
        u, v = iv_mul_f(W[0, k], W[1, k], -ak)
        axl, axh = iv_mul(u, v, W[4, k], W[5, k])
        u, v = iv_mul_f(W[2, k], W[3, k], -ak)
        u, v = iv_mul(u, v, W[4, k], W[5, k])
        ayl, ayh = iv_add_f(u, v, g)
        for i in range(k):
            u, v = iv_mul_f(W[0, i], W[1, i], P[1 + i])
            u, v = iv_mul(u, v, W[4, i], W[5, i])
            axl, axh = iv_sub(axl, axh, u, v)
            u, v = iv_mul_f(W[2, i], W[3, i], P[1 + i])
            u, v = iv_mul(u, v, W[4, i], W[5, i])
            ayl, ayh = iv_sub(ayl, ayh, u, v)
        for j in range(k + 1):
            for m in range(j, k + 1):
                u, v = iv_mul(Xl[j], Xh[j], Xl[m], Xh[m])
                x, y = iv_mul(Xl[n + j], Xh[n + j], Xl[n + m], Xh[n + m])
                u, v = iv_add(u, v, x, y)
                u, v = iv_add_f(u, v, Ik)
                lo[o1 + (k * n + j) * n + m], hi[o1 + (k * n + j) * n + m] = u, v
                lo[o1 + (k * n + m) * n + j], hi[o1 + (k * n + m) * n + j] = u, v
            u, v = iv_mul(Xl[j], Xh[j], axl, axh)
            x, y = iv_mul(Xl[n + j], Xh[n + j], ayl, ayh)
            lo[o3 + k * n + j], hi[o3 + k * n + j] = iv_add(u, v, x, y)
    for r in range(2):  # the tip: r = 0 (x, cos rows), r = 1 (y, sin rows)
        rl, rh = 2 * r, 2 * r + 1
        u, v = iv_mul_f(W[rl, 0], W[rh, 0], P[1])
        if n > 1:
            tl, th = iv_mul_f(W[rl, 1], W[rh, 1], P[2])
            tl, th = iv_add_f(tl, th, 0.0)  # the sum's start (0 + t) widens as the Python sum did
            for i in range(2, n):
                x, y = iv_mul_f(W[rl, i], W[rh, i], P[1 + i])
                tl, th = iv_add(tl, th, x, y)
            lo[o4 + r], hi[o4 + r] = iv_add(tl, th, u, v)
        else:
            lo[o4 + r], hi[o4 + r] = iv_add_f(u, v, 0.0)
        u, v = iv_mul_f(W[rl, 0], W[rh, 0], -P[1])
        jl, jh = iv_mul(u, v, W[4, 0], W[5, 0])
        for i in range(1, n):
            u, v = iv_mul_f(W[rl, i], W[rh, i], P[1 + i])
            u, v = iv_mul(u, v, W[4, i], W[5, i])
            jl, jh = iv_sub(jl, jh, u, v)
        lo[o6 + r], hi[o6 + r] = jl, jh
    _iv_columns(P, W, n - 1, P[n], lo, hi, o5, o5 + n)
    for j in range(n):
        lo[j * n + j] = hi[j * n + j] = P[1 + 3 * n + j]
        lo[o2 + j], hi[o2 + j] = iv_mul_f(dq_lo[j], dq_hi[j], P[1 + 4 * n + j])


@njit
def chain_enclose(P, q_lo, q_hi, dq_lo, dq_hi):
    """The 14 enclosure arrays (:mod:`.kernels`)."""
    n = _n_of(P)
    size = term_size(n, n, 2)
    lo, hi = np.empty(size), np.empty(size)
    chain_enclose_into(P, q_lo, q_hi, dq_lo, dq_hi, lo, hi)
    return enclosure_views(lo, hi, n, n, 2)


CHAIN_KERNELS = ModelKernels(chain_tick_terms, chain_tick_terms_into, chain_potential, chain_energies, chain_enclose,
                             chain_enclose_into)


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
    kernel_task_dim = 2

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
