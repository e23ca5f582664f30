"""Compiled per-tick math of :class:`~.general.GeneralSampledFilter` (numba through :mod:`.._jit`).

Model independent: arrays in (the tick terms D0 (n, n), Ds (p, n, n), b0 (n,), bs (p, n), the faces'
normals, the scale sub-boxes), arrays out. These are the only implementations of the formulas: the
numpy-facing helpers of :mod:`.bernstein`, :mod:`.margins` and :mod:`.qpn` and the filter call them
(``SAFE_ENERGY_GYM_JIT=0`` runs the same functions as plain Python).

- :func:`lambda_min` (cyclic Jacobi, any n) and :func:`vertex_mu0`: lambda_min(D(x0, s)) at the scale
  vertices (the margins' (M2) denominators);
- :func:`estimated_margins`: the estimated per-sub-box acceleration bound abar_B and g_B (margins.py);
- :func:`face_data`: per face c, c0, A* (braking.max_face_acceleration, (S1)-(S3)) and h_s;
- :func:`estimated_thresholds`: thr_B of the estimated margins and the "cannot bind" test;
- :func:`face_coefficients_packed`: the Bernstein coefficients (B2) of adj(D) c, c^T adj(D) b and det D
  (adjugate and determinant per grid point; the tensor Bernstein transform);
- :func:`rows`: the rows G u <= h of (B2); :func:`project`: the exact dual active-set projection
  (Goldfarb-Idnani with the identity Hessian, :mod:`.qpn`); :func:`project_rows`: both and the box;
- :func:`violation`: the rigorous bound of the worst-case violation (bernstein.max_value) of faces;
- :func:`energies`, :func:`identify_box`: the energy balance of the identification (notes, section 4).
"""

from __future__ import annotations

import math

import numpy as np

from .._jit import njit
from ..braking import max_face_acceleration

ROW_SLACK = 1e-9
POS, VEL = 0, 1


# ---------------------------------------------------------------------------------------- linear algebra
@njit(inline="always")
def lambda_min(A) -> float:
    """Smallest eigenvalue of the symmetric matrix A (n, n) by cyclic Jacobi rotations (to rounding)."""
    n = A.shape[0]
    a = A.copy()
    for _sweep in range(50):
        off = 0.0
        for i in range(n):
            for j in range(i + 1, n):
                off += a[i, j] * a[i, j]
        if off == 0.0:
            break
        scale = 0.0
        for i in range(n):
            scale += a[i, i] * a[i, i]
        if off <= 1e-36 * scale:
            break
        for p in range(n):
            for q in range(p + 1, n):
                apq = a[p, q]
                if apq == 0.0:
                    continue
                theta = (a[q, q] - a[p, p]) / (2.0 * apq)
                t = (1.0 if theta >= 0.0 else -1.0) / (abs(theta) + math.sqrt(theta * theta + 1.0))
                c = 1.0 / math.sqrt(t * t + 1.0)
                s = t * c
                for k in range(n):  # columns p, q
                    akp, akq = a[k, p], a[k, q]
                    a[k, p] = c * akp - s * akq
                    a[k, q] = s * akp + c * akq
                for k in range(n):  # rows p, q
                    apk, aqk = a[p, k], a[q, k]
                    a[p, k] = c * apk - s * aqk
                    a[q, k] = s * apk + c * aqk
                a[p, q] = 0.0
                a[q, p] = 0.0
    m = a[0, 0]
    for i in range(1, n):
        if a[i, i] < m:
            m = a[i, i]
    return m


@njit(inline="always")
def _inertia_at(D0, Ds, s, out) -> None:
    """out = D0 + sum_i s_i Ds_i (n, n)."""
    n = D0.shape[0]
    for i in range(n):
        for j in range(n):
            v = 0.0
            for k in range(Ds.shape[0]):
                v += s[k] * Ds[k, i, j]
            out[i, j] = D0[i, j] + v


@njit(inline="always")
def adjugate_det(D, C, out) -> float:
    """out = adj(D) C (C (n, E), out (n, E)); returns det D. Explicit cofactors for n <= 3, else
    det D x D^-1 C by an LU factorisation with partial pivoting."""
    n = D.shape[0]
    E = C.shape[1]
    if n == 1:
        for e in range(E):
            out[0, e] = C[0, e]
        return D[0, 0]
    if n <= 3:
        adj = np.empty((n, n))
        det = adjugate(D, adj)
        for e in range(E):
            for i in range(n):
                v = 0.0
                for j in range(n):
                    v += adj[i, j] * C[j, e]
                out[i, e] = v
        return det
    return _lu_adjugate_det(D, C, out)


@njit
def _lu_adjugate_det(D, C, out) -> float:
    """out = det D x D^-1 C by an LU factorisation with partial pivoting; returns det D (any n)."""
    n = D.shape[0]
    E = C.shape[1]
    lu = D.copy()
    perm = np.arange(n)
    det = 1.0
    for k in range(n):
        piv = k
        big = abs(lu[k, k])
        for i in range(k + 1, n):
            if abs(lu[i, k]) > big:
                big = abs(lu[i, k])
                piv = i
        if piv != k:
            for j in range(n):
                tmp = lu[k, j]
                lu[k, j] = lu[piv, j]
                lu[piv, j] = tmp
            tp = perm[k]
            perm[k] = perm[piv]
            perm[piv] = tp
            det = -det
        det *= lu[k, k]
        if lu[k, k] == 0.0:
            continue
        for i in range(k + 1, n):
            f = lu[i, k] / lu[k, k]
            lu[i, k] = f
            for j in range(k + 1, n):
                lu[i, j] -= f * lu[k, j]
    y = np.empty(n)
    for e in range(E):
        for i in range(n):
            v = C[perm[i], e]
            for j in range(i):
                v -= lu[i, j] * y[j]
            y[i] = v
        for i in range(n - 1, -1, -1):
            v = y[i]
            for j in range(i + 1, n):
                v -= lu[i, j] * out[j, e]
            out[i, e] = v / lu[i, i]
        for i in range(n):
            out[i, e] *= det
    return det


