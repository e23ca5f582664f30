"""MuJoCo adapter (extra ``[mujoco]``): the only package of safe_energy_gym that imports ``mujoco``.

- :class:`MujocoRobot` (:mod:`.robot`): the robot-model protocol from an ``MjModel`` (joints, a task site or
  body, scaled body groups), exact to rounding against MuJoCo's own mass matrix and bias;
- :class:`MujocoSafetySpec` (:mod:`.spec`): ``MujocoSafetySpec.from_env(env, joints=..., site=..., limits=...,
  scaled_bodies=..., scale_range=(0.1, 10))`` builds the spec and installs the per-physics-step hook
  (:mod:`.hook`) on a Gymnasium MuJoCo env, so that ``EnergyCBFSafetyWrapper(env, spec=spec)`` filters
  every one of its ``frame_skip`` physics steps, with per-episode mass randomisation and costs;
- :func:`register_mujoco_envs` (:mod:`.registration`, importable without MuJoCo): the env ids.

The names are imported lazily: ``import safe_energy_gym.mujoco`` works without MuJoCo; using a name
without it raises ImportError naming ``pip install "safe-energy-gym[mujoco]"``.
"""

from __future__ import annotations

from .registration import register_mujoco_envs

_LAZY = {
    "MujocoRobot": ".robot", "scale_model": ".robot", "MujocoSafetySpec": ".spec", "PolicyView": ".hook",
    "install_hook": ".hook", "MujocoArmReachEnv": ".arm_reach", "make_reacher": ".reacher",
}


def require_mujoco():
    """Import and return ``mujoco``, or raise ImportError naming the extra."""
    try:
        import mujoco
    except ImportError as exc:  # pragma: no cover - depends on the install
        raise ImportError(
            "safe_energy_gym.mujoco needs MuJoCo: pip install \"safe-energy-gym[mujoco]\" "
            "(mujoco>=3.1, gymnasium[mujoco])."
        ) from exc
    return mujoco


def __getattr__(name: str):
    if name in _LAZY:
        require_mujoco()
        import importlib

        return getattr(importlib.import_module(_LAZY[name], __name__), name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


__all__ = ["MujocoArmReachEnv", "MujocoRobot", "MujocoSafetySpec", "PolicyView", "install_hook", "make_reacher",
           "register_mujoco_envs", "require_mujoco", "scale_model"]
