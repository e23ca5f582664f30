"""Compiled per-tick terms of the bundled models: the protocol's methods (:mod:`.protocol`) as thin Python
wrappers over one set of njit functions per model (one copy of the math).

Each bundled model (``Pendulum``, ``TwoLinkArm``, ``PlanarChain``) defines its kernels in its own file and
exposes them as ``model.kernels`` (a :class:`ModelKernels`) with ``model.kernel_params`` (a 1-D float64
array of the model's constants, layout per model). Every kernel takes ``(P, ...)`` with ``P =
model.kernel_params`` and C-contiguous float64 state arrays q, dq (n,) (rad, rad/s); it can be called from
Python or from another njit function. Outputs (float64, fresh arrays; n joints, p scales, m task coordinates):

- ``tick_terms(P, q, dq) -> (D0 (n, n), Ds (p, n, n), b0 (n,), bs (p, n), p (m,), J (m, n), jd (m,))``:
  D0 + sum_i s_i Ds[i] = D(q, s) (kg m^2), b0 + sum_i s_i bs[i] = b(q, dq, s) (N m), the task point p
  (m or rad), its Jacobian J = dp/dq and J_dot dq (m/s^2);
- ``inertia(P, q) -> (D0, Ds)``, ``bias(P, q, dq) -> (b0, bs)``, ``task(P, q, dq) -> (p, J, jd)``: the
  same values in parts (what ``inertia_basis``, ``bias_basis``, ``task_*`` return);
- ``potential(P, q) -> (V0 float, Vs (p,))``: potential energy V0 + sum_i s_i Vs[i] (J), G = dV/dq;
- ``energies(P, q, dq) -> (e0 float, es (p,))``: kinetic plus potential energy per unit scale,
  e0 = dq^T D0 dq / 2 + V0 and es[i] = dq^T Ds[i] dq / 2 + Vs[i] (J) (what the energy identification
  balances each tick);
- ``enclose(P, q_lo, q_hi, dq_lo, dq_hi) -> (D0_lo, D0_hi, Ds_lo, Ds_hi, b0_lo, b0_hi, bs_lo, bs_hi,
  p_lo, p_hi, J_lo, J_hi, jd_lo, jd_hi)``: rigorous enclosures of ``tick_terms``'s seven outputs over the
  state box [q_lo, q_hi] x [dq_lo, dq_hi], each lo / hi of the same shape as the term: compiled interval
  arithmetic (:mod:`.interval`, the ``iv_*`` primitives: outward widening by SLACK, as the plain-Python
  :class:`.interval.Interval`), bit-identical to evaluating the same formulas with that class.

:class:`CompiledTerms` turns them into the protocol methods (and ``tick_terms``, ``energy_basis``,
``enclose_arrays``); ``SAFE_ENERGY_GYM_JIT=0`` runs the same functions as plain Python. From compiled code
call :mod:`.compiled`'s ``*_by_kind`` entries with ``(model.kernel_kind, model.kernel_params)``.
"""

from __future__ import annotations

from typing import Callable, NamedTuple

import numpy as np

from .protocol import Enclosure


#: ``model.kernel_kind`` of the bundled models (the branch of :mod:`.compiled`'s entries).
KIND_PENDULUM, KIND_ARM, KIND_CHAIN = 0, 1, 2


class ModelKernels(NamedTuple):
    """A bundled model's compiled functions (signatures in the module docstring)."""

    tick_terms: Callable
    inertia: Callable
    bias: Callable
    task: Callable
    potential: Callable
    energies: Callable
    enclose: Callable


def as_state(x, n: int, name: str) -> np.ndarray:
    """``x`` as a float64 array of shape (n,) (no copy when it already is one); the kernels do not check
    bounds, so the shape is checked here."""
    a = np.asarray(x, dtype=np.float64)
    if a.shape != (n,):
        from ..errors import InvalidParameterError

        raise InvalidParameterError(f"{name}: got shape {a.shape}; expected ({n},) (one value per joint).")
    return a


class CompiledTerms:
    """The protocol's methods from ``self.kernels`` (:class:`ModelKernels`) and ``self.kernel_params``.

    Return types as the protocol states: ``inertia_basis`` / ``bias_basis`` give (array, list of arrays),
    ``potential_basis`` (float, list of floats); ``tick_terms``, ``energy_basis`` and ``enclose_arrays``
    give arrays only (the module docstring's layouts)."""

    kernels: ModelKernels
    kernel_kind: int
    kernel_params: np.ndarray
    n: int

    def tick_terms(self, q, dq):
        """(D0 (n, n), Ds (p, n, n), b0 (n,), bs (p, n), p (m,), J (m, n), jd (m,)), float64: every per-tick
        term of the protocol at (q, dq) in one compiled call (the values of ``inertia_basis``,
        ``bias_basis``, ``task_point``, ``task_jacobian``, ``task_jdot_qdot``)."""
        n = self.n
        return self.kernels.tick_terms(self.kernel_params, as_state(q, n, "q"), as_state(dq, n, "dq"))

    def inertia_basis(self, q) -> tuple[np.ndarray, list[np.ndarray]]:
        """(D0, [D_1, ..., D_p]), each (n, n), kg m^2 (per unit scale): D(q, s) = D0 + sum_i s_i D_i."""
        D0, Ds = self.kernels.inertia(self.kernel_params, as_state(q, self.n, "q"))
        return D0, list(Ds)

    def bias_basis(self, q, dq) -> tuple[np.ndarray, list[np.ndarray]]:
        """(b0, [b_1, ..., b_p]), each (n,), N m (per unit scale): b(q, dq, s) = b0 + sum_i s_i b_i."""
        n = self.n
        b0, bs = self.kernels.bias(self.kernel_params, as_state(q, n, "q"), as_state(dq, n, "dq"))
        return b0, list(bs)

    def task_point(self, q) -> np.ndarray:
        """The constrained task point p(q), shape (m,)."""
        q = as_state(q, self.n, "q")
        return self.kernels.task(self.kernel_params, q, q)[0]  # dq only enters jd, discarded here

    def task_jacobian(self, q) -> np.ndarray:
        """J = dp/dq, shape (m, n)."""
        q = as_state(q, self.n, "q")
        return self.kernels.task(self.kernel_params, q, q)[1]

    def task_jdot_qdot(self, q, dq) -> np.ndarray:
        """J_dot dq, shape (m,)."""
        n = self.n
        return self.kernels.task(self.kernel_params, as_state(q, n, "q"), as_state(dq, n, "dq"))[2]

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

    def enclose(self, q_lo, q_hi, dq_lo, dq_hi) -> Enclosure:
        """Rigorous enclosures over the state box (protocol, :class:`.protocol.Enclosure`): the compiled
        :meth:`enclose_arrays` as (lo, hi) pairs, lists of pairs for D and b."""
        D0l, D0h, Dl, Dh, b0l, b0h, bl, bh, pl, ph, Jl, Jh, jdl, jdh = self.enclose_arrays(q_lo, q_hi, dq_lo, dq_hi)
        return Enclosure(D0=(D0l, D0h), D=list(zip(Dl, Dh, strict=True)), b0=(b0l, b0h),
                         b=list(zip(bl, bh, strict=True)), p=(pl, ph), J=(Jl, Jh), jd=(jdl, jdh))


__all__ = ["KIND_ARM", "KIND_CHAIN", "KIND_PENDULUM", "CompiledTerms", "ModelKernels", "as_state"]