@njit(inline="always")
def adjugate(D, out) -> float:
    """out = adj(D) (n, n); returns det D (explicit cofactors for n <= 3, else by LU)."""
    n = D.shape[0]
    if n == 2:
        out[0, 0] = D[1, 1]
        out[0, 1] = -D[0, 1]
        out[1, 0] = -D[1, 0]
        out[1, 1] = D[0, 0]
        return D[0, 0] * D[1, 1] - D[0, 1] * D[1, 0]
    if n == 3:
        a00, a01, a02 = D[0, 0], D[0, 1], D[0, 2]
        a10, a11, a12 = D[1, 0], D[1, 1], D[1, 2]
        a20, a21, a22 = D[2, 0], D[2, 1], D[2, 2]
        c00 = a11 * a22 - a12 * a21
        c01 = a12 * a20 - a10 * a22
        c02 = a10 * a21 - a11 * a20
        out[0, 0] = c00
        out[0, 1] = a02 * a21 - a01 * a22
        out[0, 2] = a01 * a12 - a02 * a11
        out[1, 0] = c01
        out[1, 1] = a00 * a22 - a02 * a20
        out[1, 2] = a02 * a10 - a00 * a12
        out[2, 0] = c02
        out[2, 1] = a01 * a20 - a00 * a21
        out[2, 2] = a00 * a11 - a01 * a10
        return a00 * c00 + a01 * c01 + a02 * c02
    return _lu_adjugate_det(D, np.eye(n), out)


@njit
def solve_small(D, c) -> np.ndarray:
    """D^-1 c (n,) through the adjugate: adj(D) c / det D."""
    n = D.shape[0]
    C = np.empty((n, 1))
    for i in range(n):
        C[i, 0] = c[i]
    out = np.empty((n, 1))
    det = adjugate_det(D, C, out)
    res = np.empty(n)
    for i in range(n):
        res[i] = out[i, 0] / det
    return res


@njit(inline="always")
def _frob(x) -> float:
    """Frobenius (2-) norm of any array."""
    sq = 0.0
    for v in x.ravel():
        sq += v * v
    return math.sqrt(sq)


@njit(inline="always")
def _all_true(ok) -> bool:
    for v in ok:
        if not v:
            return False
    return True


@njit(inline="always")
def _vertex_dots(verts, k: int, v: int, x, y):
    """(s_v . x, s_v . y) at vertex v of sub-box k (verts (K, V, p))."""
    sx = 0.0
    sy = 0.0
    for i in range(verts.shape[2]):
        sx += verts[k, v, i] * x[i]
        sy += verts[k, v, i] * y[i]
    return sx, sy


# ---------------------------------------------------------------------------------------- margins
@njit
def vertex_mu0(D0, Ds, vertices, vertex_index) -> np.ndarray:
    """lambda_min(D(x0, s)) at every sub-box's vertices (K, 2^p), widened by a relative 1e-9
    (``vertices`` ((k+1)^p, p), ``vertex_index`` (K, 2^p))."""
    n = D0.shape[0]
    Nv = vertices.shape[0]
    lam = np.empty(Nv)
    D = np.empty((n, n))
    for v in range(Nv):
        _inertia_at(D0, Ds, vertices[v], D)
        x = lambda_min(D)
        lam[v] = x - 1e-9 * abs(x) - 1e-300
    K, V = vertex_index.shape
    out = np.empty((K, V))
    for k in range(K):
        for v in range(V):
            out[k, v] = lam[vertex_index[k, v]]
    return out


@njit
def box_vertices(lo, hi) -> np.ndarray:
    """Vertices lo + corner (hi - lo) of every sub-box (K, 2^p, p), corners in C order (the first scale
    slowest)."""
    K, p = lo.shape
    V = 1 << p
    out = np.empty((K, V, p))
    for k in range(K):
        for v in range(V):
            for i in range(p):
                bit = (v >> (p - 1 - i)) & 1
                out[k, v, i] = lo[k, i] + float(bit) * (hi[k, i] - lo[k, i])
    return out


@njit
def estimated_margins(b0, bs, lo, hi, mu0, u_norm: float, growth: float):
    """(ok (K,), abar (K,), gbias (K,)) of :func:`.margins.tick_margins_estimated`: abar_B = growth x max over
    B's vertices of (|u_max| + |b(x0, s_v)|) / lambda_min(D(x0, s_v)), g_B = max |b(x0, s_v)| / lambda_min."""
    K = lo.shape[0]
    n = b0.shape[0]
    p = bs.shape[0]
    verts = box_vertices(lo, hi)
    V = verts.shape[1]
    ok = np.empty(K, dtype=np.bool_)
    abar = np.empty(K)
    gbias = np.empty(K)
    for k in range(K):
        good = True
        for v in range(V):
            if not mu0[k, v] > 0.0:
                good = False
        ok[k] = good
        if not good:
            abar[k] = math.inf
            gbias[k] = math.inf
            continue
        am = -math.inf
        gm = -math.inf
        for v in range(V):
            sq = 0.0
            for i in range(n):
                bi = 0.0
                for j in range(p):
                    bi += verts[k, v, j] * bs[j, i]
                bi = b0[i] + bi
                sq += bi * bi
            bn = math.sqrt(sq)
            inv = 1.0 / mu0[k, v]
            am = max(am, (u_norm + bn) * inv)
            gm = max(gm, bn * inv)
        abar[k] = growth * am
        gbias[k] = gm
    return ok, abar, gbias


