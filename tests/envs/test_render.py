"""Rendering: rgb_array frames are non-constant uint8 images of the robot, limits and target."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

from safe_energy_gym.envs import ARM_ID, PENDULUM_ID
from safe_energy_gym.envs import render as R

ENV_IDS = (PENDULUM_ID, ARM_ID)


@pytest.mark.parametrize("env_id", ENV_IDS)
@pytest.mark.parametrize("constraint", ("position", "velocity"))
def test_rgb_array_render_is_a_non_constant_uint8_image(env_id, constraint):
    env = gym.make(env_id, constraint=constraint, render_mode="rgb_array")
    env.reset(seed=0)
    frame = env.render()
    assert frame.dtype == np.uint8 and frame.ndim == 3 and frame.shape[2] == 3
    assert frame.shape[:2] == (400, 400)
    assert frame.min() < 100 and frame.max() > 200 and len(np.unique(frame.reshape(-1, 3), axis=0)) > 20
    for _ in range(10):
        env.step(np.ones(env.action_space.shape, dtype=np.float32))
    assert not np.array_equal(env.render(), frame)  # the robot moved
    env.close()


@pytest.mark.parametrize("env_id", ENV_IDS)
def test_frames_show_the_limits_and_the_target(env_id):
    env = gym.make(env_id, render_mode="rgb_array")
    env.reset(seed=0, options={"target": 1.8 if env_id == PENDULUM_ID else (0.6, 0.6)})
    frame = env.render().reshape(-1, 3).astype(int)

    def has(color, tol=12):
        return np.any(np.all(np.abs(frame - np.array(color)) <= tol, axis=1))

    assert has(R.SAFE_FILL) and has(R.TARGET) and has(R.BLACK)
    assert has(R.LIMIT if env_id == PENDULUM_ID else R.SAFE_EDGE)


def test_render_without_a_mode_returns_none():
    env = gym.make(PENDULUM_ID)
    env.reset(seed=0)
    assert env.render() is None


@pytest.mark.parametrize("env_id", ENV_IDS)
def test_human_mode_opens_a_pygame_window_headless(env_id):
    pytest.importorskip("pygame")
    env = gym.make(env_id, render_mode="human")
    env.reset(seed=0)
    env.step(env.action_space.sample())
    assert env.render() is None
    env.close()
    env.close()  # closing twice is fine


def test_human_mode_without_pygame_names_the_install_command(monkeypatch):
    import importlib.util

    real = importlib.util.find_spec
    monkeypatch.setattr(importlib.util, "find_spec", lambda name, *a: None if name == "pygame" else real(name, *a))
    with pytest.raises(gym.error.DependencyNotInstalled, match="pip install pygame"):
        gym.make(PENDULUM_ID, render_mode="human")
