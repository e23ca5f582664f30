"""Gymnasium environments: the paper's pendulum and 2-link arm with unknown masses (DESIGN.md section 4)."""

from .arm_reach import ArmReachEnv, ik
from .base import RobotEnv
from .pendulum import PendulumEnv
from .registration import ARM_ID, MAX_EPISODE_STEPS, PENDULUM_ID, register_envs

__all__ = [
    "ARM_ID",
    "MAX_EPISODE_STEPS",
    "PENDULUM_ID",
    "ArmReachEnv",
    "PendulumEnv",
    "RobotEnv",
    "ik",
    "register_envs",
]