# ---------------------------------------------------------------------------------------- faces
@njit
def face_data(q, dq, p, J, jd, kinds, axes, joints, sigs, bounds, dt: float, a_b: float, eps_d: float,
              eps_v: float, lam: float, h_smooth: float, lam_v: float):
    """Per face f (kinds POS/VEL, task axis axes[f] >= 0 or joint joints[f], sign, bound): the normal
    C (F, n), c0 (F,), A* (F,) (the largest admissible worst-case L over the tick, (S3) or the velocity
    rate) and h_s (F,) ((S1); velocity faces v_max - eps_v - v)."""
    F = kinds.shape[0]
    n = q.shape[0]
    C = np.zeros((F, n))
    c0 = np.zeros(F)
    a_star = np.empty(F)
    h = np.empty(F)
    for f in range(F):
        sig = sigs[f]
        k = axes[f]
        if k >= 0:
            v = 0.0
            for i in range(n):
                C[f, i] = sig * J[k, i]
                v += J[k, i] * dq[i]
            v = sig * v
            c0[f] = sig * jd[k]
            pos = p[k]
        else:
            j = joints[f]
            C[f, j] = sig
            v = sig * dq[j]
            pos = q[j]
        if kinds[f] == POS:
            d = sig * (bounds[f] - pos)
            h[f] = d - eps_d - (v * v / (2.0 * a_b) if v > 0.0 else 0.0)
            a_star[f] = max_face_acceleration(d, v, dt, a_b, eps_d, lam, h_smooth)
        else:
            hv = bounds[f] - eps_v - v
            h[f] = hv
            a_star[f] = lam_v * hv / dt if hv > 0.0 else hv / dt
    return C, c0, a_star, h


@njit
def estimated_thresholds(C, c0, a_star, ok, abar, gbias, speed: float, dt: float, kd: float):
    """thr (F, K) of the estimated margins (GeneralSampledFilter._threshold) and ``active`` (F,): False
    where the face cannot bind (every sub-box ok and |c| abar_B + |c0| <= thr_B for every B)."""
    F = C.shape[0]
    K = abar.shape[0]
    thr = np.empty((F, K))
    active = np.empty(F, dtype=np.bool_)
    all_ok = _all_true(ok)
    for f in range(F):
        cn = _frob(C[f])
        ac0 = abs(c0[f])
        binds = not all_ok
        for b in range(K):
            dth = speed * dt + 0.5 * abar[b] * dt * dt
            if not ok[b] or not kd * dth < 0.9:
                thr[f, b] = -math.inf
            else:
                kap = min(kd * dth, 0.9)
                num = a_star[f] - kap * (ac0 + cn * gbias[b])
                thr[f, b] = num / (1.0 + kap) if num >= 0.0 else num / (1.0 - kap)
            if not (cn * abar[b] + ac0 <= thr[f, b]):
                binds = True
        active[f] = binds
    return thr, active


