"""One compiled entry for every bundled model, for callers that are themselves njit-compiled (the
general filter's tick): a branch on ``model.kernel_kind`` to the model's kernels (:mod:`.kernels`), so that
a compiled caller takes ``(kind, P)`` as plain arguments (numba dispatches a function passed as an argument
slowly and cannot cache its caller; a branch on an int costs nothing).

    kind, P = model.kernel_kind, model.kernel_params
    D0, Ds, b0, bs, p, J, jd = tick_terms_by_kind(kind, P, q, dq)                  # inside your @njit code
    D0l, D0h, Dl, Dh, b0l, b0h, bl, bh, pl, ph, Jl, Jh, jdl, jdh = enclose_by_kind(kind, P, q_lo, q_hi, dq_lo, dq_hi)
    e0, es = energies_by_kind(kind, P, q, dq)

The outputs' layouts are those of :mod:`.kernels` (every kind returns arrays of the same ndim, so one
compiled caller serves all three). A model without ``kernel_kind`` (a user's model) has no compiled terms:
call its Python methods.
"""

from __future__ import annotations

from ..cbf._jit import njit
from .arm import arm_energies, arm_enclose, arm_tick_terms
from .chain import chain_energies, chain_enclose, chain_tick_terms
from .kernels import KIND_ARM, KIND_PENDULUM
from .pendulum import pendulum_energies, pendulum_enclose, pendulum_tick_terms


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
def energies_by_kind(kind, P, q, dq):
    """(e0 float, es (p,)): kinetic plus potential energy per unit scale, J."""
    if kind == KIND_PENDULUM:
        return pendulum_energies(P, q, dq)
    if kind == KIND_ARM:
        return arm_energies(P, q, dq)
    return chain_energies(P, q, dq)


__all__ = ["enclose_by_kind", "energies_by_kind", "tick_terms_by_kind"]
