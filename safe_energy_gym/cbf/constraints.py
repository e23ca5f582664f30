"""Kinematic constraints the filter enforces, declared by an env or by a user for their own robot.

Both act on the model's task coordinate p = phi(q) (``model.task_point``): theta for the pendulum, the
end effector (x_e, y_e) of (66) for the arm; p_dot = J(q) qdot, p_ddot = J qddot + J_dot qdot.

- :class:`PositionLimits`: lower_i <= p_i <= upper_i. Each axis gives the paper's quadratic
  h_i(q) = (upper_i - p_i)(p_i - lower_i) (the pendulum's (pi/2)^2 - theta^2 after (59), the box (67)),
  composed as h = prod_i h_i (67) for the paper's single barrier.
- :class:`VelocityLimit`: p_dot_i <= v_max, i.e. h = v_d - J_v(q) qdot with J_v the i-th row of J
  (eq. (30); (29) for the pendulum, (72) for the arm).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from ..errors import InvalidParameterError


@dataclass(frozen=True)
class PositionLimits:
    """Box limits ``lower[i] <= p_i <= upper[i]`` on the task coordinate (rad or m)."""

    lower: tuple[float, ...]
    upper: tuple[float, ...]

    kind = "position"

    def __post_init__(self) -> None:
        lo, hi = tuple(float(v) for v in self.lower), tuple(float(v) for v in self.upper)
        if len(lo) != len(hi) or not lo:
            raise InvalidParameterError(
                f"PositionLimits: got lower={self.lower!r}, upper={self.upper!r}; expected two equal-length tuples."
            )
        if any(not (math.isfinite(a) and math.isfinite(b) and a < b) for a, b in zip(lo, hi, strict=False)):
            raise InvalidParameterError(
                f"PositionLimits: got lower={lo}, upper={hi}; expected finite lower < upper on every axis."
            )
        object.__setattr__(self, "lower", lo)
        object.__setattr__(self, "upper", hi)

    @property
    def dim(self) -> int:
        return len(self.lower)

    def axis_values(self, p) -> tuple[float, ...]:
        """h_i = (upper_i - p_i)(p_i - lower_i) per axis (units of p squared); > 0 strictly inside."""
        return tuple((hi - float(x)) * (float(x) - lo) for x, lo, hi in zip(p, self.lower, self.upper, strict=False))

    def face_distances(self, p) -> tuple[float, ...]:
        """Signed distances to each face, ordered (upper_0 - p_0, p_0 - lower_0, upper_1 - p_1, ...)."""
        out = []
        for x, lo, hi in zip(p, self.lower, self.upper, strict=False):
            out.append(hi - float(x))
            out.append(float(x) - lo)
        return tuple(out)


@dataclass(frozen=True)
class VelocityLimit:
    """One-sided limit ``p_dot[axis] <= v_max`` (rad/s or m/s); h = v_max - J_v qdot, eq. (30)."""

    v_max: float
    axis: int = 0

    kind = "velocity"

    def __post_init__(self) -> None:
        if not (math.isfinite(float(self.v_max)) and float(self.v_max) > 0.0):
            raise InvalidParameterError(f"VelocityLimit.v_max: got {self.v_max!r}; expected a finite value > 0.")
        if int(self.axis) < 0:
            raise InvalidParameterError(f"VelocityLimit.axis: got {self.axis!r}; expected an index >= 0.")


Constraint = PositionLimits | VelocityLimit
