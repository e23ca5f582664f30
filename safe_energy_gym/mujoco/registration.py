"""Env ids of the MuJoCo adapter (string entry points; importing this module needs gymnasium only)."""

from __future__ import annotations

import gymnasium as gym

ARM_ID = "safe_energy_gym/MujocoArmReach-v0"
REACHER_ID = "safe_energy_gym/MujocoReacher-v5"
REACHER_LOW_ID = "safe_energy_gym/MujocoReacherLowArmature-v5"

#: id -> (entry point, max_episode_steps); each also gets ``Safe<Name>`` (:mod:`safe_energy_gym.safe_envs`)
MUJOCO_IDS = {
    ARM_ID: ("safe_energy_gym.mujoco.arm_reach:MujocoArmReachEnv", 200),
    REACHER_ID: ("safe_energy_gym.mujoco.reacher:make_reacher", 50),
    REACHER_LOW_ID: ("safe_energy_gym.mujoco.reacher:make_reacher_low_armature", 50),
}


def register_mujoco_envs() -> None:
    """Register the MuJoCo ids and their ``Safe...`` twins (idempotent; ``gym.make`` of one needs the
    ``[mujoco]`` extra)."""
    for env_id, (entry_point, steps) in MUJOCO_IDS.items():
        if env_id not in gym.registry:
            gym.register(id=env_id, entry_point=entry_point, max_episode_steps=steps, disable_env_checker=True)
    from ..safe_envs import register_safe_envs

    register_safe_envs(tuple(MUJOCO_IDS))


__all__ = ["ARM_ID", "MUJOCO_IDS", "REACHER_ID", "REACHER_LOW_ID", "register_mujoco_envs"]
