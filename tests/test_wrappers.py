"""EnergyCBFSafetyWrapper: env-checker compliance, the info it adds, foreign envs, and bad input."""

from __future__ import annotations

import warnings

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env as gym_check_env
from plants import Plant

import safe_energy_gym  # noqa: F401
from safe_energy_gym import EnergyCBFSafetyWrapper, ModelBasedCBFSafetyWrapper
from safe_energy_gym.cbf import PositionLimits, SafetySpec
from safe_energy_gym.errors import GuaranteeWarning, InvalidParameterError, SafeEnergyGymError
from safe_energy_gym.models import Pendulum
from safe_energy_gym.wrappers import FilteredOncePerStepWarning

IDS = ["safe_energy_gym/Pendulum-v0", "safe_energy_gym/ArmReach-v0"]
SAFETY_KEYS = {"intervened", "u_agent", "u_applied", "certified", "solver", "fallbacks"}


@pytest.mark.parametrize("backend", ["closed-form", "osqp"])
@pytest.mark.parametrize("formulation", ["sampled", "paper", "model-based"])
@pytest.mark.parametrize("constraint", ["position", "velocity"])
@pytest.mark.parametrize("env_id", IDS)
def test_wrapped_envs_pass_gymnasium_and_sb3_env_checkers(env_id, constraint, formulation, backend):
    """Every env x constraint x formulation x backend: check_env's determinism checks include the OSQP
    backend (its warm start is reset with the episode)."""
    sb3_checker = pytest.importorskip("stable_baselines3.common.env_checker")
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        # the checker always notes that a wrapped env is not its unwrapped self: that is the point here
        warnings.filterwarnings("ignore", message=".*different from the unwrapped version")
        # a filter configuration outside its proof warns once (tested in tests/reliability): not an API issue
        warnings.filterwarnings("ignore", category=GuaranteeWarning)
        kw = dict(formulation=formulation, backend=backend)
        env = EnergyCBFSafetyWrapper(gym.make(env_id, constraint=constraint), **kw)
        gym_check_env(env, skip_render_check=True)
        sb3_checker.check_env(EnergyCBFSafetyWrapper(gym.make(env_id, constraint=constraint), **kw), warn=True)


@pytest.mark.parametrize("formulation", ["sampled", "paper", "model-based"])
@pytest.mark.parametrize("env_id", IDS)
def test_every_step_reports_the_safety_info(env_id, formulation):
    env = EnergyCBFSafetyWrapper(gym.make(env_id), formulation=formulation)
    env.reset(seed=0)
    for _ in range(3):
        _, _, _, _, info = env.step(env.action_space.sample())
        s = info["safety"]
        assert SAFETY_KEYS <= set(s)
        assert s["solver"] == "closed-form" and s["formulation"] == formulation
        assert s["u_applied"].shape == s["u_agent"].shape == env.action_space.shape
        assert isinstance(s["certified"], bool) and isinstance(s["intervened"], bool)
        assert {"cost", "h_min", "mass"} <= set(info)


def test_filtered_agent_torque_is_the_scaled_clipped_action():
    env = EnergyCBFSafetyWrapper(gym.make("safe_energy_gym/Pendulum-v0"))
    env.reset(seed=0, options={"state": ([0.0], [0.0])})
    _, _, _, _, info = env.step(np.array([2.0], dtype=np.float32))  # clipped to 1
    assert info["safety"]["u_agent"][0] == pytest.approx(env.unwrapped.u_agent[0])


def test_wrapper_uses_the_filter_hook_at_every_tick():
    env = EnergyCBFSafetyWrapper(gym.make("safe_energy_gym/Pendulum-v0"))
    env.reset(seed=0)
    env.step(env.action_space.sample())
    assert env.unwrapped.torque_filter is env.filter
    st = env.filter.pop_stats()
    assert st.ticks == 0  # popped by the wrapper after the step
    env.step(env.action_space.sample())
    assert env.filter.stats.ticks == 0
    env.close()
    assert env.unwrapped.torque_filter is None


def test_same_seed_gives_the_same_filtered_trajectory_bit_for_bit():
    def rollout():
        env = EnergyCBFSafetyWrapper(gym.make("safe_energy_gym/ArmReach-v0"))
        env.reset(seed=3)
        env.action_space.seed(3)
        out = []
        for _ in range(15):
            obs, r, *_ = env.step(env.action_space.sample())
            out.append(np.concatenate([obs, [r]]))
        return np.array(out)

    assert np.array_equal(rollout(), rollout())


def test_model_based_wrapper_is_the_nominal_mass_baseline():
    env = ModelBasedCBFSafetyWrapper(gym.make("safe_energy_gym/Pendulum-v0"))
    assert env.formulation == "model-based"
    env.reset(seed=0)
    _, _, _, _, info = env.step(env.action_space.sample())
    assert info["safety"]["formulation"] == "model-based"


def ForeignPendulum():
    """The shared hook-less pendulum plant (tests/plants.py), starting at theta = 0.5 rad."""
    return Plant(theta0=0.5)


def test_foreign_env_is_filtered_once_per_step_with_a_warning_and_stays_safe():
    spec = SafetySpec(Pendulum(), PositionLimits((-np.pi / 2,), (np.pi / 2,)), (0.1, 10.0), 1e-3, (200.0,), (1.0,))
    with pytest.warns(FilteredOncePerStepWarning):
        env = EnergyCBFSafetyWrapper(ForeignPendulum(), spec=spec, read_state=lambda e: ([e.unwrapped.th], [e.unwrapped.om]))
    env.reset(seed=0)
    hs = []
    for _ in range(3000):
        _, _, _, _, info = env.step(np.array([150.0]))
        hs.append(info["h"])
        assert set(info["safety"]) >= SAFETY_KEYS
    assert min(hs) > 0.0
    assert max(hs) - min(hs) > 2.0  # it was pushed right up to the limit, not held far from it


def test_foreign_env_without_state_reader_is_a_clear_error():
    spec = SafetySpec(Pendulum(), PositionLimits((-1.0,), (1.0,)), (0.1, 10.0), 1e-3, (200.0,), (1.0,))
    with pytest.raises(InvalidParameterError, match="read_state"):
        EnergyCBFSafetyWrapper(ForeignPendulum(), spec=spec)
    with pytest.raises(InvalidParameterError, match="safety_spec"):
        EnergyCBFSafetyWrapper(ForeignPendulum())


@pytest.mark.parametrize("kwargs,match", [
    ({"backend": "cvxpy"}, "backend"),
    ({"formulation": "magic"}, "formulation"),
])
def test_bad_wrapper_arguments_raise_errors_naming_the_choices(kwargs, match):
    with pytest.raises(SafeEnergyGymError, match=match):
        EnergyCBFSafetyWrapper(gym.make("safe_energy_gym/Pendulum-v0"), **kwargs)


@pytest.mark.parametrize("bad", [np.array([np.nan], np.float32), np.array([np.inf], np.float32),
                                 np.zeros(3, np.float32), np.array(["a"])])
def test_bad_actions_through_the_wrapper_raise_value_error(bad):
    env = EnergyCBFSafetyWrapper(gym.make("safe_energy_gym/Pendulum-v0"))
    env.reset(seed=0)
    with pytest.raises(ValueError):
        env.step(bad)
