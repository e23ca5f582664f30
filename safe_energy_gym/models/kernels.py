"""Compiled per-tick terms of the bundled models: the protocol's methods (:mod:`.protocol`) as thin Python
wrappers over one set of njit functions per model (one copy of the math).

Each bundled model (``Pendulum``, ``TwoLinkArm``, ``PlanarChain``) defines its kernels in its own file and
exposes them as ``model.kernels`` (a :class:`ModelKernels`) with ``model.kernel_params`` (a 1-D float64
array of the model's constants, layout per model). Every kernel takes ``(P, ...)`` with ``P =
model.kernel_params`` and float64 state arrays q, dq (n,) (rad, rad/s); it can be called from Python or
from another njit function (:mod:`.compiled`). Outputs (float64, freshly allocated: the seven terms are views
of one new buffer; n joints, p scales, m task coordinates):

- ``tick_terms(P, q, dq) -> (D0 (n, n), Ds (p, n, n), b0 (n,), bs (p, n), p (m,), J (m, n), jd (m,))``:
  D0 + sum_i s_i Ds[i] = D(q, s) (kg m^2), b0 + sum_i s_i bs[i] = b(q, dq, s) (N m), the task point p
  (m or rad), its Jacobian J = dp/dq and J_dot dq (m/s^2);
- ``potential(P, q) -> (V0 float, Vs (p,))``: potential energy V0 + sum_i s_i Vs[i] (J), G = dV/dq;
- ``energies(P, q, dq) -> (e0 float, es (p,))``: kinetic plus potential energy per unit scale,
  e0 = dq^T D0 dq / 2 + V0 and es[i] = dq^T Ds[i] dq / 2 + Vs[i] (J) (what the energy identification
  balances each tick);
- ``enclose(P, q_lo, q_hi, dq_lo, dq_hi) -> (D0_lo, D0_hi, Ds_lo, Ds_hi, b0_lo, b0_hi, bs_lo, bs_hi,
  p_lo, p_hi, J_lo, J_hi, jd_lo, jd_hi)``: rigorous enclosures of ``tick_terms``'s seven outputs over the
  state box [q_lo, q_hi] x [dq_lo, dq_hi], each lo / hi of the same shape as the term: compiled interval
  arithmetic (:mod:`.interval`, the ``iv_*`` primitives: outward widening by SLACK, as the plain-Python
  :class:`.interval.Interval`), bit-identical to evaluating the same formulas with that class;
- without allocation, for compiled callers: ``tick_terms_into(P, q, dq, out)`` and
  ``enclose_into(P, q_lo, q_hi, dq_lo, dq_hi, lo, hi)`` write the same values into flat float64 buffers of
  :func:`term_size` ``(n, p, m)`` = n^2 + p n^2 + n + p n + m + m n + m (``model.term_dims`` = (n, p, m)):
  the seven terms concatenated in the order above, each in C order, i.e. D0 at [0, n^2), Ds at
  [n^2, n^2 + p n^2), then b0, bs, p, J, jd; :func:`term_views` gives the seven shaped views of such a
  buffer, :func:`term_slices` the seven flat slices, :func:`term_offsets` where each starts.
  The allocating kernels are these plus :func:`term_views` (one copy of the math).

:class:`CompiledTerms` turns them into the protocol methods (and ``tick_terms``, ``energy_basis``,
``enclose_arrays``): the single-term methods (``inertia_basis``, ``bias_basis``, ``task_point``,
``task_jacobian``, ``task_jdot_qdot``) call :mod:`.compiled`'s ``*_by_kind`` entries, which take their part of
``tick_terms`` and return only that (a compiled call costs about 0.35 us per array it returns to Python).
``SAFE_ENERGY_GYM_JIT=0`` runs the same functions as plain Python. From compiled code
call :mod:`.compiled`'s ``*_by_kind`` entries with ``(model.kernel_kind, model.kernel_params)``.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import NamedTuple

import numpy as np

from ..cbf._jit import njit
from .protocol import Enclosure


@njit
def term_size(n, p, m):
    """Length of the flat buffer holding the seven terms: n^2 + p n^2 + n + p n + m + m n + m."""
    return n * n + p * n * n + n + p * n + m + m * n + m


@njit
def term_offsets(n, p, m):
    """Start of Ds, b0, bs, p, J, jd in the flat buffer of :func:`term_size` (D0 starts at 0): the terms
    concatenated in C order, D0 [j n + i], Ds [(k n + j) n + i], bs [k n + j], J [r n + j]. The ``*_into``
    kernels write at these offsets (inside njit code every array view costs an atomic reference count)."""
    o1 = n * n
    o2 = o1 + p * n * n
    o3 = o2 + n
    o4 = o3 + p * n
    o5 = o4 + m
    o6 = o5 + m * n
    return o1, o2, o3, o4, o5, o6


@njit
def term_slices(buf, n, p, m):
    """The seven terms as 1-D slices of a flat buffer of :func:`term_size` (layout :func:`term_offsets`)."""
    o1, o2, o3, o4, o5, o6 = term_offsets(n, p, m)
    return buf[:o1], buf[o1:o2], buf[o2:o3], buf[o3:o4], buf[o4:o5], buf[o5:o6], buf[o6:o6 + m]


@njit
def term_views(buf, n, p, m):
    """The seven terms as shaped views of a flat buffer of :func:`term_size`: (D0 (n, n), Ds (p, n, n),
    b0 (n,), bs (p, n), p (m,), J (m, n), jd (m,))."""
    D0, Ds, b0, bs, pt, J, jd = term_slices(buf, n, p, m)
    return D0.reshape((n, n)), Ds.reshape((p, n, n)), b0, bs.reshape((p, n)), pt, J.reshape((m, n)), jd


@njit
def enclosure_views(lo, hi, n, p, m):
    """The 14 enclosure arrays (D0_lo, D0_hi, Ds_lo, Ds_hi, ..., jd_lo, jd_hi) as views of two flat buffers."""
    a, b = term_views(lo, n, p, m), term_views(hi, n, p, m)
    return a[0], b[0], a[1], b[1], a[2], b[2], a[3], b[3], a[4], b[4], a[5], b[5], a[6], b[6]


#: ``model.kernel_kind`` of the bundled models (the branch of :mod:`.compiled`'s entries).
KIND_PENDULUM, KIND_ARM, KIND_CHAIN = 0, 1, 2


class ModelKernels(NamedTuple):
    """A bundled model's compiled functions (signatures in the module docstring)."""

    tick_terms: Callable
    tick_terms_into: Callable
    potential: Callable
    energies: Callable
    enclose: Callable
    enclose_into: Callable


