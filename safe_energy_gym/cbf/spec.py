"""What a safety filter is told about a robot: kinematics, constraint, inertia range, timing, limits.

Never the true masses (DESIGN.md section 2). Envs declare one as ``env.unwrapped.safety_spec``; for a
foreign robot build it by hand.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from .._validate import check_mass_range, check_positive
from ..errors import InvalidParameterError
from .constraints import PositionLimits, VelocityLimit


@dataclass(frozen=True)
class SafetySpec:
    """Everything the filter may know.

    model: a kinematic model (``Pendulum`` or ``TwoLinkArm``; any object with the same methods).
    constraint: :class:`PositionLimits` or :class:`VelocityLimit` on ``model.task_point``.
    mass_range: (m_min, m_max) in kg covered by the guarantee (each link independently).
    tick_dt: actuator period in s (torque held constant over a tick, zero-order hold).
    u_max: actuator limit per joint in N m (|u_i| <= u_max[i]).
    nominal_masses: rough nominal masses (kg) for D-hat of Corollary 2 and the model-based baseline.
    workspace: optional :class:`PositionLimits` the robot is meant to stay in even when the constraint
      is a velocity limit (the sampled-data arm filter needs it: outside a well-conditioned workspace
      the end-effector velocity is not controllable by bounded torques).
    """

    model: object
    constraint: PositionLimits | VelocityLimit
    mass_range: tuple[float, float] = (0.1, 10.0)
    tick_dt: float = 1e-3
    u_max: tuple[float, ...] = (200.0,)
    nominal_masses: tuple[float, ...] = (1.0,)
    workspace: PositionLimits | None = None

    def __post_init__(self) -> None:
        object.__setattr__(self, "mass_range", check_mass_range(self.mass_range))
        check_positive(self.tick_dt, "SafetySpec.tick_dt")
        n = int(getattr(self.model, "n", 0))
        u_max = tuple(float(v) for v in self.u_max)
        if len(u_max) != n or any(not math.isfinite(v) or v <= 0 for v in u_max):
            raise InvalidParameterError(
                f"SafetySpec.u_max: got {self.u_max!r}; expected {n} finite positive torques (N m), one per joint."
            )
        object.__setattr__(self, "u_max", u_max)
        nm = tuple(check_positive(v, "SafetySpec.nominal_masses") for v in self.nominal_masses)
        if len(nm) != int(getattr(self.model, "n_masses", len(nm))):
            raise InvalidParameterError(
                f"SafetySpec.nominal_masses: got {self.nominal_masses!r}; expected one mass per link "
                f"({self.model.n_masses})."
            )
        object.__setattr__(self, "nominal_masses", nm)
        if not isinstance(self.constraint, (PositionLimits, VelocityLimit)):
            raise InvalidParameterError(
                f"SafetySpec.constraint: got {type(self.constraint).__name__}; expected PositionLimits or VelocityLimit."
            )

    @property
    def n(self) -> int:
        return int(self.model.n)
