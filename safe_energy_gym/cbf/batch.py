"""N independent safety filters of one spec, called once per actuator tick for all N envs (vector envs).

Every env of a vector env has its own robot (its own unknown masses) but the same spec (kinematics,
constraint, mass range, tick, actuator limit), so the filter's *settings* are shared and only its
per-env *state* (identified mass box, previous tick for the identification, counters) is per env.

:class:`BatchFilter` is the interface the vector wrapper uses:

- ``filter_batch(q, dq, u_ref)``: arrays of shape (N, n) (rad, rad/s, N m) -> the torques to hold for
  the tick, shape (N, n), float64; after the call ``certified`` (N,) bool says, per env, exactly what the
  scalar filter's ``certified`` says for that tick (see :mod:`.base`), and ``intervened`` (N,) bool;
- ``reset(mask=None)``: forget the episode of the envs where ``mask`` (N,) is True (all if None), as the
  scalar filter's ``reset``;
- ``pop_stats()``: per-env counters since the last call (:class:`BatchStats`), then new ones.

Same decisions as the scalar filter by construction: :class:`LoopBatchFilter` (the general case) *is*
N scalar filters called in turn; a formulation with a compiled batched kernel (:func:`make_batch_filter`
picks it) must equal the scalar filter on the same inputs (tests/cbf/test_batch_filter.py).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..errors import InvalidInputError, InvalidParameterError
from .base import SafetyFilter
from .spec import SafetySpec


@dataclass
class BatchStats:
    """Per-env counters since the last :meth:`BatchFilter.pop_stats`, each of shape (N,) (``last_u`` /
    ``last_ref``: (N, n), the last tick's filtered and reference torques, N m). Same meaning as
    :class:`~safe_energy_gym.cbf.base.FilterStats`, env by env."""

    ticks: np.ndarray
    intervened: np.ndarray
    uncertified: np.ndarray
    fallbacks: np.ndarray
    peak_torque: np.ndarray
    peak_command: np.ndarray
    last_u: np.ndarray
    last_ref: np.ndarray
    extra: dict = field(default_factory=dict)

    @classmethod
    def zeros(cls, n_envs: int, n: int) -> BatchStats:
        z = np.zeros(n_envs, dtype=np.int64)
        return cls(z.copy(), z.copy(), z.copy(), z.copy(), np.zeros(n_envs), np.zeros(n_envs),
                   np.zeros((n_envs, n)), np.zeros((n_envs, n)))


def check_batch(x, n_envs: int, n: int, name: str) -> np.ndarray:
    """``x`` as a C-contiguous float64 array of shape (n_envs, n), finite; else InvalidInputError."""
    a = np.asarray(x, dtype=np.float64)
    if a.shape != (n_envs, n):
        raise InvalidInputError(f"{name}: got shape {a.shape}; expected ({n_envs}, {n}) (one row per env).")
    if not np.all(np.isfinite(a)):
        bad = np.argwhere(~np.isfinite(a))[0]
        raise InvalidInputError(f"{name}: got a non-finite value at env {bad[0]}, joint {bad[1]}; expected finite numbers.")
    return np.ascontiguousarray(a)


class BatchFilter:
    """Interface (see the module docstring). ``filters``-free subclasses keep per-env state in arrays."""

    formulation: str = "abstract"
    guarantee: dict

    def __init__(self, spec: SafetySpec, n_envs: int) -> None:
        if isinstance(n_envs, bool) or not isinstance(n_envs, (int, np.integer)) or n_envs < 1:
            raise InvalidParameterError(f"n_envs: got {n_envs!r}; expected a positive integer.")
        self.spec = spec
        self.n_envs = int(n_envs)
        self.n = spec.n
        self.u_max = np.asarray(spec.u_max, dtype=np.float64)
        self.certified = np.zeros(self.n_envs, dtype=bool)
        self.intervened = np.zeros(self.n_envs, dtype=bool)

    def reset(self, mask=None) -> None:  # pragma: no cover - interface
        raise NotImplementedError

    def filter_batch(self, q, dq, u_ref) -> np.ndarray:  # pragma: no cover - interface
        raise NotImplementedError

    def pop_stats(self) -> BatchStats:  # pragma: no cover - interface
        raise NotImplementedError

    def _mask(self, mask) -> np.ndarray:
        if mask is None:
            return np.ones(self.n_envs, dtype=bool)
        m = np.asarray(mask, dtype=bool)
        if m.shape != (self.n_envs,):
            raise InvalidInputError(f"mask: got shape {m.shape}; expected ({self.n_envs},).")
        return m


class LoopBatchFilter(BatchFilter):
    """N scalar filters (one per env, built by :func:`~safe_energy_gym.cbf.make_filter`), called in turn:
    the same decisions as the scalar filter by construction, at the scalar filter's cost per env."""

    def __init__(self, formulation: str, spec: SafetySpec, n_envs: int, backend: str = "closed-form", **kw) -> None:
        from . import make_filter

        super().__init__(spec, n_envs)
        self.filters: list[SafetyFilter] = [make_filter(formulation, spec, backend=backend, **kw)]
        self.filters += [make_filter(formulation, spec, backend=backend, **kw) for _ in range(self.n_envs - 1)]
        first = self.filters[0]
        self.formulation = first.formulation
        self.backend = backend
        self.guarantee = first.guarantee
        self._unc = np.zeros(self.n_envs, dtype=np.int64)

    def reset(self, mask=None) -> None:
        for i in np.flatnonzero(self._mask(mask)):
            self.filters[i].reset()

    def filter_batch(self, q, dq, u_ref) -> np.ndarray:
        N, n = self.n_envs, self.n
        q = check_batch(q, N, n, "q")
        dq = check_batch(dq, N, n, "dq")
        u_ref = check_batch(u_ref, N, n, "u_ref")
        out = np.empty((N, n))
        for i, f in enumerate(self.filters):
            before_unc, before_int = f.stats.uncertified, f.stats.intervened
            out[i] = f.filter_tick(q[i].tolist(), dq[i].tolist(), u_ref[i].tolist())
            self.certified[i] = f.stats.uncertified == before_unc
            self.intervened[i] = f.stats.intervened != before_int
        return out

    def pop_stats(self) -> BatchStats:
        st = BatchStats.zeros(self.n_envs, self.n)
        for i, f in enumerate(self.filters):
            s = f.pop_stats()
            st.ticks[i], st.intervened[i], st.uncertified[i], st.fallbacks[i] = s.ticks, s.intervened, s.uncertified, s.fallbacks
            st.peak_torque[i], st.peak_command[i] = s.peak_torque, s.peak_command
            if s.ticks:
                st.last_u[i], st.last_ref[i] = s.last_u, s.last_ref
        return st


#: formulation -> callable(spec, n_envs, backend, **kw) returning a compiled BatchFilter, or None when it
#: has no kernel for this spec (then :class:`LoopBatchFilter` is used). Filled by the modules that have one.
BATCH_KERNELS: dict[str, list] = {}


def make_batch_filter(formulation: str, spec: SafetySpec, n_envs: int, backend: str = "closed-form", **kw) -> BatchFilter:
    """The batched filter for ``formulation`` and ``spec``: a compiled kernel where one is registered for
    this spec (same decisions as the scalar filter), else :class:`LoopBatchFilter`."""
    from . import check_settings, sampled_arm, sampled_pendulum  # noqa: F401  (importing them registers their kernels)

    formulation = {"energy": "sampled"}.get(formulation, formulation)  # the old name (wrappers.FORMULATION_ALIASES)
    check_settings(formulation, spec, kw)  # the scalar filter's settings are the batched filter's
    for factory in BATCH_KERNELS.get(formulation, []):
        bf = factory(spec, n_envs, backend, **kw)
        if bf is not None:
            return bf
    return LoopBatchFilter(formulation, spec, n_envs, backend=backend, **kw)


__all__ = ["BATCH_KERNELS", "BatchFilter", "BatchStats", "LoopBatchFilter", "check_batch", "make_batch_filter"]