def as_state(x, n: int, name: str) -> np.ndarray:
    """``x`` as a float64 array of shape (n,) (no copy when it already is one); the kernels do not check
    bounds, so the shape is checked here."""
    a = np.asarray(x, dtype=np.float64)
    if a.shape != (n,):
        from ..errors import InvalidParameterError

        raise InvalidParameterError(f"{name}: got shape {a.shape}; expected ({n},) (one value per joint).")
    return a


def enclosure_from_flat(lo: np.ndarray, hi: np.ndarray, dims: tuple[int, int, int]) -> Enclosure:
    """An :class:`.protocol.Enclosure` from flat lo, hi buffers of :func:`term_size` (``dims`` = (n, p, m),
    ``model.term_dims``), e.g. a row of :meth:`CompiledTerms.enclose_batch` (views, no copy)."""
    n, p, m = dims
    o1, o2, o3, o4, o5, o6 = term_offsets(n, p, m)
    shapes = ((0, o1, (n, n)), (o1, o2, (p, n, n)), (o2, o3, (n,)), (o3, o4, (p, n)), (o4, o5, (m,)), (o5, o6, (m, n)),
              (o6, o6 + m, (m,)))
    (D0, Ds, b0, bs, pt, J, jd) = [(lo[a:b].reshape(sh), hi[a:b].reshape(sh)) for a, b, sh in shapes]
    return Enclosure(D0=D0, D=list(zip(Ds[0], Ds[1], strict=True)), b0=b0, b=list(zip(bs[0], bs[1], strict=True)),
                     p=pt, J=J, jd=jd)


