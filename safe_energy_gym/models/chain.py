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

from ..errors import InvalidParameterError
from .interval import Interval, icos, interval_pair, isin, isq
from .protocol import Enclosure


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


class PlanarChain:
    """n-link planar chain (see the module docstring). ``lengths`` (m), ``link`` ("point" | "rod"),
    ``armature`` (kg m^2, scalar or per joint), ``damping`` (N m s/rad, scalar or per joint), ``g`` (m/s^2)."""

    psd_basis = True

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

    def __repr__(self) -> str:
        return (f"PlanarChain(lengths={self.lengths}, link={self.link!r}, armature={self.armature}, "
                f"damping={self.damping}, g={self.g})")

    # ------------------------------------------------------------------ generic core (floats or intervals)
    def _core(self, q, dq, sin, cos, sq, want_bias: bool = True):
        """Per-link columns of J_k, J_k_dot qd (+ g e_y), and the tip terms; works on floats or Intervals."""
        n, ls, a = self.n, self.lengths, self._a
        phi, om = [], []
        acc_p = 0.0
        acc_w = 0.0
        for k in range(n):
            acc_p = q[k] + acc_p if k else q[0]
            phi.append(acc_p)
            if dq is not None:
                acc_w = dq[k] + acc_w if k else dq[0]
                om.append(acc_w)
        c = [cos(v) for v in phi]
        s = [sin(v) for v in phi]
        om2 = [sq(v) for v in om] if dq is not None else None
        links = []
        for k in range(n):
            cols = [None] * (k + 1)
            tx, ty = -a[k] * s[k], a[k] * c[k]
            for j in range(k, -1, -1):
                cols[j] = (tx, ty)
                if j:
                    tx = tx - ls[j - 1] * s[j - 1]
                    ty = ty + ls[j - 1] * c[j - 1]
            acc = None
            if want_bias and dq is not None:
                ax = -a[k] * c[k] * om2[k]
                ay = -a[k] * s[k] * om2[k] + self.g
                for i in range(k):
                    ax = ax - ls[i] * c[i] * om2[i]
                    ay = ay - ls[i] * s[i] * om2[i]
                acc = (ax, ay)
            links.append((cols, acc))
        return c, s, om2, links

    def _basis_from_core(self, links, zero):
        n, inertia = self.n, self._I
        Ds, bs = [], []
        for k, (cols, acc) in enumerate(links):
            D = [[zero for _ in range(n)] for _ in range(n)]
            for j in range(k + 1):
                for m in range(j, k + 1):
                    v = cols[j][0] * cols[m][0] + cols[j][1] * cols[m][1] + inertia[k]
                    D[j][m] = v
                    D[m][j] = v
            Ds.append(D)
            if acc is not None:
                b = [zero] * n
                for j in range(k + 1):
                    b[j] = cols[j][0] * acc[0] + cols[j][1] * acc[1]
                bs.append(b)
        return Ds, bs

    def _tip(self, c, s, om2):
        n, ls = self.n, self.lengths
        px = sum(ls[i] * c[i] for i in range(1, n)) + ls[0] * c[0]
        py = sum(ls[i] * s[i] for i in range(1, n)) + ls[0] * s[0]
        Jx, Jy = [None] * n, [None] * n
        tx, ty = -ls[n - 1] * s[n - 1], ls[n - 1] * c[n - 1]
        for j in range(n - 1, -1, -1):
            Jx[j], Jy[j] = tx, ty
            if j:
                tx = tx - ls[j - 1] * s[j - 1]
                ty = ty + ls[j - 1] * c[j - 1]
        jd = None
        if om2 is not None:
            jx = -ls[0] * c[0] * om2[0]
            jy = -ls[0] * s[0] * om2[0]
            for i in range(1, n):
                jx = jx - ls[i] * c[i] * om2[i]
                jy = jy - ls[i] * s[i] * om2[i]
            jd = (jx, jy)
        return (px, py), (Jx, Jy), jd

    # ------------------------------------------------------------------ protocol (the filter's view)
    def inertia_basis(self, q) -> tuple[np.ndarray, list[np.ndarray]]:
        """(D0, [D_1, ..., D_n]): D0 = diag(armature), D_k = J_k^T J_k + I_k w_k w_k^T; each (n, n), kg m^2 (per kg)."""
        q = [float(v) for v in q]
        _, _, _, links = self._core(q, None, math.sin, math.cos, None, want_bias=False)
        Ds, _ = self._basis_from_core(links, 0.0)
        return np.diag(self.armature), [np.array(D) for D in Ds]

    def bias_basis(self, q, dq) -> tuple[np.ndarray, list[np.ndarray]]:
        """(b0, [b_1, ..., b_n]): b0 = damping * dq, b_k = J_k^T (J_k_dot dq + g e_y); each (n,), N m (per kg)."""
        q = [float(v) for v in q]
        dq = [float(v) for v in dq]
        _, _, _, links = self._core(q, dq, math.sin, math.cos, lambda v: v * v)
        _, bs = self._basis_from_core(links, 0.0)
        return np.array([d * w for d, w in zip(self.damping, dq, strict=True)]), [np.array(b) for b in bs]

    def task_point(self, q) -> np.ndarray:
        """Tip position (x, y) in m, shape (2,)."""
        q = [float(v) for v in q]
        c, s, _, _ = self._core(q, None, math.sin, math.cos, None, want_bias=False)
        return np.array(self._tip(c, s, None)[0])

    def task_jacobian(self, q) -> np.ndarray:
        """d(tip)/dq, shape (2, n), m/rad."""
        q = [float(v) for v in q]
        c, s, _, _ = self._core(q, None, math.sin, math.cos, None, want_bias=False)
        return np.array(self._tip(c, s, None)[1])

    def task_jdot_qdot(self, q, dq) -> np.ndarray:
        """J_dot qdot of the tip, m/s^2, shape (2,)."""
        q = [float(v) for v in q]
        dq = [float(v) for v in dq]
        c, s, om2, _ = self._core(q, dq, math.sin, math.cos, lambda v: v * v, want_bias=False)
        return np.array(self._tip(c, s, om2)[2])

    def potential_basis(self, q) -> tuple[float, list[float]]:
        """(V0, [V_1, ..., V_n]) with V_k = g y_k (J per kg) of link k's mass point; V0 = 0."""
        q = [float(v) for v in q]
        phi = np.cumsum(q)
        s = np.sin(phi)
        out, y = [], 0.0
        for k in range(self.n):
            out.append(self.g * (y + self._a[k] * s[k]))
            y += self.lengths[k] * s[k]
        return 0.0, out

    def enclose(self, q_lo, q_hi, dq_lo, dq_hi) -> Enclosure:
        """Rigorous enclosures over the box [q_lo, q_hi] x [dq_lo, dq_hi] (interval evaluation of the same
        formulas, :mod:`.interval`): D0, D_k, b0, b_k, tip, its Jacobian and J_dot qdot, each (lo, hi)."""
        q = [Interval(float(a), float(b)) for a, b in zip(q_lo, q_hi, strict=True)]
        dq = [Interval(float(a), float(b)) for a, b in zip(dq_lo, dq_hi, strict=True)]
        c, s, om2, links = self._core(q, dq, isin, icos, isq)
        Ds, bs = self._basis_from_core(links, Interval(0.0))
        pt, (Jx, Jy), jd = self._tip(c, s, om2)

        def pair(m):
            return interval_pair(m)

        A = np.diag(self.armature)
        b0 = [Interval(d) * x for d, x in zip(self.damping, dq, strict=True)]
        return Enclosure(
            D0=(A, A.copy()), D=[pair(D) for D in Ds], b0=pair(b0), b=[pair(b) for b in bs],
            p=pair(list(pt)), J=pair([Jx, Jy]), jd=pair(list(jd)),
        )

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
