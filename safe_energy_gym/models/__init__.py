"""Robot models (pure math: numpy and math only) behind the robot-model protocol (:mod:`.protocol`)."""

from .arm import TwoLinkArm
from .bounds import (
    PAPER_ARM_POSITION,
    PAPER_ARM_VELOCITY,
    PAPER_PENDULUM,
    InertiaBounds,
    arm_bounds,
    pendulum_bounds,
)
from .chain import PlanarChain
from .interval import Interval
from .pendulum import Pendulum
from .protocol import EnclosableModel, Enclosure, RobotModel, check_model

__all__ = [
    "EnclosableModel",
    "Enclosure",
    "Interval",
    "PlanarChain",
    "RobotModel",
    "check_model",
    "PAPER_ARM_POSITION",
    "PAPER_ARM_VELOCITY",
    "PAPER_PENDULUM",
    "InertiaBounds",
    "Pendulum",
    "TwoLinkArm",
    "arm_bounds",
    "pendulum_bounds",
]
