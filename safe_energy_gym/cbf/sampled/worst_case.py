"""Worst case of a face functional over the scale box: a rigorous upper bound by branch and bound.

For a fixed state, torque u (n,) and face (c (n,), c0), the functional of the notes (section 1)

    L(s) = c^T D(s)^-1 (u - b(s)) + c0,   D(s) = D0 + sum_i s_i D_i,   b(s) = b0 + sum_i s_i b_i,

is maximised over a box of scales. On a sub-box B, with x_c = D(s_c)^-1 (u - b(s_c)), y_c = D(s_c)^-1 c,
w_i = b_i + D_i x_c, delta = s - s_c, the identities

    x(s) - x_c = -D(s)^-1 W delta,    y(s) = y_c - D(s)^-1 sum_j delta_j D_j y_c      (W = [w_1 .. w_p])

give the exact expansion  L(s) = L(s_c) - y_c^T W delta + (sum_j delta_j D_j y_c)^T D(s)^-1 W delta,  so

    max_B L <= L(s_c) + sum_i max(-g_i delta_i over B) + (sum_j rho_j |D_j y_c|)(sum_i rho_i |w_i|) / lambda_B

with g = W^T y_c, rho_i = max |delta_i| on B and lambda_B <= lambda_min(D(s)) on B (for PSD D_i, the
smallest eigenvalue of D at the box's lower corner, as D(s) >= D(s_lo); otherwise Weyl's bound
lambda_min(D(s_c)) - sum_i rho_i ||D_i||). The bound is exact to first order and its remainder shrinks
quadratically under subdivision. Boxes whose bound is below the threshold are discarded; the others are
split (at the geometric mean of each scale, 2^p children) level by level, evaluated in one batch. Every
evaluated point gives a lower bound (an attained value). So the answer is one of:

- ``OK``: the upper bound over the whole box is <= threshold (proven, not sampled);
- ``VIOLATED``: a scale vector s* with L(s*) > threshold was found (its row is a valid cut);
- ``UNKNOWN``: the level limit was reached in between (treated as not proven).

Rounding: linear solves and eigenvalues in float64; the bound is widened by a relative 1e-9 (not an
interval-verified computation).
"""

from __future__ import annotations

import numpy as np

OK, VIOLATED, UNKNOWN = 0, 1, 2
REL_SLACK = 1e-9


class ScaleContext:
    """Per-tick data at the state x0: D0 (n, n), Ds (p, n, n), b0 (n,), bs (p, n), the box lo, hi (p,)."""

    __slots__ = ("D0", "Ds", "b0", "bs", "dnorm", "hi", "lo", "n", "p", "psd")

    def __init__(self, D0, Ds, b0, bs, lo, hi, psd: bool = True) -> None:
        self.D0 = np.asarray(D0, dtype=float)
        self.Ds = np.asarray(Ds, dtype=float)
        self.b0 = np.asarray(b0, dtype=float)
        self.bs = np.asarray(bs, dtype=float)
        self.lo = np.asarray(lo, dtype=float)
        self.hi = np.asarray(hi, dtype=float)
        self.n = self.D0.shape[0]
        self.p = self.Ds.shape[0]
        self.psd = psd
        self.dnorm = np.linalg.norm(self.Ds, ord=2, axis=(1, 2)) if not psd else None

    def D(self, s) -> np.ndarray:
        """D(s) for s of shape (p,) or (B, p) -> (n, n) or (B, n, n)."""
        return self.D0 + np.tensordot(s, self.Ds, axes=(-1, 0))

    def b(self, s) -> np.ndarray:
        return self.b0 + s @ self.bs

    def value(self, c, c0, u, s) -> float:
        """L(u, s) exactly (one solve)."""
        return float(c @ np.linalg.solve(self.D(s), np.asarray(u) - self.b(s))) + c0

    def row(self, c, c0, s):
        """(y, k0) with L(u, s) = y^T u + k0 at the fixed scales s."""
        y = np.linalg.solve(self.D(s), c)
        return y, c0 - float(y @ self.b(s))


