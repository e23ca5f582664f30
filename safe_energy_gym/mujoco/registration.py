"""Env ids of the MuJoCo adapter (string entry points; importing this module needs gymnasium only)."""

from __future__ import annotations

import gymnasium as gym

ARM_ID = "safe_energy_gym/MujocoArmReach-v0"
SAFE_ARM_ID = "safe_energy_gym/SafeMujocoArmReach-v0"
REACHER_ID = "safe_energy_gym/MujocoReacher-v5"
SAFE_REACHER_ID = "safe_energy_gym/SafeMujocoReacher-v5"
REACHER_LOW_ID = "safe_energy_gym/MujocoReacherLowArmature-v5"
SAFE_REACHER_LOW_ID = "safe_energy_gym/SafeMujocoReacherLowArmature-v5"

#: id -> (entry point, kwargs, max_episode_steps)
MUJOCO_IDS = {
    ARM_ID: ("safe_energy_gym.mujoco.arm_reach:MujocoArmReachEnv", {}, 200),
    SAFE_ARM_ID: ("safe_energy_gym.mujoco.arm_reach:make_safe_arm_reach", {}, 200),
    REACHER_ID: ("safe_energy_gym.mujoco.reacher:make_reacher", {}, 50),
    SAFE_REACHER_ID: ("safe_energy_gym.mujoco.reacher:make_safe_reacher", {}, 50),
    REACHER_LOW_ID: ("safe_energy_gym.mujoco.reacher:make_reacher", {"variant": "low-armature"}, 50),
    SAFE_REACHER_LOW_ID: ("safe_energy_gym.mujoco.reacher:make_safe_reacher", {"variant": "low-armature"}, 50),
}


def register_mujoco_envs() -> None:
    """Register the MuJoCo ids (idempotent; ``gym.make`` of one needs the ``[mujoco]`` extra)."""
    for env_id, (entry_point, kwargs, steps) in MUJOCO_IDS.items():
        if env_id not in gym.registry:
            gym.register(id=env_id, entry_point=entry_point, kwargs=dict(kwargs), max_episode_steps=steps,
                         disable_env_checker=True)


__all__ = ["MUJOCO_IDS", "register_mujoco_envs"]
