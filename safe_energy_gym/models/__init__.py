"""Robot models (pure math: numpy and math only)."""

from .arm import TwoLinkArm
from .bounds import (
    PAPER_ARM_POSITION,
    PAPER_ARM_VELOCITY,
    PAPER_PENDULUM,
    InertiaBounds,
    arm_bounds,
    pendulum_bounds,
)
from .pendulum import Pendulum

__all__ = [
    "PAPER_ARM_POSITION",
    "PAPER_ARM_VELOCITY",
    "PAPER_PENDULUM",
    "InertiaBounds",
    "Pendulum",
    "TwoLinkArm",
    "arm_bounds",
    "pendulum_bounds",
]
