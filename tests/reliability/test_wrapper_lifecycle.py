"""Wrapper and env lifecycle: nothing a user does to the wrapper may switch the filter off while
``info["safety"]`` keeps reporting safety (issue 9, items 1, 2, 7, 10)."""

from __future__ import annotations

import itertools
import warnings

import gymnasium as gym
import numpy as np
import pytest

import safe_energy_gym  # noqa: F401  (registers the ids)
from safe_energy_gym import EnergyCBFSafetyWrapper
from safe_energy_gym.bench.policies import Outward
from safe_energy_gym.errors import GuaranteeWarning, SafeEnergyGymError, WrapperClosedError

IDS = ["safe_energy_gym/Pendulum-v0", "safe_energy_gym/ArmReach-v0"]
FORMULATIONS = ["sampled", "paper", "model-based"]


@pytest.fixture(autouse=True)
def _quiet_guarantee_warnings():
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", GuaranteeWarning)
        yield


def _wrapped(env_id, **kw):
    return EnergyCBFSafetyWrapper(gym.make(env_id), **kw)


@pytest.mark.parametrize("env_id", IDS)
def test_closed_wrapper_refuses_reset_and_step_instead_of_stepping_unfiltered(env_id):
    env = _wrapped(env_id)
    env.reset(seed=0)
    env.close()
    assert env.unwrapped.torque_filter is None
    with pytest.raises(WrapperClosedError, match="close"):
        env.step(env.action_space.sample())
    with pytest.raises(WrapperClosedError, match="new wrapper"):
        env.reset(seed=0)
    env.close()  # closing twice is harmless


@pytest.mark.parametrize("env_id", IDS)
@pytest.mark.parametrize("inner,outer", list(itertools.product(FORMULATIONS, FORMULATIONS)))
def test_wrapping_twice_is_refused_with_a_clear_error(env_id, inner, outer):
    env = _wrapped(env_id, formulation=inner)
    with pytest.raises(SafeEnergyGymError, match="already has a safety wrapper"):
        EnergyCBFSafetyWrapper(env, formulation=outer)
    # the inner filter is still the installed one and still acts
    assert env.unwrapped.torque_filter is env.filter
    env.reset(seed=0)
    assert env.step(env.action_space.sample())[4]["safety"]["formulation"] == inner


@pytest.mark.parametrize("env_id", IDS)
def test_a_second_wrapper_around_the_same_base_env_is_refused(env_id):
    base = gym.make(env_id)
    first = EnergyCBFSafetyWrapper(base)
    # a chain that does not contain `first` but shares its base env
    with pytest.raises(SafeEnergyGymError, match="already has a torque filter"):
        EnergyCBFSafetyWrapper(gym.wrappers.RecordEpisodeStatistics(base.unwrapped))
    assert base.unwrapped.torque_filter is first.filter


@pytest.mark.parametrize("env_id", IDS)
def test_a_removed_or_replaced_hook_raises_instead_of_reporting_certified(env_id):
    env = _wrapped(env_id)
    env.reset(seed=0)
    env.unwrapped.set_torque_filter(None)
    with pytest.raises(SafeEnergyGymError, match="removed or replaced"):
        env.step(env.action_space.sample())


BAD_RESET_OPTIONS = [
    {"mass": 0}, {"mass": -1.0}, {"mass": float("nan")}, {"mass": float("inf")}, {"mass": "heavy"},
    {"mass": [1.0, 2.0, 3.0]}, {"mass": 10**400}, {"state": ([0.1], )}, {"state": "x"},
    {"state": ([float("nan")] * 2, [0.0] * 2)}, {"unknown": 1}, {"target": float("nan")},
]


@pytest.mark.parametrize("env_id", IDS)
@pytest.mark.parametrize("options", BAD_RESET_OPTIONS, ids=[str(i) for i in range(len(BAD_RESET_OPTIONS))])
def test_a_rejected_first_reset_leaves_a_gym_make_env_usable_and_its_rng_untouched(env_id, options):
    env = gym.make(env_id)
    with pytest.raises(SafeEnergyGymError):
        env.reset(seed=3, options=options)
    obs, _ = env.reset(seed=5)
    out = env.step(env.action_space.sample())
    assert np.all(np.isfinite(out[0]))
    fresh = gym.make(env_id)
    obs2, _ = fresh.reset(seed=5)
    np.testing.assert_array_equal(obs, obs2)
    # a rejected reset without a seed does not advance the random stream either
    with pytest.raises(SafeEnergyGymError):
        env.reset(options=options)
    assert np.array_equal(env.reset()[0], fresh.reset()[0])


