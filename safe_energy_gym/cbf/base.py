"""The interface every safety filter implements, whatever its formulation.

A filter is called once per actuator tick with the measured state and the reference torque and returns
the torque to hold for the tick. It may remember its own past inputs and outputs (for online
identification) and is reset at every episode start. It never sees the true masses.

What every formulation promises (checked by tests/reliability):
- the returned torque is finite and inside the actuator box |u_i| <= u_max_i, for every finite input
  (:meth:`SafetyFilter._record` clips and replaces a non-finite result by :meth:`SafetyFilter._brake_torque`);
- ``certified`` (a tick not counted in ``uncertified``) means exactly: the tick started inside the
  filter's safe set and its torque is proven to keep the state inside it until the next tick, under
  the assumptions of ``filter.guarantee``. A formulation that proves nothing at a fixed tick rate (the
  paper's continuous-time rows, the nominal-mass baseline) never certifies a tick;
- ``filter.guarantee["certified_config"]`` says whether the configuration is covered at all; when it
  is not, a :class:`~safe_energy_gym.errors.GuaranteeWarning` names the failing condition once per
  process and configuration.
"""

from __future__ import annotations

import math
import warnings
from abc import ABC, abstractmethod
from dataclasses import dataclass

import numpy as np

from .._validate import as_vector
from ..errors import GuaranteeWarning
from .spec import SafetySpec

#: (class name, reason) pairs already warned about in this process (warn once per configuration)
_WARNED: set[tuple[str, str]] = set()


def warn_guarantee(filter_name: str, reason: str, stacklevel: int = 3) -> None:
    """Warn once per process and (filter, reason) that a configuration is outside the proven guarantee."""
    key = (filter_name, reason)
    if key in _WARNED:
        return
    _WARNED.add(key)
    warnings.warn(f"{filter_name}: configuration outside the proven guarantee: {reason}", GuaranteeWarning,
                  stacklevel=stacklevel)


@dataclass
class FilterStats:
    """Counters accumulated over ticks since the last :meth:`SafetyFilter.pop_stats`.

    ticks, intervened (ticks where |u_i - u_ref_i| > 1e-6 (1 + |u_ref_i|) N m), uncertified (ticks where the chosen torque
    was not proven admissible), fallbacks (OSQP failures that fell back to the closed form), peak_torque
    (max |u_i| applied, N m), peak_command (max |u_i| the formulation asked for before the actuator clip;
    inf if its math broke down), last_u / last_ref (the last tick's filtered and reference torques).
    """

    ticks: int = 0
    intervened: int = 0
    uncertified: int = 0
    fallbacks: int = 0
    peak_torque: float = 0.0
    peak_command: float = 0.0
    last_u: tuple[float, ...] = ()
    last_ref: tuple[float, ...] = ()


