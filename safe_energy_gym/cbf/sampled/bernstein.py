"""Worst case over the scale box through the Bernstein form of the det-scaled face condition.

For a face functional L(u, s) = c^T D(s)^-1 (u - b(s)) + c0 (notes, section 1) and det D(s) > 0 on the box,

    L(u, s) <= thr   <=>   P(u, s) = c^T adj(D(s)) (u - b(s)) - (thr - c0) det D(s) <= 0.          (B1)

P is a polynomial in s of degree <= n in each scale (det D is of degree <= rank D_i <= n in s_i; the
cofactors of degree <= n - 1, times b affine in s), and **affine in u and in thr**. On a sub-box, P is
interpolated exactly on a tensor grid of (n + 1)^p points and converted to its Bernstein coefficients

    beta_k(u, thr) = BA_k . u - Ba_k - (thr - c0) Bd_k,                                            (B2)

(BA_k, Ba_k, Bd_k: the Bernstein coefficients of adj(D) c, c^T adj(D) b and det D). Since the Bernstein
basis is non-negative and sums to one on the box, max_box P <= max_k beta_k: the rows beta_k(u) <= 0
are a **sufficient** condition for (B1) on the whole sub-box, linear in u, so the admissible torques get
a polyhedral inner approximation (no sampling, no cutting-plane loop). The vertex coefficients equal P at
the box corners, so the bound is exact whenever the worst case sits at a corner (the common case, and
the arm's monotone direction); splitting the box tightens the others (halving the box divides the gap
by ~4 for smooth P).

The worst-case *value* of L on a sub-box is bounded by c0 + max_k (BA_k . u - Ba_k) / Bd_k when every
Bd_k > 0 (:func:`max_value`).

Rounding: the grid values use float64 adjugates and determinants (compiled, :mod:`.kernels`); the rows are tightened by a relative
1e-9 of their magnitude (this is not an interval-verified computation).
"""

from __future__ import annotations

import itertools
import math

import numpy as np

from .kernels import ROW_SLACK, bernstein_transform, face_coefficients_packed, vertex_mu0, violation


def _to_bernstein_matrix(d: int) -> np.ndarray:
    """M with Bernstein coefficients = M @ values on the nodes j/d (j = 0..d) of [0, 1]."""
    t = np.linspace(0.0, 1.0, d + 1)
    V = np.vander(t, d + 1, increasing=True)
    T = np.zeros((d + 1, d + 1))
    for k in range(d + 1):
        for j in range(k + 1):
            T[k, j] = math.comb(k, j) / math.comb(d, j)
    return T @ np.linalg.inv(V)