@pytest.mark.parametrize("env_id", IDS)
def test_bad_seed_is_rejected_before_anything_changes(env_id):
    env = gym.make(env_id)
    for seed in (-1, 1.5, "0", True):
        with pytest.raises(SafeEnergyGymError, match="seed"):
            env.reset(seed=seed)


def _episode(env, policy, steps, seed):
    policy.reset(np.random.default_rng(seed))
    env.reset(seed=seed)
    rows = []
    for _ in range(steps):
        _, r, _, _, info = env.step(policy(env.unwrapped).astype(np.float32))
        s = info["safety"]
        rows.append((r, s["peak_torque"], tuple(s["u_applied"]), s["fallbacks"], s["uncertified_ticks"]))
    return rows


@pytest.mark.parametrize("env_id", IDS)
@pytest.mark.parametrize("formulation", FORMULATIONS)
def test_osqp_backend_gives_bit_identical_episodes_after_reset_with_the_same_seed(env_id, formulation):
    """The OSQP warm start used to survive reset(seed): rewards differed by ~1e-13, peak torques by ~5e-9."""
    env = _wrapped(env_id, formulation=formulation, backend="osqp")
    first = _episode(env, Outward(), 15, seed=4)
    _episode(env, Outward(), 7, seed=9)  # something else in between
    again = _episode(env, Outward(), 15, seed=4)
    assert first == again
    fresh = _episode(_wrapped(env_id, formulation=formulation, backend="osqp"), Outward(), 15, seed=4)
    assert first == fresh


@pytest.mark.parametrize("env_id", IDS)
@pytest.mark.parametrize("formulation", FORMULATIONS)
def test_osqp_backend_prints_nothing_even_on_degenerate_data(env_id, formulation, capfd):
    """OSQP's C code printed "ERROR in osqp_update_data_vec: Problem data validation." to the process's
    stdout for non-finite data; the data is now validated before update (closed form, counted)."""
    from safe_energy_gym.cbf import make_filter

    env = gym.make(env_id).unwrapped
    f = make_filter(formulation, env.safety_spec, backend="osqp")
    n = env.model.n
    for v in (1e4, 1e100, 1e300, -1e300):
        u = f.filter_tick([0.1] * n, [v] * n, [1e300] * n)
        assert all(np.isfinite(u))
    out, err = capfd.readouterr()
    assert "ERROR" not in out and "ERROR" not in err


def test_property_tests_are_derandomized_by_default():
    """The suite gives the same result twice on a fresh clone: hypothesis runs derandomized, no database."""
    import os

    from hypothesis import settings

    if os.environ.get("HYPOTHESIS_PROFILE", "deterministic") == "deterministic":
        assert settings().derandomize and settings().database is None


@pytest.mark.parametrize("env_id", IDS)
@pytest.mark.parametrize("formulation", FORMULATIONS)
def test_a_wrapped_env_with_the_osqp_backend_survives_pickle_and_deepcopy_after_solving(env_id, formulation):
    import copy
    import pickle

    env = _wrapped(env_id, formulation=formulation, backend="osqp")
    first = _episode(env, Outward(), 5, seed=2)
    for clone in (copy.deepcopy(env), pickle.loads(pickle.dumps(env))):
        assert _episode(clone, Outward(), 5, seed=2) == first


@pytest.mark.parametrize("bad", [0, -1.0, float("nan"), 10**400, "2", [1.0, 2.0, 3.0]])
def test_mujoco_scale_options_are_validated_like_the_mass_options(bad):
    """One validator for every positive per-joint / per-group vector (masses, torques, scales, torque_scale):
    before, options={"scales": 10**400} raised a raw OverflowError."""
    import importlib.util
    import os

    if importlib.util.find_spec("mujoco") is None and os.environ.get("CI") != "true":
        pytest.skip("mujoco (extra [mujoco]) is not installed")  # in CI it must be: then this test fails
    env = gym.make("safe_energy_gym/MujocoReacherLowArmature-v5")
    with pytest.raises(SafeEnergyGymError, match="scales"):
        env.reset(seed=0, options={"scales": bad})
    env.reset(seed=0)
