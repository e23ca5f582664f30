"""OSQP projector for the same small QPs as :mod:`.qp` (``backend="osqp"``).

Set up once with a fixed dense sparsity pattern (m rows x k variables, plus identity rows for the torque
box), then per call ``update(q=..., u=..., Ax=...)`` + ``solve()`` (through the extension object behind
``osqp.OSQP`` when present, which skips the wrapper's per-call bookkeeping; else the public API), warm-started, at tight tolerances
(eps_abs = eps_rel = 1e-9, polishing on). Rows are normalised to unit norm before they are passed (the
CBF rows mix 1/h^2 and c h terms and would otherwise span many decades).

Every result is checked: status must be OSQP_SOLVED and the solution must satisfy the rows and the box
to 1e-6 relative (row-normalised violation / (1 + |b_i|/|a_i|): the paper's rows reach 1e13 N m within 1e-6 rad
of the boundary, where an absolute 1e-6 is below double precision); otherwise the closed form of :mod:`.qp` is used and the call reports
``fallback=True`` (the caller counts it, e.g. :attr:`FilterStats.fallbacks`).

OSQP 1.x prints "Polishing not needed ..." through Python's sys.stdout even with verbose=False; the
solve is wrapped in ``contextlib.redirect_stdout`` (measured cost ~0.1 us per call).
"""

from __future__ import annotations

import contextlib
import io
import math

import numpy as np

from ..errors import InvalidParameterError
from .qp import QPSolution, _solve

#: relative violation (see the module docstring) above which an OSQP answer is rejected
OSQP_CHECK_TOL = 1e-6


