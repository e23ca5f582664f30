"""safe_energy_gym: model-free energy-based CBF safety filters for RL on robots with unknown masses.

Importing the package registers the env ids ``safe_energy_gym/Pendulum-v0``,
``safe_energy_gym/ArmReach-v0``, ``safe_energy_gym/ChainReach-v0`` (and the MuJoCo ids when mujoco is
installed), each also as ``safe_energy_gym/Safe<Name>-v0`` with the safety filter and an episode-cost
tally (:class:`EpisodeCostWrapper`) built in.

    import gymnasium as gym, safe_energy_gym
    from safe_energy_gym import EnergyCBFSafetyWrapper
    env = EnergyCBFSafetyWrapper(gym.make("safe_energy_gym/Pendulum-v0"))
"""

from .cbf import (
    JointLimits,
    JointVelocityLimits,
    PositionLimits,
    SafetyFilter,
    SafetySpec,
    VelocityLimit,
    make_filter,
)
from .envs import register_envs
from .episode_cost import EPISODE_INFO_KEYS, EpisodeCostWrapper
from .errors import SafeEnergyGymError
from .models import InertiaBounds, Pendulum, PlanarChain, RobotModel, TwoLinkArm, arm_bounds, pendulum_bounds
from .wrappers import (
    EnergyCBFSafetyWrapper,
    ModelBasedCBFSafetyWrapper,
    VectorEnergyCBFSafetyWrapper,
    VectorEpisodeCostWrapper,
)

__version__ = "0.1.0"

register_envs()

__all__ = [
    "EPISODE_INFO_KEYS",
    "EnergyCBFSafetyWrapper",
    "EpisodeCostWrapper",
    "InertiaBounds",
    "JointLimits",
    "JointVelocityLimits",
    "ModelBasedCBFSafetyWrapper",
    "Pendulum",
    "PlanarChain",
    "PositionLimits",
    "RobotModel",
    "SafeEnergyGymError",
    "SafetyFilter",
    "SafetySpec",
    "TwoLinkArm",
    "VectorEnergyCBFSafetyWrapper",
    "VectorEpisodeCostWrapper",
    "VelocityLimit",
    "__version__",
    "arm_bounds",
    "make_filter",
    "pendulum_bounds",
    "register_envs",
]
