"""The envs follow Gymnasium's and SB3's API, register cleanly and validate their constructor."""

from __future__ import annotations

import math
import warnings

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env
from stable_baselines3.common.env_checker import check_env as sb3_check_env

import safe_energy_gym
from safe_energy_gym.cbf.constraints import PositionLimits, VelocityLimit
from safe_energy_gym.cbf.spec import SafetySpec
from safe_energy_gym.envs import ARM_ID, PENDULUM_ID, ArmReachEnv, PendulumEnv, RobotEnv, register_envs
from safe_energy_gym.errors import InvalidParameterError
from safe_energy_gym.models import Pendulum, TwoLinkArm

ENV_IDS = (PENDULUM_ID, ARM_ID)
CONSTRAINTS = ("position", "velocity")


@pytest.mark.parametrize("env_id", ENV_IDS)
@pytest.mark.parametrize("constraint", CONSTRAINTS)
def test_gymnasium_check_env_passes_without_warnings(env_id, constraint):
    env = gym.make(env_id, constraint=constraint)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        check_env(env.unwrapped)
    env.close()


@pytest.mark.parametrize("env_id", ENV_IDS)
@pytest.mark.parametrize("constraint", CONSTRAINTS)
def test_sb3_check_env_passes_without_warnings(env_id, constraint):
    env = gym.make(env_id, constraint=constraint)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        sb3_check_env(env.unwrapped)
    env.close()


@pytest.mark.parametrize("env_id", ENV_IDS)
def test_make_reset_step_emit_no_warnings(env_id):
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        env = gym.make(env_id, render_mode="rgb_array")
        env.reset(seed=0)
        env.step(env.action_space.sample())
        env.render()
        env.close()


def test_register_envs_is_idempotent_and_import_registers_both_ids():
    assert PENDULUM_ID in gym.registry and ARM_ID in gym.registry
    before = dict(gym.registry)
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # re-registering would warn
        register_envs()
        register_envs()
    assert dict(gym.registry) == before
    assert gym.registry[PENDULUM_ID].entry_point == "safe_energy_gym.envs.pendulum:PendulumEnv"
    assert gym.registry[ARM_ID].entry_point == "safe_energy_gym.envs.arm_reach:ArmReachEnv"
    assert safe_energy_gym.__version__


@pytest.mark.parametrize("env_id", ENV_IDS)
def test_episodes_truncate_after_200_steps(env_id):
    env = gym.make(env_id, gravity=0.0)
    env.reset(seed=0)
    zero = np.zeros(env.action_space.shape, dtype=np.float32)
    for t in range(200):
        _, _, terminated, truncated, _ = env.step(zero)
        assert not terminated
        assert truncated == (t == 199)
    assert env.spec.max_episode_steps == 200


@pytest.mark.parametrize("env_id", ENV_IDS)
def test_env_classes_share_the_robot_base(env_id):
    env = gym.make(env_id)
    assert isinstance(env.unwrapped, RobotEnv)
    assert isinstance(env.unwrapped.safety_spec, SafetySpec)


def test_pendulum_declares_the_paper_constraints_and_actuator():
    env = PendulumEnv(constraint="position")
    spec = env.safety_spec
    assert isinstance(env.model, Pendulum) and spec.model is env.model
    assert spec.constraint == PositionLimits((-math.pi / 2,), (math.pi / 2,))
    assert spec.tick_dt == pytest.approx(1e-3) and spec.u_max == (200.0,) and spec.nominal_masses == (1.0,)
    assert spec.mass_range == (0.1, 10.0)
    assert env.u_agent == (120.0,) and env.ticks_per_step == 20
    assert PendulumEnv(constraint="velocity").safety_spec.constraint == VelocityLimit(0.65, axis=0)


def test_arm_declares_the_box_and_velocity_limit_and_actuator():
    env = ArmReachEnv(constraint="position", tick_hz=2000, agent_hz=100, mass_range=(0.5, 2.0))
    spec = env.safety_spec
    assert isinstance(env.model, TwoLinkArm)
    assert spec.constraint == PositionLimits((-0.4, 0.8), (0.4, 1.6))
    assert spec.u_max == (1000.0, 1000.0) and spec.nominal_masses == (1.0, 1.0)
    assert spec.tick_dt == pytest.approx(5e-4) and spec.mass_range == (0.5, 2.0)
    assert env.u_agent == (400.0, 400.0) and env.ticks_per_step == 20
    assert env.metadata["render_fps"] == 100 and ArmReachEnv.metadata["render_fps"] == 50
    assert ArmReachEnv(constraint="velocity").safety_spec.constraint == VelocityLimit(0.5, axis=0)


def test_actuator_kwargs_reach_the_spec():
    env = ArmReachEnv(u_agent=(100.0, 50.0), u_max=300.0)
    assert env.u_agent == (100.0, 50.0)
    assert env.safety_spec.u_max == (300.0, 300.0)


@pytest.mark.parametrize(
    "kwargs, fragment",
    [
        ({"constraint": "torque"}, "'position', 'velocity'"),
        ({"constraint": None}, "'position', 'velocity'"),
        ({"render_mode": "ansi"}, "'rgb_array', 'human'"),
        ({"tick_hz": 1001}, "multiple of agent_hz"),
        ({"agent_hz": 0}, "agent_hz"),
        ({"agent_hz": 2.5}, "agent_hz"),
        ({"physics_substeps": 0}, "physics_substeps"),
        ({"mass_range": (0.0, 1.0)}, "mass_range"),
        ({"mass_range": (2.0, 1.0)}, "mass_range"),
        ({"u_max": -1.0}, "u_max"),
        ({"u_agent": (1.0, 2.0, 3.0)}, "u_agent"),
        ({"u_agent": float("nan")}, "u_agent"),
        ({"gravity": -9.81}, "gravity"),
    ],
)
@pytest.mark.parametrize("env_id", ENV_IDS)
def test_bad_constructor_args_raise_naming_the_valid_choices(env_id, kwargs, fragment):
    with pytest.raises(InvalidParameterError, match=fragment) as info, warnings.catch_warnings():
        warnings.simplefilter("ignore")  # gym.make itself warns about an undeclared render_mode
        gym.make(env_id, **kwargs)
    assert isinstance(info.value, ValueError)
