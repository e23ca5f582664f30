"""Registration of the env ids, in one place, with string entry points (importing gymnasium only)."""

from __future__ import annotations

import gymnasium as gym

PENDULUM_ID = "safe_energy_gym/Pendulum-v0"
ARM_ID = "safe_energy_gym/ArmReach-v0"
#: 200 agent steps = 4 s at the default agent_hz = 50.
MAX_EPISODE_STEPS = 200

_ENTRY_POINTS = {
    PENDULUM_ID: "safe_energy_gym.envs.pendulum:PendulumEnv",
    ARM_ID: "safe_energy_gym.envs.arm_reach:ArmReachEnv",
}


def register_envs() -> None:
    """Register ``safe_energy_gym/Pendulum-v0`` and ``safe_energy_gym/ArmReach-v0`` (idempotent)."""
    for env_id, entry_point in _ENTRY_POINTS.items():
        if env_id not in gym.registry:
            gym.register(id=env_id, entry_point=entry_point, max_episode_steps=MAX_EPISODE_STEPS)