def _buffer(buf, dims, name: str) -> np.ndarray:
    """``buf`` if it is a writable C-contiguous float64 array of :func:`term_size` ``(*dims)``, else a clear error
    (the kernels write into it without bounds checks)."""
    size = int(term_size(*dims))
    if not (isinstance(buf, np.ndarray) and buf.dtype == np.float64 and buf.shape == (size,)
            and buf.flags.c_contiguous and buf.flags.writeable):
        from ..errors import InvalidParameterError

        got = f"{type(buf).__name__} {getattr(buf, 'dtype', '')} {getattr(buf, 'shape', '')}"
        raise InvalidParameterError(
            f"{name}: got {got}; expected a writable C-contiguous float64 array of shape ({size},) "
            f"(np.empty(term_size(*model.term_dims)))."
        )
    return buf


_ENTRIES = None


def _entries():
    """:mod:`.compiled` (imported on first use: it imports the model files, which import this one)."""
    global _ENTRIES
    if _ENTRIES is None:
        from . import compiled

        _ENTRIES = compiled
    return _ENTRIES


class CompiledTerms:
    """The protocol's methods from ``self.kernels`` (:class:`ModelKernels`) and ``self.kernel_params``.

    Return types as the protocol states: ``inertia_basis`` / ``bias_basis`` give (array, list of arrays),
    ``potential_basis`` (float, list of floats); ``tick_terms``, ``energy_basis`` and ``enclose_arrays``
    give arrays only (the module docstring's layouts)."""

    kernels: ModelKernels
    kernel_kind: int
    kernel_params: np.ndarray
    n: int

    @property
    def term_dims(self) -> tuple[int, int, int]:
        """(n, p, m): joints, scales, task coordinates; :func:`term_size` of them sizes the ``*_into`` buffers."""
        return int(self.n), int(self.n_params), int(self.kernel_task_dim)

    def tick_terms(self, q, dq):
        """(D0 (n, n), Ds (p, n, n), b0 (n,), bs (p, n), p (m,), J (m, n), jd (m,)), float64: every per-tick
        term of the protocol at (q, dq) in one compiled call (the values of ``inertia_basis``,
        ``bias_basis``, ``task_point``, ``task_jacobian``, ``task_jdot_qdot``)."""
        n = self.n
        return self.kernels.tick_terms(self.kernel_params, as_state(q, n, "q"), as_state(dq, n, "dq"))

    def tick_terms_into(self, q, dq, out: np.ndarray) -> None:
        """:meth:`tick_terms` into ``out``, a float64 buffer of :func:`term_size` ``(*term_dims)`` (flat layout
        of :func:`term_offsets`); make it once with its views ``term_views(out, *model.term_dims)``, which then
        show each call's values (about 0.5 us a call from Python against 3-4 us for the seven fresh arrays)."""
        n = self.n
        self.kernels.tick_terms_into(self.kernel_params, as_state(q, n, "q"), as_state(dq, n, "dq"),
                                     _buffer(out, self.term_dims, "out"))

    def enclose_into(self, q_lo, q_hi, dq_lo, dq_hi, lo: np.ndarray, hi: np.ndarray) -> None:
        """:meth:`enclose_arrays` into the flat buffers ``lo``, ``hi`` (as :meth:`tick_terms_into`)."""
        n = self.n
        self.kernels.enclose_into(self.kernel_params, as_state(q_lo, n, "q_lo"), as_state(q_hi, n, "q_hi"),
                                  as_state(dq_lo, n, "dq_lo"), as_state(dq_hi, n, "dq_hi"),
                                  _buffer(lo, self.term_dims, "lo"), _buffer(hi, self.term_dims, "hi"))

    def inertia_basis(self, q) -> tuple[np.ndarray, list[np.ndarray]]:
        """(D0, [D_1, ..., D_p]), each (n, n), kg m^2 (per unit scale): D(q, s) = D0 + sum_i s_i D_i."""
        D0, Ds = _entries().inertia_by_kind(self.kernel_kind, self.kernel_params, as_state(q, self.n, "q"))
        return D0, list(Ds)

    def bias_basis(self, q, dq) -> tuple[np.ndarray, list[np.ndarray]]:
        """(b0, [b_1, ..., b_p]), each (n,), N m (per unit scale): b(q, dq, s) = b0 + sum_i s_i b_i."""
        n = self.n
        b0, bs = _entries().bias_by_kind(self.kernel_kind, self.kernel_params, as_state(q, n, "q"), as_state(dq, n, "dq"))
        return b0, list(bs)

    def task_point(self, q) -> np.ndarray:
        """The constrained task point p(q), shape (m,)."""
        return _entries().point_by_kind(self.kernel_kind, self.kernel_params, as_state(q, self.n, "q"))

    def task_jacobian(self, q) -> np.ndarray:
        """J = dp/dq, shape (m, n)."""
        return _entries().jacobian_by_kind(self.kernel_kind, self.kernel_params, as_state(q, self.n, "q"))

    def task_jdot_qdot(self, q, dq) -> np.ndarray:
        """J_dot dq, shape (m,)."""
        n = self.n
        return _entries().jdot_qdot_by_kind(self.kernel_kind, self.kernel_params, as_state(q, n, "q"),
                                            as_state(dq, n, "dq"))

    def potential_basis(self, q) -> tuple[float, list[float]]:
        """(V0, [V_1, ..., V_p]), J (per unit scale), with G = dV/dq."""
        V0, Vs = self.kernels.potential(self.kernel_params, as_state(q, self.n, "q"))
        return float(V0), Vs.tolist()

    def energy_basis(self, q, dq) -> tuple[float, np.ndarray]:
        """(e0, es (p,)): kinetic plus potential energy per unit scale, J: E(q, dq, s) = e0 + s . es."""
        n = self.n
        e0, es = self.kernels.energies(self.kernel_params, as_state(q, n, "q"), as_state(dq, n, "dq"))
        return float(e0), es

    def enclose_arrays(self, q_lo, q_hi, dq_lo, dq_hi) -> tuple[np.ndarray, ...]:
        """Rigorous enclosures over the state box as 14 arrays: (D0_lo, D0_hi, Ds_lo, Ds_hi, b0_lo, b0_hi,
        bs_lo, bs_hi, p_lo, p_hi, J_lo, J_hi, jd_lo, jd_hi), each of its term's ``tick_terms`` shape."""
        n = self.n
        return self.kernels.enclose(self.kernel_params, as_state(q_lo, n, "q_lo"), as_state(q_hi, n, "q_hi"),
                                    as_state(dq_lo, n, "dq_lo"), as_state(dq_hi, n, "dq_hi"))

    def enclose_batch(self, q_lo, q_hi, dq_lo, dq_hi) -> tuple[np.ndarray, np.ndarray]:
        """Enclosures over B state boxes at once: q_lo, q_hi, dq_lo, dq_hi (B, n) -> (lo, hi), each (B, S) with
        S = :func:`term_size` of ``term_dims``; row b is box b's enclosure in the flat layout of
        :func:`term_offsets` (:func:`enclosure_from_flat` turns a row into an :class:`.protocol.Enclosure`)."""
        boxes = [np.ascontiguousarray(x, dtype=np.float64) for x in (q_lo, q_hi, dq_lo, dq_hi)]
        B = boxes[0].shape[0] if boxes[0].ndim == 2 else -1
        if B < 0 or any(x.shape != (B, self.n) for x in boxes):
            from ..errors import InvalidParameterError

            raise InvalidParameterError(
                f"enclose_batch: got shapes {[x.shape for x in boxes]}; expected four (B, {self.n}) arrays "
                "(one state box per row)."
            )
        size = int(term_size(*self.term_dims))
        lo, hi = np.empty((B, size)), np.empty((B, size))
        _entries().enclose_batch_by_kind(self.kernel_kind, self.kernel_params, *boxes, lo, hi)
        return lo, hi

    def enclose(self, q_lo, q_hi, dq_lo, dq_hi) -> Enclosure:
        """Rigorous enclosures over the state box (protocol, :class:`.protocol.Enclosure`): the compiled
        :meth:`enclose_arrays` as (lo, hi) pairs, lists of pairs for D and b."""
        D0l, D0h, Dl, Dh, b0l, b0h, bl, bh, pl, ph, Jl, Jh, jdl, jdh = self.enclose_arrays(q_lo, q_hi, dq_lo, dq_hi)
        return Enclosure(D0=(D0l, D0h), D=list(zip(Dl, Dh, strict=True)), b0=(b0l, b0h),
                         b=list(zip(bl, bh, strict=True)), p=(pl, ph), J=(Jl, Jh), jd=(jdl, jdh))


__all__ = ["KIND_ARM", "KIND_CHAIN", "KIND_PENDULUM", "CompiledTerms", "ModelKernels", "as_state", "enclosure_views",
           "enclosure_from_flat", "term_offsets", "term_size", "term_slices", "term_views"]