class BernsteinGrid:
    """Tensor grids and transforms for p scales, per-scale degree d, on the sub-boxes of a split box."""

    def __init__(self, p: int, d: int) -> None:
        self.p, self.d = p, d
        self.M = _to_bernstein_matrix(d)
        t = np.linspace(0.0, 1.0, d + 1)
        self.nodes = np.array(list(itertools.product(t, repeat=p)))  # (G, p), G = (d + 1)^p
        self.G = self.nodes.shape[0]
        self._sub: dict[int, np.ndarray] = {}

    def sub_index(self, K: int) -> np.ndarray:
        """The sub-box of each coefficient row (K * G,) (cached per K)."""
        out = self._sub.get(K)
        if out is None:
            out = self._sub[K] = np.repeat(np.arange(K), self.G)
        return out

    def points(self, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
        """Grid points of each sub-box: lo, hi (K, p) -> (K * G, p)."""
        return (lo[:, None, :] + self.nodes[None, :, :] * (hi - lo)[:, None, :]).reshape(-1, self.p)

    def transform(self, values: np.ndarray, K: int, absolute: bool = False) -> np.ndarray:
        """Values on the grids (K * G, ...) -> Bernstein coefficients (K * G, ...) per sub-box; with
        ``absolute`` the transform by |M| (a bound on the coefficients' radii from the values' radii)."""
        tail = values.shape[1:]
        flat = np.ascontiguousarray(values, dtype=float).reshape(K * self.G, -1)
        return bernstein_transform(flat, self.M, K, self.p, bool(absolute)).reshape((K * self.G,) + tail)


def _edges(lo, hi, k: int) -> np.ndarray:
    """Geometric cut points of every scale (p, k + 1)."""
    return np.array([np.geomspace(a, b, k + 1) if b > a else np.array([a] * (k + 1))
                     for a, b in zip(lo.tolist(), hi.tolist(), strict=True)])


_GRID_INDEX: dict = {}


def _grid_index(k: int, p: int) -> tuple[np.ndarray, np.ndarray]:
    """(sub-box multi-indices (k^p, p) in C order, flat vertex indices of each sub-box's 2^p corners
    (k^p, 2^p) in the ((k + 1)^p,) vertex grid), cached per (k, p)."""
    out = _GRID_INDEX.get((k, p))
    if out is None:
        subs = np.array(list(itertools.product(range(k), repeat=p)), dtype=np.int64).reshape(-1, p)
        corners = np.array(list(itertools.product(range(2), repeat=p)), dtype=np.int64).reshape(-1, p)
        multi = subs[:, None, :] + corners[None, :, :]  # (K, 2^p, p)
        flat = np.ravel_multi_index(tuple(multi[..., i] for i in range(p)), (k + 1,) * p)
        out = _GRID_INDEX[(k, p)] = (subs, flat)
    return out


def split_box(lo, hi, k: int) -> tuple[np.ndarray, np.ndarray]:
    """The box [lo, hi] (p,) cut into k pieces per scale, geometrically (k^p sub-boxes, each (p,))."""
    lo = np.asarray(lo, dtype=float)
    hi = np.asarray(hi, dtype=float)
    p = lo.shape[0]
    edges = _edges(lo, hi, k)
    subs, _ = _grid_index(k, p)
    axis = np.arange(p)
    return edges[axis, subs], edges[axis, subs + 1]


class ScalePartition:
    """The scale box [lo, hi] (p,) cut into k pieces per scale geometrically: sub-boxes ``lo``, ``hi``
    (K = k^p, p), the vertex grid ``edges`` and, per sub-box, the flat indices of its 2^p vertices."""

    def __init__(self, lo, hi, k: int) -> None:
        self.k = k
        lo = np.asarray(lo, dtype=float)
        hi = np.asarray(hi, dtype=float)
        p = lo.shape[0]
        edges = _edges(lo, hi, k)
        self.edges = list(edges)
        subs, self.vertex_index = _grid_index(k, p)  # (K, 2^p)
        axis = np.arange(p)
        self.lo, self.hi = edges[axis, subs], edges[axis, subs + 1]
        grid = np.meshgrid(*self.edges, indexing="ij")
        self.vertices = np.stack([g.ravel() for g in grid], axis=1)  # ((k+1)^p, p)
        self.K = self.lo.shape[0]

    def mu0(self, D0, Ds) -> np.ndarray:
        """lambda_min(D(x0, s)) at every sub-box's vertices, (K, 2^p) (widened by a relative 1e-9;
        :func:`.kernels.vertex_mu0`)."""
        return vertex_mu0(D0, Ds, self.vertices, self.vertex_index)


def face_coefficients(grid: BernsteinGrid, D0, Ds, b0, bs, C, lo, hi):
    """Bernstein coefficients of adj(D) c_f, c_f^T adj(D) b and det D for faces C (n, F) on sub-boxes lo, hi (K, p)
    (compiled: :func:`.kernels.face_coefficients_packed`, adjugate and determinant per grid point).

    Returns BA (K*G, n, F), Ba (K*G, F), Bd (K*G,), the sub-box index of each row (K*G,) and the smallest
    det D on the grid.
    """
    BA, Ba, Bd, det_min = face_coefficients_packed(grid.nodes, grid.M, D0, Ds, b0, bs,
                                                   np.ascontiguousarray(C, dtype=float), lo, hi)
    return BA, Ba, Bd, grid.sub_index(lo.shape[0]), det_min


def max_value(BA_f, Ba_f, Bd, c0: float, u, thr_rows=None) -> float:
    """Upper bound of max over the sub-boxes of L(u, s) - thr for one face (inf if some Bd_k <= 0);
    thr_rows: the threshold of each row's sub-box (default 0: the bound of L itself). BA_f (R, n),
    Ba_f (R,), Bd (R,) (:func:`.kernels.violation` with one entry)."""
    R = Bd.shape[0]
    thr = np.zeros((1, R)) if thr_rows is None else np.asarray(thr_rows, dtype=float).reshape(1, R)
    return violation(np.ascontiguousarray(BA_f, dtype=float).reshape(R, -1, 1),
                     np.ascontiguousarray(Ba_f, dtype=float).reshape(R, 1), np.asarray(Bd, dtype=float),
                     np.arange(R), _ZERO_POS, _ONE_SIGN, np.array([float(c0)]), thr, np.asarray(u, dtype=float))


_ZERO_POS = np.zeros(1, dtype=np.int64)
_ONE_SIGN = np.ones(1)


__all__ = ["ROW_SLACK", "BernsteinGrid", "ScalePartition", "face_coefficients", "max_value", "split_box"]
