"""The interface every safety filter implements, whatever its formulation.

A filter is called once per actuator tick with the measured state and the reference torque and returns
the torque to hold for the tick. It may remember its own past inputs and outputs (for online
identification) and is reset at every episode start. It never sees the true masses.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from dataclasses import dataclass

import numpy as np

from .._validate import as_vector
from .spec import SafetySpec


@dataclass
class FilterStats:
    """Counters accumulated over ticks since the last :meth:`SafetyFilter.pop_stats`.

    ticks, intervened (ticks where |u_i - u_ref_i| > 1e-6 (1 + |u_ref_i|) N m), uncertified (ticks where the chosen torque
    was not proven admissible), fallbacks (OSQP failures that fell back to the closed form), peak_torque
    (max |u_i| in N m), last_u / last_ref (the last tick's filtered and reference torques).
    """

    ticks: int = 0
    intervened: int = 0
    uncertified: int = 0
    fallbacks: int = 0
    peak_torque: float = 0.0
    last_u: tuple[float, ...] = ()
    last_ref: tuple[float, ...] = ()


class SafetyFilter(ABC):
    """Per-tick torque filter for the robot described by ``spec`` (see :class:`SafetySpec`).

    Subclasses implement :meth:`filter_tick` (plain Python floats, the fast path used inside the env's
    actuator loop) and may override :meth:`reset`.
    """

    formulation: str = "abstract"

    def __init__(self, spec: SafetySpec, backend: str = "closed-form") -> None:
        from ..errors import InvalidParameterError

        if backend not in ("closed-form", "osqp"):
            raise InvalidParameterError(
                f"backend: got {backend!r}; expected 'closed-form' or 'osqp'."
            )
        self.spec = spec
        self.backend = backend
        self.n = spec.n
        self.stats = FilterStats()
        self._last = ((), ())  # (u_ref, u) of the last tick, copied into the stats by pop_stats
        self.total_fallbacks = 0
        self.total_uncertified = 0

    def reset(self) -> None:  # noqa: B027  (optional hook: a no-op by default)
        """Forget the episode's history (called by the env at every reset)."""

    @abstractmethod
    def filter_tick(self, q, dq, u_ref) -> tuple[float, ...]:
        """Return the torque (N m, one per joint) to hold for the next tick.

        q, dq, u_ref: sequences of n floats (rad, rad/s, N m), assumed finite. Implementations call
        :meth:`_record` once per tick.
        """

    def project(self, q, dq, u_ref) -> np.ndarray:
        """Validated numpy entry point: shapes (n,), finite. Returns the filtered torque, shape (n,)."""
        qv = as_vector(q, self.n, "q")
        dqv = as_vector(dq, self.n, "dq")
        uv = as_vector(u_ref, self.n, "u_ref")
        return np.array(self.filter_tick(qv.tolist(), dqv.tolist(), uv.tolist()))

    def _record(self, u_ref, u, certified: bool, fallback: bool = False) -> None:
        st = self.stats
        st.ticks += 1
        peak = 0.0
        changed = False
        for a, b in zip(u_ref, u, strict=False):
            if abs(a - b) > 1e-6 * (1.0 + abs(a)):
                changed = True
            if abs(b) > peak:
                peak = abs(b)
        if changed:
            st.intervened += 1
        if not certified:
            st.uncertified += 1
            self.total_uncertified += 1
        if fallback:
            st.fallbacks += 1
            self.total_fallbacks += 1
        if peak > st.peak_torque:
            st.peak_torque = peak
        self._last = (u_ref, u)

    def pop_stats(self) -> FilterStats:
        """Return the counters since the last call and start new ones."""
        st = self.stats
        if st.ticks:
            st.last_ref, st.last_u = tuple(self._last[0]), tuple(self._last[1])
        self.stats = FilterStats()
        return st
