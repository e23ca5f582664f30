"""Small dense QPs in closed form by active-set enumeration (plain Python floats).

Problem (variables x = (u, delta) with delta present only when ``slack_penalty`` p is given):

    minimize  ||u - u_ref||^2 + p delta^2
    s.t.      A x <= b                       (m rows; rows with a delta coefficient are "slack rows")
              |u_i| <= u_max_i               (optional torque box)

This is the (MFQP) of (53)-(55) with a reference torque, the projections (28)/(37) with u_ref != 0, and the
model-based baseline's HOCBF rows with a torque box. With z = (u, sqrt(p) delta) the objective is
||z - z_ref||^2, i.e. a Euclidean projection onto a polyhedron in k = n (+1) <= 3 (or a few more)
dimensions. The optimum satisfies KKT on some linearly independent active set; every such subset is
enumerated (smallest first, early exit at the first KKT point), each by a tiny Gauss elimination.

If the rows are infeasible (possible only with the torque box or contradictory rows), the result is the
least-violating choice: the u that minimizes the largest row violation (rows normalised to unit normal in
z-space) inside the box, then the closest point to u_ref with the rows relaxed by that violation;
``feasible`` is False. Never NaN.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from itertools import combinations

from ..errors import InvalidInputError, InvalidParameterError

#: feasibility tolerance (relative, in row-normalised z units)
FEAS_TOL = 1e-9
_SING = 1e-11  # relative pivot below which an active set is treated as linearly dependent


@dataclass(frozen=True)
class QPSolution:
    """Result of :func:`solve_qp`.

    x: optimal variables (u_1..u_n, then delta if a slack is present), N m (delta in the CLF's units).
    feasible: False when no point satisfies every row; x is then the least-violating choice.
    active: indices of active constraints (rows of A first, then box rows +u_0, -u_0, +u_1, ...).
    max_violation: max over rows and box of the row-normalised violation (<= ~0 when feasible).
    """

    x: tuple[float, ...]
    feasible: bool
    active: tuple[int, ...]
    max_violation: float

    @property
    def u(self) -> tuple[float, ...]:
        return self.x


def project_halfspace(a, s_max: float, u_ref) -> tuple[float, ...]:
    """argmin ||u - u_ref||^2 s.t. a . u <= s_max, closed form; a, u_ref sequences of n floats.

    a = 0 is handled: the constraint is 0 <= s_max and u_ref is returned (it holds or nothing can help).
    """
    s = 0.0
    aa = 0.0
    for ai, ui in zip(a, u_ref, strict=False):
        s += ai * ui
        aa += ai * ai
    if s <= s_max:
        return tuple(u_ref)
    if aa == 0.0:
        amax = max(abs(ai) for ai in a) if len(a) else 0.0
        if amax == 0.0:
            return tuple(u_ref)
        return project_halfspace([ai / amax for ai in a], s_max / amax, u_ref)  # |a|^2 underflowed
    lam = (s - s_max) / aa
    return tuple(ui - lam * ai for ai, ui in zip(a, u_ref, strict=False))


def _solve_linear(M: list[list[float]], r: list[float]) -> list[float] | None:
    """Gauss elimination with partial pivoting on a small dense system; None if (near) singular."""
    k = len(r)
    if k == 1:
        d = M[0][0]
        return None if abs(d) < _SING else [r[0] / d]
    if k == 2:
        a, b, c, d = M[0][0], M[0][1], M[1][0], M[1][1]
        det = a * d - b * c
        scale = max(abs(a), abs(b), abs(c), abs(d), 1e-300)
        if abs(det) < _SING * scale * scale:
            return None
        return [(d * r[0] - b * r[1]) / det, (a * r[1] - c * r[0]) / det]
    if k == 3:
        (a, b, c), (d, e, f), (g, h, i) = M
        c0, c1, c2 = e * i - f * h, f * g - d * i, d * h - e * g
        det = a * c0 + b * c1 + c * c2
        scale = max(abs(a), abs(b), abs(c), abs(d), abs(e), abs(f), abs(g), abs(h), abs(i), 1e-300)
        if abs(det) < _SING * scale * scale * scale:
            return None
        r0, r1, r2 = r
        return [
            (r0 * c0 + b * (f * r2 - r1 * i) + c * (r1 * h - e * r2)) / det,
            (a * (r1 * i - f * r2) + r0 * c1 + c * (d * r2 - r1 * g)) / det,
            (a * (e * r2 - r1 * h) + b * (r1 * g - d * r2) + r0 * c2) / det,
        ]
    A = [[*row[:], ri] for row, ri in zip(M, r, strict=False)]
    scale = max(max(abs(v) for v in row[:k]) for row in A) or 1.0
    for col in range(k):
        piv = max(range(col, k), key=lambda i: abs(A[i][col]))
        if abs(A[piv][col]) < _SING * scale:
            return None
        A[col], A[piv] = A[piv], A[col]
        p = A[col][col]
        for i in range(col + 1, k):
            f = A[i][col] / p
            if f != 0.0:
                Ai, Ac = A[i], A[col]
                for j in range(col, k + 1):
                    Ai[j] -= f * Ac[j]
    x = [0.0] * k
    for i in range(k - 1, -1, -1):
        s = A[i][k] - sum(A[i][j] * x[j] for j in range(i + 1, k))
        x[i] = s / A[i][i]
    return x


def _dot(a, b) -> float:
    return sum(x * y for x, y in zip(a, b, strict=False))


def _enumerate(rows, betas, zref, tol_rel=FEAS_TOL):
    """Projection of zref onto {z : rows[i] . z <= betas[i]} (rows unit-norm). Returns (z, active) or None.

    With z = zref - sum_S lam_i a_i, every row value is a_j . zref - sum_S lam_i G_ji (Gram matrix G), so a
    candidate is checked without forming z.
    """
    m = len(rows)
    k = len(zref)
    znorm = math.sqrt(_dot(zref, zref))
    val = [_dot(r, zref) for r in rows]
    tols = [tol_rel * (1.0 + abs(bb) + znorm) for bb in betas]
    violated = [i for i in range(m) if val[i] - betas[i] > tols[i]]
    if not violated:
        return tuple(zref), ()
    # the optimal active set contains a row violated at zref (sum_S lam_i (a_i.zref - b_i) = |z* - zref|^2 > 0)
    cols: dict[int, list[float]] = {}

    def col(i):
        c = cols.get(i)
        if c is None:
            ri = rows[i]
            c = cols[i] = [_dot(r, ri) for r in rows]
        return c

    vset = set(violated)
    best = None
    for size in range(1, min(k, m) + 1):
        if size == 1:
            subsets = ((i,) for i in violated)
        else:
            subsets = (S for S in combinations(range(m), size) if not vset.isdisjoint(S))
        for S in subsets:
            if size == 1:
                i = S[0]
                lam = [val[i] - betas[i]]
                Gc = [col(i)]
            else:
                Gc = [col(i) for i in S]
                lam = _solve_linear([[Gc[b][a] for b in range(size)] for a in S], [val[i] - betas[i] for i in S])
                if lam is None:
                    continue
            ok = True
            for j in range(m):
                if j in S:
                    continue
                vj = val[j]
                for li, c in zip(lam, Gc, strict=False):
                    vj -= li * c[j]
                if vj - betas[j] > tols[j]:
                    ok = False
                    break
            if not ok:
                continue
            z = list(zref)
            for li, i in zip(lam, S, strict=False):
                ri = rows[i]
                for j in range(k):
                    z[j] -= li * ri[j]
            if size > 1:  # one step of iterative refinement (nearly parallel active rows)
                res = [_dot(rows[i], z) - betas[i] for i in S]
                dl = _solve_linear([[Gc[b][a] for b in range(size)] for a in S], res)
                if dl is not None:
                    for di, i in zip(dl, S, strict=False):
                        ri = rows[i]
                        for j in range(k):
                            z[j] += di * ri[j]
                    lam = [li - di for li, di in zip(lam, dl, strict=False)]
            if min(lam) >= -1e-9 * (1.0 + max(abs(v) for v in lam)):
                return tuple(z), S
            d = sum((zj - rj) ** 2 for zj, rj in zip(z, zref, strict=False))
            if best is None or d < best[0]:
                best = (d, tuple(z), S)
    if best is not None:
        return best[1], best[2]
    return None


def _least_violating(rows, betas, hard, hard_b, kdim, art_bound, boxed):
    """min t s.t. rows[i].u - t <= betas[i], hard rows (box), |u_j| <= art_bound for unboxed j, by vertex
    enumeration of the LP in (u, t) (only vertices with at least one relaxed row can bound t)."""
    relaxed = [([*list(r), -1.0], bb) for r, bb in zip(rows, betas, strict=False)]
    others = [([*list(r), 0.0], bb) for r, bb in zip(hard, hard_b, strict=False)]
    for j in range(kdim):
        if not boxed:
            for sgn in (1.0, -1.0):
                e = [0.0] * (kdim + 1)
                e[j] = sgn
                others.append((e, art_bound))
    cons = relaxed + others
    nr = len(relaxed)
    best_t, best_z = math.inf, None
    for S in combinations(range(len(cons)), kdim + 1):
        if S[0] >= nr:
            break  # combinations are lexicographic: every later subset lacks a relaxed row
        sol = _solve_linear([cons[i][0] for i in S], [cons[i][1] for i in S])
        if sol is None or sol[-1] >= best_t:
            continue
        ok = True
        for c, rb in cons:
            if _dot(c, sol) > rb + 1e-9 * (1.0 + abs(rb)):
                ok = False
                break
        if ok:
            best_t, best_z = sol[-1], sol[:-1]
    return best_t, best_z


def solve_qp(A, b, u_ref, *, u_max=None, slack_penalty: float | None = None) -> QPSolution:
    """Solve the small QP of the module docstring exactly (closed form by active-set enumeration).

    A: (m, k) rows (sequence of sequences or array), k = n, or n + 1 with the last column the slack's
    coefficient when ``slack_penalty`` p > 0 is given. b: (m,). u_ref: (n,) N m. u_max: None or (n,) > 0.
    Returns a :class:`QPSolution` (x has k entries).
    """
    u_ref = [float(v) for v in u_ref]
    n = len(u_ref)
    k = n + (1 if slack_penalty is not None else 0)
    A = [[float(v) for v in row] for row in A]
    b = [float(v) for v in b]
    if len(A) != len(b) or any(len(row) != k for row in A):
        raise InvalidInputError(
            f"solve_qp: got A with rows of lengths {[len(r) for r in A]} and b of length {len(b)}; "
            f"expected {len(b)} rows of length {k} (n = {n}{' + slack' if k > n else ''})."
        )
    if not all(math.isfinite(v) for row in A for v in row) or not all(math.isfinite(v) for v in b + u_ref):
        raise InvalidInputError("solve_qp: got NaN or inf in A, b or u_ref; expected finite values.")
    sw = 1.0
    if slack_penalty is not None:
        if not (math.isfinite(slack_penalty) and slack_penalty > 0):
            raise InvalidParameterError(f"solve_qp: slack_penalty got {slack_penalty!r}; expected p > 0.")
        sw = math.sqrt(slack_penalty)
    box = None
    if u_max is not None:
        box = [float(v) for v in u_max]
        if len(box) != n or not all(math.isfinite(v) and v > 0 for v in box):
            raise InvalidParameterError(f"solve_qp: u_max got {u_max!r}; expected {n} finite values > 0 (N m).")
    return _solve(A, b, u_ref, box, sw)


def _solve(A, b, u_ref, box, sw) -> QPSolution:
    """Unvalidated core of :func:`solve_qp` (sw = sqrt(p), or 1.0 without a slack)."""
    n = len(u_ref)
    k = len(A[0]) if A else n
    has_slack = k > n
    zref = u_ref + [0.0] * (k - n)
    rows, betas, idx, zero_bad = [], [], [], []
    for i, (row, bi) in enumerate(zip(A, b, strict=False)):
        zr = row[:n] + ([row[n] / sw] if has_slack else [])
        nr = math.hypot(*zr)
        if nr == 0.0:
            if bi < 0.0:
                zero_bad.append(-bi)
            continue
        rows.append([v / nr for v in zr])
        betas.append(bi / nr)
        idx.append(i)
    m_rows = len(rows)
    if box is not None:
        for j in range(n):
            for sgn in (1.0, -1.0):
                e = [0.0] * k
                e[j] = sgn
                rows.append(e)
                betas.append(box[j])
                idx.append(len(A) + 2 * j + (0 if sgn > 0 else 1))
    res = None if zero_bad else _enumerate(rows, betas, zref)
    if res is not None:
        z, S = res
        x = tuple(z[:n]) + ((z[n] / sw,) if has_slack else ())
        viol = max([_dot(r, z) - bb for r, bb in zip(rows, betas, strict=False)] or [0.0])
        return QPSolution(x, True, tuple(idx[i] for i in S), viol)
    # ---- infeasible: least-violating choice (slack rows are always satisfiable through delta) ----
    relax = [i for i in range(m_rows) if not (has_slack and rows[i][n] != 0.0)]
    urows = [rows[i][:n] for i in relax]
    ubetas = [betas[i] for i in relax]
    hard = [rows[i][:n] for i in range(m_rows, len(rows))]
    hard_b = [betas[i] for i in range(m_rows, len(rows))]
    scale = 1.0 + max([abs(v) for v in betas] + [abs(v) for v in u_ref])
    t, zu = _least_violating(urows, ubetas, hard, hard_b, n, 1e3 * scale, box is not None)
    if zu is None:  # cannot happen with a finite artificial box; keep a safe, finite answer
        zu, t = [0.0] * n, math.inf
    t0 = max([*zero_bad, t if math.isfinite(t) else 0.0, 0.0])
    relaxed = [betas[i] + (t0 * (1.0 + 1e-9) + 1e-12 if i in relax else 0.0) for i in range(m_rows)]
    relaxed += hard_b
    res = _enumerate(rows, relaxed, zref, tol_rel=1e-7)
    if res is not None:
        z, S = res
        z = list(z)
        active = tuple(idx[i] for i in S)
    else:
        z = list(zu) + ([0.0] if has_slack else [])
        if has_slack:  # smallest delta satisfying every slack row
            need = [(_dot(rows[i][:n], zu) - betas[i]) / -rows[i][n] for i in range(m_rows) if rows[i][n] < 0]
            z[n] = max([*need, 0.0])
        active = ()
    if box is not None:  # the box is hard: remove any tolerance-level excursion
        for j in range(n):
            z[j] = min(max(z[j], -box[j]), box[j])
    x = tuple(z[:n]) + ((z[n] / sw,) if has_slack else ())
    viol = max([_dot(r, z) - bb for r, bb in zip(rows, betas, strict=False)] + zero_bad + [0.0])
    return QPSolution(tuple(float(v) for v in x), False, active, float(viol))


def max_row_violation(A, b, x, u_max=None) -> float:
    """Largest violation max_i (a_i . x - b_i) / |a_i| (and of the box), in x units; <= 0 if feasible."""
    worst = -math.inf
    for row, bi in zip(A, b, strict=False):
        nr = math.hypot(*row)
        v = _dot(row, x) - bi
        worst = max(worst, v / nr if nr > 0 else (v if v > 0 else -math.inf))
    if u_max is not None:
        for xi, ui in zip(x, u_max, strict=False):
            worst = max(worst, abs(xi) - ui)
    return worst if worst > -math.inf else 0.0


__all__ = ["FEAS_TOL", "QPSolution", "max_row_violation", "project_halfspace", "solve_qp"]