class SafetyFilter(ABC):
    """Per-tick torque filter for the robot described by ``spec`` (see :class:`SafetySpec`).

    Subclasses implement :meth:`filter_tick` (plain Python floats, the fast path used inside the env's
    actuator loop) and may override :meth:`reset`.
    """

    formulation: str = "abstract"
    #: what the filter proves (``certified_config``: whether this configuration is covered; per condition
    #: whether it holds and why). Subclasses fill it in at construction.
    guarantee: dict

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
        self.u_max = tuple(spec.u_max)

    def __repr__(self) -> str:
        """E.g. ``<SampledPendulumFilter formulation='sampled' backend='closed-form' robot=Pendulum
        constraint=position mass_range=(0.1, 10.0) tick_dt=0.001s u_max=(200.0,) certified_config=True>``."""
        spec = getattr(self, "spec", None)
        parts = [f"formulation={self.formulation!r}", f"backend={getattr(self, 'backend', None)!r}"]
        if spec is not None:
            cons = spec.constraint
            kinds = [getattr(c, "kind", type(c).__name__) for c in (cons if isinstance(cons, (list, tuple)) else [cons])]
            parts += [f"robot={type(spec.model).__name__}", f"constraint={'+'.join(map(str, kinds))}",
                      f"mass_range={spec.mass_range}", f"tick_dt={spec.tick_dt:g}s", f"u_max={tuple(spec.u_max)}"]
        g = getattr(self, "guarantee", None)
        if isinstance(g, dict) and "certified_config" in g:
            parts.append(f"certified_config={g['certified_config']}")
        return f"<{type(self).__name__} {' '.join(parts)}>"

    def reset(self) -> None:  # noqa: B027  (optional hook: a no-op by default)
        """Forget the episode's history (called by the env at every reset)."""

    def _reset_solvers(self) -> None:
        """Drop OSQP warm starts so that an episode does not depend on the previous one (reproducible
        ``reset(seed=...)``); the solvers are set up again on first use."""
        for name in ("_osqp", "_proj"):
            solver = getattr(self, name, None)
            if solver is None:
                continue
            if isinstance(solver, dict):
                for s in solver.values():
                    s.reset_warm_start()
            else:
                solver.reset_warm_start()

    def _single_task_constraint(self):
        """The spec's constraint for formulations that handle exactly one PositionLimits or VelocityLimit
        on the task point (the paper's rows, the nominal-mass baseline); else InvalidParameterError."""
        from ..errors import InvalidParameterError
        from .constraints import PositionLimits, VelocityLimit

        cons = self.spec.constraint
        if not isinstance(cons, (PositionLimits, VelocityLimit)):
            raise InvalidParameterError(
                f"{type(self).__name__}: got the constraint {cons!r}; expected one PositionLimits or VelocityLimit "
                "on the task point (this formulation has no rows for joint limits or several constraints). Use "
                "formulation='sampled', which takes any of them."
            )
        return cons

    def revoke_certificate(self) -> None:
        """Count the last tick as uncertified after the fact (e.g. a MuJoCo hook saw a contact or a
        joint-limit force during it: the filter's model did not describe that tick). Idempotent per tick:
        a tick already recorded uncertified is not counted twice."""
        st = self.stats
        if st.ticks and not getattr(self, "_revoked_tick", -1) == st.ticks and st.uncertified < st.ticks:
            st.uncertified += 1
            self.total_uncertified += 1
            self._revoked_tick = st.ticks

    def _check_guarantee_config(self) -> None:
        """Warn (once) if ``self.guarantee["certified_config"]`` is False, naming why."""
        g = getattr(self, "guarantee", None) or {}
        if not g.get("certified_config", False):
            warn_guarantee(type(self).__name__, str(g.get("reason", "no reason recorded")), stacklevel=4)

    def _brake_torque(self, dq) -> tuple[float, ...]:
        """Joint-space full brake, -u_max_i sign(dq_i) (zero where dq_i = 0): it removes kinetic energy at
        the largest rate the actuator allows. Used only when a formulation's math broke down (overflow,
        a non-finite result) on an extreme state; such ticks are never certified."""
        out = []
        for w, um in zip(dq, self.u_max, strict=False):
            out.append(-um if w > 0.0 else (um if w < 0.0 else 0.0))
        return tuple(out)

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

    def _record(self, u_ref, u, certified: bool, fallback: bool = False, dq=None) -> tuple[float, ...]:
        """Count the tick and return the torque to apply: ``u`` clipped to the actuator box (a clipped
        component makes the tick uncertified); a non-finite ``u`` becomes :meth:`_brake_torque` of ``dq``
        (or zero), uncertified. ``stats.peak_command`` keeps the largest |u_i| asked before the clip."""
        st = self.stats
        st.ticks += 1
        peak = 0.0
        changed = False
        clipped = None
        for i, b in enumerate(u):
            um = self.u_max[i]
            if not -um <= b <= um:  # beyond the box, or NaN
                if clipped is None:
                    clipped = list(u)
                if b != b:
                    clipped = list(self._brake_torque(dq) if dq is not None else (0.0,) * len(u))
                    st.peak_command = math.inf
                    break
                if abs(b) > st.peak_command:
                    st.peak_command = abs(b)
                clipped[i] = um if b > um else -um
        if clipped is not None:
            u = tuple(clipped)
            certified = False
        for a, b in zip(u_ref, u, strict=False):
            if not abs(a - b) <= 1e-6 * (1.0 + abs(a)):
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
        if peak > st.peak_command:
            st.peak_command = peak
        self._last = (u_ref, u)
        return u

    def pop_stats(self) -> FilterStats:
        """Return the counters since the last call and start new ones."""
        st = self.stats
        if st.peak_torque > st.peak_command:  # the fast paths count only the applied peak
            st.peak_command = st.peak_torque
        if st.ticks:
            st.last_ref, st.last_u = tuple(self._last[0]), tuple(self._last[1])
        self.stats = FilterStats()
        return st