# ---------------------------------------------------------------------------------------- Bernstein form
@njit
def bernstein_transform(vals, M, K: int, p: int, absolute: bool) -> np.ndarray:
    """Values on the tensor grids (K * G, T) (grid index in C order, the first scale slowest) ->
    Bernstein coefficients (K * G, T): M (d + 1, d + 1) applied along every scale (|M| with ``absolute``)."""
    d1 = M.shape[0]
    G = d1 ** p
    T = vals.shape[1]
    Mx = np.abs(M) if absolute else M
    cur = vals.copy()
    nxt = np.empty_like(cur)
    for ax in range(p):
        stride = d1 ** (p - 1 - ax)
        for k in range(K):
            base = k * G
            for g in range(G):
                ia = (g // stride) % d1
                g0 = g - ia * stride
                row = base + g
                for t in range(T):
                    nxt[row, t] = 0.0
                for j in range(d1):
                    m = Mx[ia, j]
                    src = base + g0 + j * stride
                    for t in range(T):
                        nxt[row, t] += m * cur[src, t]
        tmp = cur
        cur = nxt
        nxt = tmp
    return cur


@njit
def face_coefficients_packed(nodes, M, D0, Ds, b0, bs, C, lo, hi):
    """Bernstein coefficients (B2) on the sub-boxes lo, hi (K, p) for the face normals C (n, E):
    BA (K*G, n, E) of adj(D) c_e, Ba (K*G, E) of c_e^T adj(D) b, Bd (K*G,) of det D, and the smallest
    det D on the grid (nodes (G, p) in [0, 1]^p, M the Bernstein matrix of :mod:`.bernstein`).

    The transform is linear and c_e does not depend on s, so it is applied once to the n^2 + n + 1
    polynomials adj(D), adj(D)^T b and det D (whatever the number of faces), then BA_r = B[adj(D)]_r C and
    Ba_r = C^T B[adj(D)^T b]_r."""
    K, p = lo.shape
    n, E = C.shape
    G = nodes.shape[0]
    R = K * G
    nn = n * n
    T = nn + n + 1
    vals = np.empty((R, T))
    s = np.empty(p)
    D = np.empty((n, n))
    A = np.empty((n, n))
    b = np.empty(n)
    det_min = math.inf
    for k in range(K):
        for g in range(G):
            for i in range(p):
                s[i] = lo[k, i] + nodes[g, i] * (hi[k, i] - lo[k, i])
            _inertia_at(D0, Ds, s, D)
            for i in range(n):
                v = 0.0
                for j in range(p):
                    v += s[j] * bs[j, i]
                b[i] = b0[i] + v
            det = adjugate(D, A)
            det_min = min(det_min, det)
            r = k * G + g
            for i in range(n):
                for j in range(n):
                    vals[r, i * n + j] = A[i, j]
            for j in range(n):
                v = 0.0
                for i in range(n):
                    v += A[i, j] * b[i]
                vals[r, nn + j] = v
            vals[r, T - 1] = det
    W = bernstein_transform(vals, M, K, p, False)
    BA = np.empty((R, n, E))
    Ba = np.empty((R, E))
    Bd = np.empty(R)
    for r in range(R):
        for i in range(n):
            for e in range(E):
                v = 0.0
                for j in range(n):
                    v += W[r, i * n + j] * C[j, e]
                BA[r, i, e] = v
        for e in range(E):
            v = 0.0
            for j in range(n):
                v += C[j, e] * W[r, nn + j]
            Ba[r, e] = v
        Bd[r] = W[r, T - 1]
    return BA, Ba, Bd, det_min


@njit
def rows(BA, Ba, Bd, sub, pos, sg, c0, thr, U):
    """Rows G u <= h (normalised) of (B2) for the entries e (column position pos[e] in BA, sign sg[e], c0[e],
    thresholds thr (E, K) per sub-box): sg (L(u, s) - c0) + sg c0 <= thr, i.e. sg BA_r u <= sg Ba_r +
    (thr - sg c0) Bd_r, tightened by ROW_SLACK of its magnitude and 1e-300; rows true for every torque of
    the box U (n,) are dropped; a zero row (0 <= negative: the set is empty) becomes 0 u <= -1."""
    R, n, _ = BA.shape
    Ecount = pos.shape[0]
    G = np.empty((Ecount * R + 1, n))
    h = np.empty(Ecount * R + 1)
    m = 0
    empty = False
    a = np.empty(n)
    for e in range(Ecount):
        col = pos[e]
        s = sg[e]
        for r in range(R):
            reach = 0.0
            for i in range(n):
                a[i] = s * BA[r, i, col]
                reach += abs(a[i]) * U[i]
            t = thr[e, sub[r]] - s * c0[e]
            Bc = Ba[r, col]
            rhs = s * Bc + t * Bd[r]
            rhs = rhs - ROW_SLACK * (reach + abs(Bc) + abs(t) * abs(Bd[r])) - 1e-300
            if rhs != rhs:
                rhs = -math.inf
            if not reach > rhs:
                continue
            sq = 0.0
            for i in range(n):
                sq += a[i] * a[i]
            nrm = math.sqrt(sq)
            if not nrm > 0.0:
                empty = True
                continue
            for i in range(n):
                G[m, i] = a[i] / nrm
            h[m] = rhs / nrm - 2e-9
            m += 1
    if empty:
        for i in range(n):
            G[m, i] = 0.0
        h[m] = -1.0
        m += 1
    return G[:m], h[:m]


@njit
def _lstsq_columns(G, act, k: int, a, r, z) -> None:
    """Least squares r = argmin |N r - a| for N = G[act[:k]].T (n, k) by Householder QR; z = a - N r."""
    n = a.shape[0]
    Q = np.empty((n, k))
    for j in range(k):
        for i in range(n):
            Q[i, j] = G[act[j], i]
    y = a.copy()
    vs = np.zeros((n, k))
    diag = np.empty(k)
    for j in range(k):
        sq = 0.0
        for i in range(j, n):
            sq += Q[i, j] * Q[i, j]
        nrm = math.sqrt(sq)
        alpha = -nrm if Q[j, j] >= 0.0 else nrm
        vn = 0.0
        for i in range(j, n):
            vs[i, j] = Q[i, j]
        vs[j, j] -= alpha
        for i in range(j, n):
            vn += vs[i, j] * vs[i, j]
        diag[j] = alpha
        if vn > 0.0:
            for jj in range(j, k):  # reflect the remaining columns
                dot = 0.0
                for i in range(j, n):
                    dot += vs[i, j] * Q[i, jj]
                f = 2.0 * dot / vn
                for i in range(j, n):
                    Q[i, jj] -= f * vs[i, j]
            dot = 0.0
            for i in range(j, n):
                dot += vs[i, j] * y[i]
            f = 2.0 * dot / vn
            for i in range(j, n):
                y[i] -= f * vs[i, j]
        Q[j, j] = alpha
    rmax = 0.0
    for j in range(k):
        rmax = max(rmax, abs(Q[j, j]))
    for j in range(k - 1, -1, -1):  # back substitution; a (numerically) dependent column gets r_j = 0
        v = y[j]
        for jj in range(j + 1, k):
            v -= Q[j, jj] * r[jj]
        r[j] = v / Q[j, j] if abs(Q[j, j]) > 1e-13 * rmax else 0.0
    for i in range(n):
        v = a[i]
        for j in range(k):
            v -= G[act[j], i] * r[j]
        z[i] = v


@njit
def project(u_ref, G, h, tol: float, max_iter: int):
    """(u, feasible): min 1/2 |u - u_ref|^2 s.t. G u <= h by the dual active-set method (:mod:`.qpn`):
    add the most violated row, primal/dual steps dropping rows whose multiplier turns negative; the last
    iterate and False on an empty set or at the iteration limit."""
    m, n = G.shape
    x = u_ref.copy()
    scale = np.empty(m)
    for i in range(m):
        sq = 0.0
        for j in range(n):
            sq += G[i, j] * G[i, j]
        scale[i] = max(math.sqrt(sq), 1e-300)
    act = np.empty(n + 1, dtype=np.int64)
    lam = np.empty(n + 1)
    k = 0
    r = np.empty(n + 1)
    z = np.empty(n)
    for _ in range(max_iter):
        p = 0
        best = -math.inf
        for i in range(m):  # the first maximum (np.argmax; a NaN wins)
            v = 0.0
            for j in range(n):
                v += G[i, j] * x[j]
            v = (v - h[i]) / scale[i]
            if i == 0 or (v > best and best == best) or (v != v and best == best):
                best = v
                p = i
        if best <= tol:
            return x, True
        a_p = G[p].copy()
        aa = 0.0
        for j in range(n):
            aa += a_p[j] * a_p[j]
        lam_p = 0.0
        while True:
            if k > 0:
                _lstsq_columns(G, act, k, a_p, r, z)
            else:
                for j in range(n):
                    z[j] = a_p[j]
            zz = 0.0
            for j in range(n):
                zz += z[j] * z[j]
            t1 = math.inf
            kk = -1
            for j in range(k):
                if r[j] > 1e-14 and lam[j] / r[j] < t1:
                    t1 = lam[j] / r[j]
                    kk = j
            s_p = 0.0
            for j in range(n):
                s_p += a_p[j] * x[j]
            s_p -= h[p]
            t2 = s_p / zz if zz > 1e-18 * aa else math.inf
            t = min(t1, t2)
            if not math.isfinite(t):
                return x, False
            if math.isfinite(t2):
                for j in range(n):
                    x[j] -= t * z[j]
            for j in range(k):
                lam[j] -= t * r[j]
            lam_p += t
            if t2 <= t1:
                if k == n:  # pragma: no cover (an (n+1)-th active row: degenerate, rounding only)
                    return x, False
                act[k] = p
                lam[k] = lam_p
                k += 1
                break
            for j in range(kk, k - 1):
                act[j] = act[j + 1]
                lam[j] = lam[j + 1]
            k -= 1
    return x, False


@njit
def project_rows(u_ref, BA, Ba, Bd, sub, pos, sg, c0, thr, U):
    """GeneralSampledFilter._project: (status, u) with status 1 feasible, 0 infeasible with a finite
    last iterate u, -1 no torque (non-finite thresholds or rows, or a non-finite iterate). The rows of
    :func:`rows` and the box |u_i| <= U_i, projected with tolerance 5e-10; a feasible u is clipped to the
    box and kept feasible only if every row holds within 1.5e-9 (inside the rows' 2e-9 back-off)."""
    n = U.shape[0]
    for e in range(thr.shape[0]):
        for b in range(thr.shape[1]):
            if not math.isfinite(thr[e, b]):
                return -1, u_ref.copy()
    G, h = rows(BA, Ba, Bd, sub, pos, sg, c0, thr, U)
    m = G.shape[0]
    for i in range(m):
        if not math.isfinite(h[i]):
            return -1, u_ref.copy()
    Gb = np.zeros((m + 2 * n, n))
    hb = np.empty(m + 2 * n)
    Gb[:m] = G
    hb[:m] = h
    for i in range(n):
        Gb[m + i, i] = 1.0
        Gb[m + n + i, i] = -1.0
        hb[m + i] = U[i]
        hb[m + n + i] = U[i]
    u, feasible = project(u_ref, Gb, hb, 5e-10, 200)
    finite = True
    for i in range(n):
        if not math.isfinite(u[i]):
            finite = False
    if feasible and finite:
        for i in range(n):
            u[i] = min(max(u[i], -U[i]), U[i])
        for j in range(m):
            v = 0.0
            for i in range(n):
                v += G[j, i] * u[i]
            if not v <= h[j] + 1.5e-9:
                feasible = False
                break
    else:
        feasible = False
    if not finite:
        return -1, u
    return (1 if feasible else 0), u


@njit
def violation(BA, Ba, Bd, sub, pos, sg, c0, thr, u) -> float:
    """Rigorous upper bound of max over the entries e and sub-boxes of sg_e L_e(u, s) - thr_e (bernstein
    .max_value per entry: max_r (sg BA_r u - sg Ba_r) / Bd_r + sg c0 - thr_r, plus ROW_SLACK (max |.| + 1));
    inf if some Bd_r <= 0; -inf without entries."""
    return violation_above(BA, Ba, Bd, sub, pos, sg, c0, thr, u, math.inf)


@njit
def violation_above(BA, Ba, Bd, sub, pos, sg, c0, thr, u, stop: float) -> float:
    """:func:`violation`, or as soon as it is known to be >= ``stop`` a value >= ``stop`` (a lower bound of
    it: the running maxima only grow), for ranking candidates without finishing the losers."""
    R, n, _ = BA.shape
    for r in range(R):
        if not Bd[r] > 0.0:
            return math.inf
    worst = -math.inf
    for e in range(pos.shape[0]):
        col = pos[e]
        s = sg[e]
        mx = -math.inf
        amx = 0.0
        for r in range(R):
            num = 0.0
            for i in range(n):
                num += s * BA[r, i, col] * u[i]
            num -= s * Ba[r, col]
            val = num / Bd[r] + s * c0[e] - thr[e, sub[r]]
            if val > mx or val != val:
                mx = val
            if abs(val) > amx or val != val:
                amx = abs(val)
            if mx + ROW_SLACK * (amx + 1.0) >= stop:
                return mx + ROW_SLACK * (amx + 1.0)
        worst = max(worst, mx + ROW_SLACK * (amx + 1.0))
    return worst


# ---------------------------------------------------------------------------------------- identification
@njit
def energies(dq, D0, Ds, V0: float, Vs):
    """(T0 + V0, [T_i + V_i] (p,)): kinetic plus potential energy per unit scale (J) at (q, dq)."""
    n = dq.shape[0]
    p = Ds.shape[0]
    e0 = 0.0
    for i in range(n):
        for j in range(n):
            e0 += dq[i] * D0[i, j] * dq[j]
    a = np.empty(p)
    for k in range(p):
        t = 0.0
        for i in range(n):
            for j in range(n):
                t += dq[i] * Ds[k, i, j] * dq[j]
        a[k] = 0.5 * t + Vs[k]
    return 0.5 * e0 + V0, a


@njit
def identify_box(a, w: float, de: float, s_lo, s_hi, energy_tol: float):
    """The energy-balance slab |a^T s - r| <= err (r = w - de, err = energy_tol (|w| + |a| s_hi + |de|) +
    1e-9 J) intersected with the box [s_lo, s_hi] by interval propagation (GeneralSampledFilter._identify).
    Returns (status, lo, hi): 0 too little information, 1 empty intersection, 2 no narrowing beyond 1e-3,
    3 narrowed to [lo, hi]."""
    p = a.shape[0]
    r = w - de
    sa = 0.0
    info = 0.0
    for i in range(p):
        sa += abs(a[i]) * s_hi[i]
        info += abs(a[i]) * (s_hi[i] - s_lo[i])
    err = energy_tol * (abs(w) + sa + abs(de)) + 1e-9
    lo = s_lo.copy()
    hi = s_hi.copy()
    if info < 4.0 * err:
        return 0, lo, hi
    for i in range(p):
        if abs(a[i]) * (hi[i] - lo[i]) < 1e-3 * err:
            continue
        rest_lo = 0.0
        rest_hi = 0.0
        for j in range(p):
            if j != i:
                x, y = a[j] * lo[j], a[j] * hi[j]
                rest_lo += min(x, y)
                rest_hi += max(x, y)
        x1 = (r - err - rest_hi) / a[i]
        x2 = (r + err - rest_lo) / a[i]
        lo[i] = max(lo[i], min(x1, x2))
        hi[i] = min(hi[i], max(x1, x2))
    for i in range(p):
        if lo[i] > hi[i]:
            return 1, lo, hi
    for i in range(p):
        if lo[i] > s_lo[i] * (1.0 + 1e-3) or hi[i] < s_hi[i] * (1.0 - 1e-3):
            return 3, lo, hi
    return 2, lo, hi


# ---------------------------------------------------------------------------------------- fallback
@njit
def _lex_less(a, b) -> bool:
    for i in range(a.shape[0]):
        if a[i] < b[i]:
            return True
        if a[i] > b[i]:
            return False
    return False


@njit
def brake_candidates(D0, Ds, S, c, U) -> np.ndarray:
    """Brake torques of a face c (n,) (GeneralSampledFilter._brakes): -U sign(D(s)^-1 c) at each scale
    vector of S (m, p) (each minimises c^T D(s)^-1 u over the torque box at that s), distinct, in
    lexicographic order (np.unique), then the largest torque of the box along -c (c != 0)."""
    n = D0.shape[0]
    m = S.shape[0]
    cand = np.empty((m + 1, n))
    D = np.empty((n, n))
    cnt = 0
    row = np.empty(n)
    for v in range(m):
        _inertia_at(D0, Ds, S[v], D)
        y = solve_small(D, c)
        for i in range(n):
            row[i] = -U[i] * (1.0 if y[i] > 0.0 else (-1.0 if y[i] < 0.0 else 0.0))
        at = cnt  # insertion point, skipping duplicates
        dup = False
        for r in range(cnt):
            same = True
            for i in range(n):
                if cand[r, i] != row[i]:
                    same = False
                    break
            if same:
                dup = True
                break
            if _lex_less(row, cand[r]):
                at = r
                break
        if dup:
            continue
        for r in range(cnt, at, -1):
            cand[r] = cand[r - 1]
        cand[at] = row
        cnt += 1
    step = math.inf
    for i in range(n):
        if abs(c[i]) > 0.0:
            step = min(step, U[i] / abs(c[i]))
    if step < math.inf:
        for i in range(n):
            cand[cnt, i] = -c[i] * step
        cnt += 1
    return cand[:cnt].copy()


@njit
def fallback_torque(u_clip, u_last, D0, Ds, S, Cf, U, BA, Ba, Bd, sub, pos, sg, c0, thr) -> np.ndarray:
    """GeneralSampledFilter._fallback: among the agent torque clipped, zero, the last iterate clipped and
    each entry face's brakes (:func:`brake_candidates`, faces Cf (E, n)), the first with the smallest
    :func:`violation` of the entries."""
    n = U.shape[0]
    best = u_clip.copy()
    best_v = math.inf
    zero = np.zeros(n)
    last = np.empty(n)
    for i in range(n):
        last[i] = min(max(u_last[i], -U[i]), U[i])
    for u in (u_clip, zero, last):
        v = violation_above(BA, Ba, Bd, sub, pos, sg, c0, thr, u, best_v)
        if v < best_v:
            best_v = v
            best = u.copy()
    for e in range(Cf.shape[0]):
        br = brake_candidates(D0, Ds, S, Cf[e], U)
        for r in range(br.shape[0]):
            v = violation_above(BA, Ba, Bd, sub, pos, sg, c0, thr, br[r], best_v)
            if v < best_v:
                best_v = v
                best = br[r].copy()
    return best


# ---------------------------------------------------------------------------------------- one tick
FREE, OK, INFEASIBLE = 0, 1, 2


@njit
def estimated_solve(ur, speed: float, D0, Ds, b0, bs, C, c0, a_star, lo, hi, vertices, vertex_index, nodes, M,
                    sub, U, u_norm: float, dt: float, kd: float):
    """GeneralSampledFilter._solve with ``margins="estimated"`` on one partition of the scale box, in one
    call: :func:`vertex_mu0`, :func:`estimated_margins`, :func:`estimated_thresholds`, the coefficients of
    the faces that may bind (:func:`face_coefficients_packed`) and :func:`project_rows`.

    Returns (status FREE / OK / INFEASIBLE, u (n,), u_valid, margin_failure (0 / 1), BA, Ba, Bd, det_min,
    cols (E,) (the faces that may bind), thr (E, K))."""
    mu0 = vertex_mu0(D0, Ds, vertices, vertex_index)
    ok, abar, gbias = estimated_margins(b0, bs, lo, hi, mu0, u_norm, 1.25)
    thr_all, act = estimated_thresholds(C, c0, a_star, ok, abar, gbias, speed, dt, kd)
    all_ok = _all_true(ok)
    cols = np.flatnonzero(act)
    E = cols.shape[0]
    n = U.shape[0]
    K = lo.shape[0]
    thr = np.empty((E, K))
    c0e = np.empty(E)
    Cc = np.empty((n, E))
    for e in range(E):
        thr[e] = thr_all[cols[e]]
        c0e[e] = c0[cols[e]]
        for i in range(n):
            Cc[i, e] = C[cols[e], i]
    u = ur.copy()
    if E == 0 and all_ok:
        return FREE, u, False, 0, np.empty((0, n, 0)), np.empty((0, 0)), np.empty(0), math.inf, cols, thr
    BA, Ba, Bd, det_min = face_coefficients_packed(nodes, M, D0, Ds, b0, bs, Cc, lo, hi)
    if det_min <= 0.0:
        return INFEASIBLE, u, False, 1, BA, Ba, Bd, det_min, cols, thr
    valid = False
    if all_ok:
        status, u = project_rows(ur, BA, Ba, Bd, sub, np.arange(E), np.ones(E), c0e, thr, U)
        if status == 1:
            return OK, u, True, 0, BA, Ba, Bd, det_min, cols, thr
        valid = status >= 0
    return INFEASIBLE, u, valid, (0 if all_ok else 1), BA, Ba, Bd, det_min, cols, thr


# ---------------------------------------------------------------------------------------- rigorous margins
@njit
def radius(lo, hi, x0) -> np.ndarray:
    """Entrywise radius max(|hi - x0|, |x0 - lo|) of an enclosure [lo, hi] about x0 (any shape, flat out)."""
    a = lo.ravel()
    b = hi.ravel()
    x = x0.ravel()
    out = np.empty(x.shape[0])
    for i in range(x.shape[0]):
        out[i] = max(abs(b[i] - x[i]), abs(x[i] - a[i]))
    return out


@njit
def box_margin_level(mu0, verts, rD0, rD, bmag0: float, bmag, u_norm: float) -> np.ndarray:
    """(M2) on one rung of :func:`.margins.tick_margins`: abar_B = max over B's vertices of
    (|u_max| + |b|mag(s)) / (lambda_min(D(x0, s)) - dD(s)) (inf where that is not > 0 at some vertex), with
    dD(s) = |rD0|_F + sum_i s_i |rD_i|_F (rD (p, n, n)), |b|mag(s) = bmag0 + sum_i s_i bmag_i."""
    K, V, p = verts.shape
    dD0 = _frob(rD0)
    dDi = np.empty(p)
    for i in range(p):
        dDi[i] = _frob(rD[i])
    abar = np.empty(K)
    for k in range(K):
        lam_min = math.inf
        best = -math.inf
        for v in range(V):
            dd, bb = _vertex_dots(verts, k, v, dDi, bmag)
            lam = mu0[k, v] - dD0 - dd
            lam_min = min(lam_min, lam)
            num = u_norm + bmag0 + bb
            best = max(best, num / (lam if lam > 0.0 else 1.0))
        abar[k] = best if lam_min > 0.0 else math.inf
    return abar


@njit
def capped_setup(D0, Ds, sub_lo, sub_hi, verts):
    """Per sub-box B of :func:`.margins.capped_tick_margins`: S_B^-1 (K, n) (S_B = diag(D(x0, s_B))^(1/2) at
    B's geometric centre; ok False if some diagonal entry is not > 0) and lambda_min(S^-1 D(x0, s_v) S^-1) at
    B's vertices (K, V), widened by a relative 1e-9."""
    K, V, p = verts.shape
    n = D0.shape[0]
    Sinv = np.empty((K, n))
    lam0 = np.empty((K, V))
    D = np.empty((n, n))
    sc = np.empty(p)
    ok = True
    for k in range(K):
        for i in range(p):
            sc[i] = math.sqrt(sub_lo[k, i] * sub_hi[k, i])
        _inertia_at(D0, Ds, sc, D)
        for i in range(n):
            if not D[i, i] > 0.0:
                ok = False
            Sinv[k, i] = 1.0 / math.sqrt(D[i, i]) if D[i, i] > 0.0 else 0.0
    if not ok:
        return False, Sinv, lam0
    for k in range(K):
        for v in range(V):
            _inertia_at(D0, Ds, verts[k, v], D)
            for i in range(n):
                for j in range(n):
                    D[i, j] = Sinv[k, i] * D[i, j] * Sinv[k, j]
            x = lambda_min(D)
            lam0[k, v] = x - 1e-9 * abs(x) - 1e-300
    return True, Sinv, lam0


@njit
def capped_rung(verts, idx, rD0, rD, rb0, rb, Sinv, lam0, caps):
    """(M4') for the sub-boxes ``idx`` on one rung (radii rD0 (n, n), rD (p, n, n), rb0 (n,), rb (p, n) of
    D and b over the rung's reachable box): tau_B = max over B's vertices of |S^-1 (R_D(s_v) caps_B +
    r_b(s_v))|_2 / lam_v, lam_v = lambda0_v - |S^-1 R_D(s_v) S^-1|_F (inf if some lam_v <= 0)."""
    m = idx.shape[0]
    V, p = verts.shape[1], verts.shape[2]
    n = rD0.shape[0]
    tau = np.empty(m)
    RD = np.empty((n, n))
    w = np.empty(n)
    for t in range(m):
        k = idx[t]
        lam_min = math.inf
        best = -math.inf
        for v in range(V):
            for i in range(n):
                for j in range(n):
                    acc = 0.0
                    for q in range(p):
                        acc += verts[k, v, q] * rD[q, i, j]
                    RD[i, j] = rD0[i, j] + acc
            fro = 0.0
            for i in range(n):
                for j in range(n):
                    x = Sinv[k, i] * RD[i, j] * Sinv[k, j]
                    fro += x * x
            lam = lam0[k, v] - math.sqrt(fro)
            lam_min = min(lam_min, lam)
            sq = 0.0
            for i in range(n):
                acc = 0.0
                for q in range(p):
                    acc += verts[k, v, q] * rb[q, i]
                r = 0.0
                for j in range(n):
                    r += RD[i, j] * caps[k, j]
                w[i] = Sinv[k, i] * (r + (rb0[i] + acc))
                sq += w[i] * w[i]
            best = max(best, math.sqrt(sq) / (lam if lam > 0.0 else 1.0))
        tau[t] = best if lam_min > 0.0 else math.inf
    return tau


@njit
def rigorous_thresholds(C, c0, a_star, axes, ok, abar, t_b, t_D, dJ, djd, capped: bool, cap, tau, Sinv):
    """thr (F, K) = A* - e_B of the rigorous margins ((M3): whole torque box; (M5), ``capped``: the scaled
    |S^-1 c| tau term) and ``active`` (F,): False where the face cannot bind (every sub-box ok and
    |c| |qdd(x0)|bound + |c0| <= thr_B for every B, the bound being abar or the cap)."""
    F, n = C.shape
    K = ok.shape[0]
    thr = np.empty((F, K))
    active = np.empty(F, dtype=np.bool_)
    all_ok = _all_true(ok)
    for f in range(F):
        cn = _frob(C[f])
        k = axes[f]
        binds = not all_ok
        for b in range(K):
            if not ok[b]:
                e = math.inf
            else:
                dc = dJ[b, k] if k >= 0 else 0.0
                dc0 = djd[b, k] if k >= 0 else 0.0
                if capped:
                    ct = 0.0
                    for i in range(n):
                        x = Sinv[b, i] * abs(C[f, i])
                        ct += x * x
                    e = dc * abar[b] + math.sqrt(ct) * tau[b] + dc0
                else:
                    e = dc * abar[b] + cn * (t_b[b] + t_D[b] * abar[b]) + dc0
            thr[f, b] = a_star[f] - e
            s0 = abar[b] if not capped else (cap[b] if ok[b] else math.inf)
            if not (cn * s0 + abs(c0[f]) <= thr[f, b]):
                binds = True
        active[f] = binds
    return thr, active


@njit
def enclosure_radii(D0l, D0h, Dl, Dh, b0l, b0h, bl, bh, Jl, Jh, jdl, jdh, D0, Ds, b0, bs, J, jd):
    """Radii about the tick-start values of an enclosure (14 arrays lo / hi of D0 (n, n), Ds (p, n, n),
    b0 (n,), bs (p, n), J (k, n), jd (k,)) and their norms: (rD0, rD, rb0, rb, rjd, |rD0|_F, |rD_i|_F (p,),
    |rb0|, |rb_i| (p,), row norms of rJ (k,), |mag b0|, |mag b_i| (p,)) (mag: max(|lo|, |hi|))."""
    n = D0.shape[0]
    p = Ds.shape[0]
    k = J.shape[0]
    rD0 = radius(D0l, D0h, D0).reshape((n, n))
    rD = radius(Dl, Dh, Ds).reshape((p, n, n))
    rb0 = radius(b0l, b0h, b0)
    rb = radius(bl, bh, bs).reshape((p, n))
    rJ = radius(Jl, Jh, J).reshape((k, n))
    rjd = radius(jdl, jdh, jd)
    dDi = np.empty(p)
    dbi = np.empty(p)
    bmag = np.empty(p)
    for i in range(p):
        dDi[i] = _frob(rD[i])
        dbi[i] = _frob(rb[i])
        sq = 0.0
        for j in range(n):
            x = max(abs(bl[i, j]), abs(bh[i, j]))
            sq += x * x
        bmag[i] = math.sqrt(sq)
    dJ = np.empty(k)
    for i in range(k):
        dJ[i] = _frob(rJ[i])
    sq = 0.0
    for j in range(n):
        x = max(abs(b0l[j]), abs(b0h[j]))
        sq += x * x
    return rD0, rD, rb0, rb, rjd, _frob(rD0), dDi, _frob(rb0), dbi, dJ, math.sqrt(sq), bmag


@njit
def prepare_rung(sel, verts, mu0, dD0: float, dDi, db0: float, dbi, t_b, t_D):
    """(M3) constants of the sub-boxes ``sel`` on one rung: t_b = max_v (|db0| + s_v |db|) / lambda_v,
    t_D = max_v (|dD0| + s_v |dD|) / lambda_v, lambda_v = mu0_v - |dD0| - s_v |dD| (inf if <= 0)."""
    V = verts.shape[1]
    for t in range(sel.shape[0]):
        k = sel[t]
        mb = -math.inf
        mD = -math.inf
        for v in range(V):
            sd, sb = _vertex_dots(verts, k, v, dDi, dbi)
            lam = mu0[k, v] - dD0 - sd
            inv = 1.0 / lam if lam > 0.0 else math.inf
            mb = max(mb, (db0 + sb) * inv)
            mD = max(mD, (dD0 + sd) * inv)
        t_b[k] = mb
        t_D[k] = mD


@njit
def capped_update(idx, tau, cap2, smax, a: float, grow: float, base: float, ladder: float, dJ_r, jd_r, ok, abar,
                  tau_out, dJ, djd, todo, rung) -> None:
    """The fixed point's step of :func:`.margins.capped_tick_margins` for the sub-boxes ``idx`` on the rung
    with box acceleration ``a``: Qbar_B = |caps_B|_2 + tau_B max_j 1/S_j; fits (Qbar_B <= a): converged
    (ok, abar = Qbar_B, tau, the rung's J / J_dot qd radii), non-finite: given up, else moved to the rung
    max(next, the first with Qbar_B <= a) (all in place)."""
    lad = math.log(ladder)
    for t in range(idx.shape[0]):
        k = idx[t]
        qbar = cap2[k] + tau[t] * smax[k]
        if not math.isfinite(qbar):
            todo[k] = False
        elif qbar <= a:
            ok[k] = True
            abar[k] = qbar
            tau_out[k] = tau[t]
            dJ[k] = dJ_r
            djd[k] = jd_r
            todo[k] = False
        else:
            need = math.log(max(qbar, a) * grow / base) / lad
            rung[k] = int(max(rung[k] + 1.0, math.ceil(need - 1e-12)))
