"""safe_energy_gym: model-free energy-based CBF safety filters for RL on robots with unknown masses.

Importing the package registers the env ids ``safe_energy_gym/Pendulum-v0`` and
``safe_energy_gym/ArmReach-v0``.

    import gymnasium as gym, safe_energy_gym
    from safe_energy_gym import EnergyCBFSafetyWrapper
    env = EnergyCBFSafetyWrapper(gym.make("safe_energy_gym/Pendulum-v0"))
"""

from .cbf import PositionLimits, SafetyFilter, SafetySpec, VelocityLimit, make_filter
from .envs import register_envs
from .errors import SafeEnergyGymError
from .models import InertiaBounds, Pendulum, TwoLinkArm, arm_bounds, pendulum_bounds
from .wrappers import EnergyCBFSafetyWrapper, ModelBasedCBFSafetyWrapper

__version__ = "0.1.0"

register_envs()

__all__ = [
    "EnergyCBFSafetyWrapper",
    "InertiaBounds",
    "ModelBasedCBFSafetyWrapper",
    "Pendulum",
    "PositionLimits",
    "SafeEnergyGymError",
    "SafetyFilter",
    "SafetySpec",
    "TwoLinkArm",
    "VelocityLimit",
    "__version__",
    "arm_bounds",
    "make_filter",
    "pendulum_bounds",
    "register_envs",
]