def _bounds(ctx: ScaleContext, c, c0, u, lo, hi):
    """Upper bounds, attained values and their points for a batch of boxes lo, hi (B, p)."""
    sc = 0.5 * (lo + hi)
    Dc = ctx.D(sc)  # (B, n, n)
    rc = u - ctx.b(sc)  # (B, n)
    B = lo.shape[0]
    rhs = np.stack([rc, np.broadcast_to(c, rc.shape)], axis=2)  # (B, n, 2)
    sol = np.linalg.solve(Dc, rhs)
    xc, yc = sol[:, :, 0], sol[:, :, 1]
    Lc = xc @ c + c0  # (B,)
    W = ctx.bs[None, :, :] + np.einsum("pij,bj->bpi", ctx.Ds, xc)  # (B, p, n)
    g = np.einsum("bpi,bi->bp", W, yc)  # dL/ds = -g
    dlo, dhi = lo - sc, hi - sc
    lin = np.maximum(-g * dlo, -g * dhi).sum(axis=1)
    rho = np.maximum(-dlo, dhi)
    DY = np.einsum("pij,bj->bpi", ctx.Ds, yc)
    if ctx.psd:
        lam = np.linalg.eigvalsh(ctx.D(lo))[:, 0]
    else:
        lam = np.linalg.eigvalsh(Dc)[:, 0] - rho @ ctx.dnorm
    lam = lam * (1.0 - 1e-9)
    rem = (rho * np.linalg.norm(DY, axis=2)).sum(axis=1) * (rho * np.linalg.norm(W, axis=2)).sum(axis=1)
    with np.errstate(divide="ignore", invalid="ignore"):
        rem = np.where(lam > 0.0, rem / np.where(lam > 0.0, lam, 1.0), np.inf)
    ub = Lc + lin + rem
    ub = ub + REL_SLACK * (np.abs(Lc) + lin + rem + 1.0)
    # attained values: the center and the linear part's maximising corner
    corner = np.where(g > 0.0, lo, hi)
    Dk = ctx.D(corner)
    xk = np.linalg.solve(Dk, (u - ctx.b(corner))[:, :, None])[:, :, 0]
    Lk = xk @ c + c0
    best_i = int(np.argmax(np.maximum(Lc, Lk)))
    if Lk[best_i] >= Lc[best_i]:
        arg, val = corner[best_i], float(Lk[best_i])
    else:
        arg, val = sc[best_i], float(Lc[best_i])
    del B
    return ub, val, arg


def _split(lo, hi):
    """Split each box into 2^p children at the geometric mean of every scale."""
    p = lo.shape[1]
    mid = np.sqrt(lo * hi)
    los, his = [lo], [hi]
    for i in range(p):
        nl, nh = [], []
        for L_, H_ in zip(los, his, strict=True):
            a_hi = H_.copy()
            a_hi[:, i] = mid[:, i]
            b_lo = L_.copy()
            b_lo[:, i] = mid[:, i]
            nl += [L_, b_lo]
            nh += [a_hi, H_]
        los, his = nl, nh
    return np.concatenate(los), np.concatenate(his)


def worst_case(ctx: ScaleContext, c, c0: float, u, threshold: float, max_levels: int = 5):
    """Decide max over the box of L(u, s) <= threshold (see the module docstring).

    Returns (status, attained value, its scales s* (p,), upper bound over the box).
    """
    u = np.asarray(u, dtype=float)
    c = np.asarray(c, dtype=float)
    lo, hi = ctx.lo[None, :], ctx.hi[None, :]
    best_val, best_s = -np.inf, ctx.lo
    ub_all = np.inf
    for level in range(max_levels + 1):
        ub, val, arg = _bounds(ctx, c, c0, u, lo, hi)
        if val > best_val:
            best_val, best_s = val, arg
        keep = ub > threshold
        ub_all = max(float(ub.max()), best_val)
        if best_val > threshold:
            return VIOLATED, best_val, best_s, ub_all
        if not keep.any():
            return OK, best_val, best_s, ub_all
        if level == max_levels or keep.sum() > 64:
            break
        lo, hi = _split(lo[keep], hi[keep])
    return UNKNOWN, best_val, best_s, ub_all


def upper_bound(ctx: ScaleContext, c, c0: float, u, tol: float, max_levels: int = 4) -> float:
    """A rigorous upper bound of max over the box of L(u, s), refined until within ``tol`` of an attained
    value or the level limit (used to rank fallback candidates by their worst-case violation)."""
    u = np.asarray(u, dtype=float)
    c = np.asarray(c, dtype=float)
    lo, hi = ctx.lo[None, :], ctx.hi[None, :]
    best = -np.inf
    ub_final = np.inf
    for level in range(max_levels + 1):
        ub, val, _ = _bounds(ctx, c, c0, u, lo, hi)
        best = max(best, val)
        ub_final = float(ub.max())
        keep = ub > best + tol
        if not keep.any() or level == max_levels or keep.sum() > 64:
            # boxes not kept are below best + tol; the kept ones are bounded by their ub
            return max(best + tol, float(ub[keep].max()) if keep.any() else best + tol)
        lo, hi = _split(lo[keep], hi[keep])
    return ub_final


__all__ = ["OK", "UNKNOWN", "VIOLATED", "ScaleContext", "upper_bound", "worst_case"]
