"""MuJoCo adapter (extra ``[mujoco]``): the only package of safe_energy_gym that imports ``mujoco``.

- :class:`MujocoRobot`: the robot-model protocol from an ``MjModel`` (joints, a task site, scaled body groups);
- :class:`MujocoSafetySpec`: ``MujocoSafetySpec.from_env(env, joints=..., site=..., limits=..., scaled_bodies=...,
  scale_range=(0.1, 10))`` builds the spec and installs the per-physics-step filter hook on a Gymnasium MuJoCo env,
  so that ``EnergyCBFSafetyWrapper(env, spec=spec)`` filters every one of its ``frame_skip`` physics steps;
- :func:`register_mujoco_envs`: ``safe_energy_gym/MujocoArmReach-v0`` and the protected Reacher ids.
"""

from __future__ import annotations

try:
    import mujoco  # noqa: F401
except ImportError as exc:  # pragma: no cover - depends on the install
    raise ImportError(
        "safe_energy_gym.mujoco needs MuJoCo: pip install \"safe-energy-gym[mujoco]\" (mujoco>=3.1, gymnasium[mujoco])."
    ) from exc

from .hook import PolicyView, install_hook
from .robot import MujocoRobot, scale_model
from .spec import MujocoSafetySpec

__all__ = ["MujocoRobot", "MujocoSafetySpec", "PolicyView", "install_hook", "scale_model"]
