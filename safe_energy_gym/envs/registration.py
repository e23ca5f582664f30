"""Registration of the env ids, in one place, with string entry points (importing gymnasium only)."""

from __future__ import annotations

import gymnasium as gym

PENDULUM_ID = "safe_energy_gym/Pendulum-v0"
ARM_ID = "safe_energy_gym/ArmReach-v0"
CHAIN_ID = "safe_energy_gym/ChainReach-v0"
#: 200 agent steps = 4 s at the default agent_hz = 50.
MAX_EPISODE_STEPS = 200

_ENTRY_POINTS = {
    PENDULUM_ID: "safe_energy_gym.envs.pendulum:PendulumEnv",
    ARM_ID: "safe_energy_gym.envs.arm_reach:ArmReachEnv",
    CHAIN_ID: "safe_energy_gym.envs.chain_reach:ChainReachEnv",
}

#: native vector envs (``gym.make_vec(id, num_envs=N, vectorization_mode="vector_entry_point")``, .vector)
VECTOR_ENTRY_POINTS = {
    PENDULUM_ID: "safe_energy_gym.envs.vector:PendulumVectorEnv",
    ARM_ID: "safe_energy_gym.envs.vector:ArmReachVectorEnv",
    CHAIN_ID: "safe_energy_gym.envs.vector:ChainReachVectorEnv",
}


#: Gymnasium's PassiveEnvChecker is off for these ids: it marks its first reset as done before calling
#: the env, so a first ``reset`` that raises (e.g. ``options={"mass": 0}``) leaves a ``gym.make`` env
#: unusable (the next step raises TypeError inside the checker). The envs pass the full
#: ``gymnasium.utils.env_checker.check_env`` in the test suite instead; ``gym.make(id,
#: disable_env_checker=False)`` still adds the passive checker.
DISABLE_ENV_CHECKER = True


def register_envs() -> None:
    """Register ``safe_energy_gym/Pendulum-v0``, ``safe_energy_gym/ArmReach-v0`` and
    ``safe_energy_gym/ChainReach-v0`` (n-link planar chain; idempotent), each with its native vector env
    as ``vector_entry_point``."""
    for env_id, entry_point in _ENTRY_POINTS.items():
        if env_id not in gym.registry:
            gym.register(id=env_id, entry_point=entry_point, max_episode_steps=MAX_EPISODE_STEPS,
                         disable_env_checker=DISABLE_ENV_CHECKER, vector_entry_point=VECTOR_ENTRY_POINTS[env_id])
    from ..safe_envs import register_safe_envs

    register_safe_envs()  # safe_energy_gym/Safe<Name>-v0: each env with the safety filter built in
    from ..mujoco.registration import register_mujoco_envs

    register_mujoco_envs()  # safe_energy_gym/MujocoArmReach-v0 and the protected Reacher-v5 ids (extra [mujoco])
