"""Kinematic constraints the filter enforces, declared by an env or by a user for their own robot.

Both act on the model's task coordinate p = phi(q) (``model.task_point``): theta for the pendulum, the
end effector (x_e, y_e) of (66) for the arm; p_dot = J(q) qdot, p_ddot = J qddot + J_dot qdot.

- :class:`PositionLimits`: lower_i <= p_i <= upper_i. Each axis gives the paper's quadratic
  h_i(q) = (upper_i - p_i)(p_i - lower_i) (the pendulum's (pi/2)^2 - theta^2 after (59), the box (67)),
  composed as h = prod_i h_i (67) for the paper's single barrier.
- :class:`VelocityLimit`: p_dot_i <= v_max, i.e. h = v_d - J_v(q) qdot with J_v the i-th row of J
  (eq. (30); (29) for the pendulum, (72) for the arm).

Joint space (the sampled-data filter, :mod:`safe_energy_gym.cbf.sampled`):

- :class:`JointLimits`: lower_j <= q_j <= upper_j (rad), one pair per joint (+-inf: no limit);
- :class:`JointVelocityLimits`: |qdot_j| <= v_max_j (rad/s), one per joint (inf: no limit).

``SafetySpec.constraint`` is one of these or a tuple of several (e.g. joint limits and a task box).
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


def _floats(value, name: str, expected: str) -> tuple[float, ...]:
    try:
        if isinstance(value, (int, float)):
            return (float(value),)
        return tuple(float(v) for v in value)
    except (TypeError, ValueError) as exc:
        raise InvalidParameterError(f"{name}: got {value!r}; expected {expected}.") from exc


@dataclass(frozen=True)
class JointLimits:
    """Joint-space box ``lower[j] <= q_j <= upper[j]`` (rad), one pair per joint; -inf / inf: no limit."""

    lower: tuple[float, ...]
    upper: tuple[float, ...]

    kind = "joint-position"

    def __post_init__(self) -> None:
        expected = "one lower and one upper joint angle (rad) per joint, e.g. JointLimits((-2, -2), (2, 2))"
        lo = _floats(self.lower, "JointLimits.lower", expected)
        hi = _floats(self.upper, "JointLimits.upper", expected)
        if len(lo) != len(hi) or not lo:
            raise InvalidParameterError(
                f"JointLimits: got lower={self.lower!r}, upper={self.upper!r}; expected two equal-length sequences "
                "(one entry per joint)."
            )
        if any(math.isnan(a) or math.isnan(b) or not a < b or a == math.inf or b == -math.inf
               for a, b in zip(lo, hi, strict=True)):
            raise InvalidParameterError(
                f"JointLimits: got lower={lo}, upper={hi}; expected lower < upper on every joint (+-inf for none)."
            )
        object.__setattr__(self, "lower", lo)
        object.__setattr__(self, "upper", hi)

    @property
    def dim(self) -> int:
        return len(self.lower)


@dataclass(frozen=True)
class JointVelocityLimits:
    """``|qdot_j| <= v_max[j]`` (rad/s): a scalar (every joint) or one per joint; inf: no limit on that joint."""

    v_max: tuple[float, ...] | float

    kind = "joint-velocity"

    def __post_init__(self) -> None:
        v = _floats(self.v_max, "JointVelocityLimits.v_max", "a speed limit in rad/s > 0, or one per joint")
        if not v or any(not (x > 0.0) for x in v):
            raise InvalidParameterError(
                f"JointVelocityLimits.v_max: got {self.v_max!r}; expected speeds > 0 in rad/s (inf for no limit)."
            )
        object.__setattr__(self, "v_max", v)

    def per_joint(self, n: int) -> tuple[float, ...]:
        """v_max for each of n joints (a single value is broadcast)."""
        return self.v_max * n if len(self.v_max) == 1 else self.v_max


Constraint = PositionLimits | VelocityLimit | JointLimits | JointVelocityLimits
CONSTRAINT_TYPES = (PositionLimits, VelocityLimit, JointLimits, JointVelocityLimits)