class OSQPProjector:
    """Warm-started OSQP solver for min ||u - u_ref||^2 (+ p delta^2) s.t. A x <= b, |u_i| <= u_max_i.

    n_u: number of torques n; n_rows: rows m of A (fixed); slack_penalty: p for a slack variable
    (appended as the last variable; k = n_u + 1) or None; u_max: (n_u,) box or None.
    Counters: ``solves``, ``fallbacks``.
    """

    def __init__(self, n_u: int, n_rows: int, *, slack_penalty: float | None = None, u_max=None,
                 eps: float = 1e-9, max_iter: int = 10000) -> None:
        import scipy.sparse as sp

        if n_u < 1 or n_rows < 1:
            raise InvalidParameterError(f"OSQPProjector: got n_u={n_u}, n_rows={n_rows}; expected both >= 1.")
        self.n_u, self.m = int(n_u), int(n_rows)
        self.k = self.n_u + (1 if slack_penalty is not None else 0)
        self.sw = math.sqrt(slack_penalty) if slack_penalty is not None else 1.0
        self.u_max = None if u_max is None else [float(v) for v in u_max]
        self.n_box = self.n_u if self.u_max is not None else 0
        w = np.ones(self.k)
        if slack_penalty is not None:
            w[-1] = float(slack_penalty)
        self._w2 = 2.0 * w
        P = sp.diags(self._w2, format="csc")
        # dense block (m x k) + identity box rows for u: column-major data layout
        rows_idx, col_ptr = [], [0]
        for j in range(self.k):
            rows_idx.extend(range(self.m))
            if j < self.n_box:
                rows_idx.append(self.m + j)
            col_ptr.append(len(rows_idx))
        data = np.ones(len(rows_idx))
        A = sp.csc_matrix((data, np.array(rows_idx), np.array(col_ptr)), shape=(self.m + self.n_box, self.k))
        self._nnz = len(rows_idx)
        self._box_pos = [col_ptr[j + 1] - 1 for j in range(self.n_box)]
        lo = np.full(self.m + self.n_box, -np.inf)
        hi = np.full(self.m + self.n_box, 1.0)
        if self.n_box:
            lo[self.m:] = -np.array(self.u_max)
            hi[self.m:] = np.array(self.u_max)
        self._hi = hi
        self._ax = np.ones(self._nnz)
        self._q = np.zeros(self.k)
        self._setup_args = (P, A, lo, hi.copy(), dict(
            verbose=False, eps_abs=eps, eps_rel=eps, eps_prim_inf=1e-10, eps_dual_inf=1e-10, polishing=True,
            polish_refine_iter=10, warm_starting=True, max_iter=max_iter, check_termination=5))
        self._sink = io.StringIO()
        self._setup()
        self.solves = 0
        self.fallbacks = 0
        self.last_status = ""

    def _setup(self) -> None:
        import osqp

        P, A, lo, hi, kw = self._setup_args
        self.solver = osqp.OSQP()
        with contextlib.redirect_stdout(io.StringIO()):
            self.solver.setup(P, np.zeros(self.k), A, lo, hi, **kw)
        core = getattr(self.solver, "_solver", None)
        self._core = core if all(hasattr(core, a) for a in ("update_data_vec", "update_data_mat", "solve")) else None

    def __getstate__(self) -> dict:
        """Pickle / deepcopy without the OSQP extension objects (they cannot be pickled): the copy sets
        its solver up afresh, as after :meth:`reset_warm_start`."""
        state = self.__dict__.copy()
        for key in ("solver", "_core", "_sink"):
            state.pop(key, None)
        return state

    def __setstate__(self, state: dict) -> None:
        self.__dict__.update(state)
        self._sink = io.StringIO()
        self._setup()

    def reset_warm_start(self) -> None:
        """Set the solver up afresh (no warm start, initial rho): the next solves are bit-for-bit those of a
        new projector, so an episode after ``reset(seed=s)`` does not depend on the previous one."""
        self._setup()

    def solve(self, A, b, u_ref) -> tuple[QPSolution, bool]:
        """Solve for rows A (m, k), b (m,), reference u_ref (n_u,). Returns (solution, fallback)."""
        m, k, n = self.m, self.k, self.n_u
        rows = [[float(v) for v in r] for r in A]
        bb = [float(v) for v in b]
        ur = [float(v) for v in u_ref]
        ax = self._ax
        hi = self._hi
        norms = []
        for i in range(m):
            r = rows[i]
            zr = r[:n] + ([r[n] / self.sw] if k > n else [])
            nr = math.sqrt(sum(v * v for v in zr))
            norms.append(nr)
            s = 1.0 / nr if nr > 0.0 else 1.0
            hi[i] = bb[i] * s
        # column-major fill of the dense block
        pos = 0
        for j in range(k):
            for i in range(m):
                nr = norms[i]
                ax[pos] = rows[i][j] / nr if nr > 0.0 else 0.0
                pos += 1
            if j < self.n_box:
                ax[pos] = 1.0
                pos += 1
        q = self._q
        for j in range(n):
            q[j] = -self._w2[j] * ur[j]
        if k > n:
            q[n] = 0.0
        self.solves += 1
        # OSQP's C code rejects non-finite data with a message on the process's stdout (which no Python
        # redirect catches): validate first, and use the closed form (counted as a fallback) instead.
        if not (_finite(q) and _finite(ax) and _finite(hi[:m])):
            self.fallbacks += 1
            self.last_status = "invalid data (non-finite)"
            return _solve(rows, bb, ur, self.u_max, self.sw), True
        self._sink.seek(0)
        self._sink.truncate()
        core = self._core
        if core is not None:  # the extension object behind osqp.OSQP: same calls, without the wrapper's
            core.update_data_vec(q=q, l=None, u=hi)  # per-call Python bookkeeping (about 2x faster)
            core.update_data_mat(P_x=None, P_i=None, A_x=ax, A_i=None)
            with contextlib.redirect_stdout(self._sink):
                core.solve()
            info = core.info
            x = core.solution.x
        else:
            self.solver.update(q=q, u=hi, Ax=ax)
            with contextlib.redirect_stdout(self._sink):
                res = self.solver.solve(raise_error=False)
            info, x = res.info, res.x
        self.last_status = info.status
        ok = int(info.status_val) == 1 and x is not None and bool(np.all(np.isfinite(x)))
        if ok:
            xl = [float(v) for v in x]
            worst = 0.0
            for i in range(m):
                r = rows[i]
                nr = norms[i]
                v = sum(r[j] * xl[j] for j in range(k)) - bb[i]
                if nr > 0.0:
                    v /= nr * (1.0 + abs(bb[i]) / nr)
                elif v <= 0.0:
                    v = 0.0
                worst = max(worst, v)
            if self.u_max is not None:
                for j in range(n):
                    worst = max(worst, (abs(xl[j]) - self.u_max[j]) / (1.0 + self.u_max[j]))
            ok = worst <= OSQP_CHECK_TOL
        if ok:
            return QPSolution(tuple(xl), True, (), worst), False
        self.fallbacks += 1
        return _solve(rows, bb, ur, self.u_max, self.sw), True


def _finite(arr) -> bool:
    """All entries finite and within OSQP's range (|x| < 1e30, its infinity)."""
    return bool(np.all(np.abs(arr) < 1e30))


__all__ = ["OSQP_CHECK_TOL", "OSQPProjector"]
