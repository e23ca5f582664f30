"""Gymnasium environments: the paper's pendulum and 2-link arm, and an n-link planar chain, with unknown
masses (DESIGN.md section 4), each also as a native vector env (:mod:`.vector`)."""

from .arm_reach import ArmReachEnv, ik
from .base import RobotEnv
from .chain_reach import ChainReachEnv
from .pendulum import PendulumEnv
from .registration import ARM_ID, CHAIN_ID, MAX_EPISODE_STEPS, PENDULUM_ID, register_envs
from .vector import ArmReachVectorEnv, ChainReachVectorEnv, PendulumVectorEnv, RobotVectorEnv

__all__ = [
    "ARM_ID",
    "CHAIN_ID",
    "MAX_EPISODE_STEPS",
    "PENDULUM_ID",
    "ArmReachEnv",
    "ArmReachVectorEnv",
    "ChainReachEnv",
    "ChainReachVectorEnv",
    "PendulumEnv",
    "PendulumVectorEnv",
    "RobotEnv",
    "RobotVectorEnv",
    "ik",
    "register_envs",
]
