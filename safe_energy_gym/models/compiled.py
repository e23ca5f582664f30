"""One compiled entry for every bundled model, for callers that are themselves njit-compiled (the
general filter's tick): a branch on ``model.kernel_kind`` to the model's kernels (:mod:`.kernels`), so that
a compiled caller takes ``(kind, P)`` as plain arguments (numba dispatches a function passed as an argument
slowly and cannot cache its caller; a branch on an int costs nothing).

    kind, P = model.kernel_kind, model.kernel_params
    D0, Ds, b0, bs, p, J, jd = tick_terms_by_kind(kind, P, q, dq)                  # inside your @njit code
    D0l, D0h, Dl, Dh, b0l, b0h, bl, bh, pl, ph, Jl, Jh, jdl, jdh = enclose_by_kind(kind, P, q_lo, q_hi, dq_lo, dq_hi)
    e0, es = energies_by_kind(kind, P, q, dq)
    # allocation-free: buffers of term_size(*model.term_dims), made once
    tick_terms_into_by_kind(kind, P, q, dq, out)
    enclose_into_by_kind(kind, P, q_lo, q_hi, dq_lo, dq_hi, lo, hi)
    D0, Ds, b0, bs, p, J, jd = term_views(out, n, p, m)                            # views, no copy
    enclose_batch_by_kind(kind, P, Q_lo, Q_hi, DQ_lo, DQ_hi, LO, HI)  # B boxes (B, n) -> rows of (B, term_size)

The outputs' layouts are those of :mod:`.kernels` (every kind returns arrays of the same ndim, so one
compiled caller serves all three). A model without ``kernel_kind`` (a user's model) has no compiled terms:
call its Python methods.

numba's cache keys a function on its own file only; :mod:`safe_energy_gym.cbf._jit` keeps the stamps of
every compiled file aligned, so a caller elsewhere never keeps stale code of these entries.
"""

from __future__ import annotations

from ..cbf._jit import njit
from .arm import arm_enclose, arm_enclose_into, arm_energies, arm_tick_terms, arm_tick_terms_into
from .chain import chain_enclose, chain_enclose_into, chain_energies, chain_tick_terms, chain_tick_terms_into
from .kernels import (
    KIND_ARM,
    KIND_PENDULUM,
    enclosure_views,
    term_size,
    term_views,
)
from .pendulum import (
    pendulum_enclose,
    pendulum_enclose_into,
    pendulum_energies,
    pendulum_tick_terms,
    pendulum_tick_terms_into,
)


@njit
def tick_terms_by_kind(kind, P, q, dq):
    """(D0 (n, n), Ds (p, n, n), b0 (n,), bs (p, n), p (m,), J (m, n), jd (m,)) of the model of this kind."""
    if kind == KIND_PENDULUM:
        return pendulum_tick_terms(P, q, dq)
    if kind == KIND_ARM:
        return arm_tick_terms(P, q, dq)
    return chain_tick_terms(P, q, dq)


@njit
def enclose_by_kind(kind, P, q_lo, q_hi, dq_lo, dq_hi):
    """The 14 enclosure arrays (D0_lo, D0_hi, Ds_lo, Ds_hi, b0_lo, b0_hi, bs_lo, bs_hi, p_lo, p_hi, J_lo, J_hi,
    jd_lo, jd_hi) over the state box."""
    if kind == KIND_PENDULUM:
        return pendulum_enclose(P, q_lo, q_hi, dq_lo, dq_hi)
    if kind == KIND_ARM:
        return arm_enclose(P, q_lo, q_hi, dq_lo, dq_hi)
    return chain_enclose(P, q_lo, q_hi, dq_lo, dq_hi)


@njit
def inertia_by_kind(kind, P, q):
    """(D0 (n, n), Ds (p, n, n)): the inertia part of :func:`tick_terms_by_kind` (dq = q, unused by it)."""
    t = tick_terms_by_kind(kind, P, q, q)
    return t[0], t[1]


@njit
def bias_by_kind(kind, P, q, dq):
    """(b0 (n,), bs (p, n)): the bias part of :func:`tick_terms_by_kind`."""
    t = tick_terms_by_kind(kind, P, q, dq)
    return t[2], t[3]


@njit
def point_by_kind(kind, P, q):
    """The task point p (m,)."""
    return tick_terms_by_kind(kind, P, q, q)[4]


@njit
def jacobian_by_kind(kind, P, q):
    """The task Jacobian J (m, n)."""
    return tick_terms_by_kind(kind, P, q, q)[5]


@njit
def jdot_qdot_by_kind(kind, P, q, dq):
    """J_dot dq (m,)."""
    return tick_terms_by_kind(kind, P, q, dq)[6]


@njit
def tick_terms_into_by_kind(kind, P, q, dq, out):
    """The seven terms into the flat buffer ``out`` of :func:`.kernels.term_size` (layout: :mod:`.kernels`)."""
    if kind == KIND_PENDULUM:
        pendulum_tick_terms_into(P, q, dq, out)
    elif kind == KIND_ARM:
        arm_tick_terms_into(P, q, dq, out)
    else:
        chain_tick_terms_into(P, q, dq, out)


@njit
def enclose_into_by_kind(kind, P, q_lo, q_hi, dq_lo, dq_hi, lo, hi):
    """The enclosure's lower and upper ends into the flat buffers lo, hi of :func:`.kernels.term_size`."""
    if kind == KIND_PENDULUM:
        pendulum_enclose_into(P, q_lo, q_hi, dq_lo, dq_hi, lo, hi)
    elif kind == KIND_ARM:
        arm_enclose_into(P, q_lo, q_hi, dq_lo, dq_hi, lo, hi)
    else:
        chain_enclose_into(P, q_lo, q_hi, dq_lo, dq_hi, lo, hi)


@njit
def enclose_batch_by_kind(kind, P, q_lo, q_hi, dq_lo, dq_hi, lo, hi):
    """Row b of lo, hi (B, term_size) := the enclosure over box b of q_lo, q_hi, dq_lo, dq_hi (B, n): a loop over
    :func:`enclose_into_by_kind` (the same compiled per-box function)."""
    for b in range(q_lo.shape[0]):
        enclose_into_by_kind(kind, P, q_lo[b], q_hi[b], dq_lo[b], dq_hi[b], lo[b], hi[b])


@njit
def energies_by_kind(kind, P, q, dq):
    """(e0 float, es (p,)): kinetic plus potential energy per unit scale, J."""
    if kind == KIND_PENDULUM:
        return pendulum_energies(P, q, dq)
    if kind == KIND_ARM:
        return arm_energies(P, q, dq)
    return chain_energies(P, q, dq)


__all__ = [
    "bias_by_kind", "enclose_batch_by_kind", "enclose_by_kind", "enclose_into_by_kind", "enclosure_views", "energies_by_kind", "inertia_by_kind",
    "jacobian_by_kind", "jdot_qdot_by_kind", "point_by_kind", "term_size", "term_views", "tick_terms_by_kind",
    "tick_terms_into_by_kind",
]
