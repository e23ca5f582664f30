"""The foreign-env path (``spec=`` + ``read_state=``): the filtered torque reaches the plant as computed
(issue 9, item 8)."""

from __future__ import annotations

import warnings

import gymnasium as gym
import numpy as np
import pytest
from plants import Plant

from safe_energy_gym import EnergyCBFSafetyWrapper
from safe_energy_gym.cbf import PositionLimits, SafetySpec
from safe_energy_gym.errors import InvalidInputError, InvalidParameterError
from safe_energy_gym.models import Pendulum

SPEC = SafetySpec(Pendulum(), PositionLimits((-np.pi / 2,), (np.pi / 2,)), (0.1, 10.0), 1e-3, (200.0,), (1.0,))


def _read(env):
    return [env.unwrapped.th], [env.unwrapped.om]


def _wrap(plant, **kw):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return EnergyCBFSafetyWrapper(plant, spec=SPEC, read_state=_read, **kw)


@pytest.mark.parametrize("space", [
    gym.spaces.Box(-200, 200, (1,), np.int64), gym.spaces.Box(0, 255, (1,), np.uint8), gym.spaces.Discrete(3),
    gym.spaces.Box(-200.0, 200.0, (2,), np.float64),
])
def test_non_float_or_misshaped_action_spaces_are_rejected(space):
    with pytest.raises(InvalidParameterError, match="float Box"):
        _wrap(Plant(space))


@pytest.mark.parametrize("high,scale", [(100.0, 1.0), (1.0, 100.0), (0.5, 200.0)])
def test_action_bounds_too_narrow_for_the_filters_brake_are_rejected(high, scale):
    """Before: the env clipped the filtered action silently (-1000 N m became -400)."""
    plant = Plant(gym.spaces.Box(-high, high, (1,), np.float64), scale=scale)
    with pytest.raises(InvalidParameterError, match="torque_scale"):
        _wrap(plant, torque_scale=scale)


def test_bounds_that_fit_are_accepted():
    _wrap(Plant(gym.spaces.Box(-1.0, 1.0, (1,), np.float32), scale=200.0), torque_scale=200.0)


@pytest.mark.parametrize("dtype", [np.int64, np.int32, np.uint8, np.float32, np.float64])
def test_integer_actions_reach_the_plant_as_the_filtered_float_torque(dtype):
    """Before: the filtered torque was cast to the action's dtype: integer actions truncated the brake
    to 0 and uint8 flipped its sign (754 violating steps). Pushing outward with integer actions now
    stays safe."""
    env = _wrap(Plant(gym.spaces.Box(-1.0, 1.0, (1,), np.float64), scale=200.0), torque_scale=200.0)
    env.reset(seed=0)
    costs = 0.0
    for _ in range(1500):
        _, _, _, _, info = env.step(np.array([1], dtype=dtype))  # full authority outward, as an integer
        costs += info["cost"]
    assert costs == 0.0 and abs(env.unwrapped.th) < np.pi / 2


def test_the_same_push_with_an_unfiltered_plant_violates():
    plant = Plant()
    plant.reset(seed=0)
    assert sum(plant.step(np.array([200.0]))[4]["cost"] for _ in range(1500)) > 0


@pytest.mark.parametrize("state", [([float("nan")], [0.0]), ([0.1], [float("inf")]), ([0.1, 0.2], [0.0])])
def test_read_state_returning_bad_values_raises_invalid_input(state):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        env = EnergyCBFSafetyWrapper(Plant(), spec=SPEC, read_state=lambda e: state)
    env.reset(seed=0)
    with pytest.raises(InvalidInputError, match="read_state"):
        env.step(np.array([0.0]))
