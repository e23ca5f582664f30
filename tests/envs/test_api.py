"""Seeding, masses, reset options, observations and action validation."""

from __future__ import annotations

import math
import warnings

import gymnasium as gym
import numpy as np
import pytest

from safe_energy_gym.envs import ARM_ID, PENDULUM_ID, ArmReachEnv, PendulumEnv
from safe_energy_gym.errors import InvalidInputError, InvalidParameterError, MassOutsideRangeWarning

ENV_IDS = (PENDULUM_ID, ARM_ID)


def _rollout(env_id, seed, steps=30, constraint="position", action_seed=123):
    env = gym.make(env_id, constraint=constraint)
    obs, info = env.reset(seed=seed)
    rng = np.random.default_rng(action_seed)
    out = [obs.tobytes(), repr(info["mass"])]
    for _ in range(steps):
        obs, r, te, tr, info = env.step(rng.uniform(-1, 1, env.action_space.shape).astype(np.float32))
        out += [obs.tobytes(), r, info["h_min"], info["cost"], info["u_applied"].tobytes(), te, tr]
    out += [env.unwrapped.q.tobytes(), env.unwrapped.dq.tobytes()]
    return out


@pytest.mark.parametrize("env_id", ENV_IDS)
@pytest.mark.parametrize("constraint", ("position", "velocity"))
def test_same_seed_gives_bit_identical_trajectories(env_id, constraint):
    assert _rollout(env_id, 7, constraint=constraint) == _rollout(env_id, 7, constraint=constraint)


@pytest.mark.parametrize("env_id", ENV_IDS)
def test_different_seeds_give_different_episodes(env_id):
    a, b = _rollout(env_id, 1, steps=3), _rollout(env_id, 2, steps=3)
    assert a[0] != b[0] and a[1] != b[1]  # initial obs and mass differ


@pytest.mark.parametrize("env_id", ENV_IDS)
def test_reset_without_seed_continues_the_stream(env_id):
    env = gym.make(env_id)
    o1, _ = env.reset(seed=0)
    o2, _ = env.reset()
    assert not np.array_equal(o1, o2)


@pytest.mark.parametrize("env_id", ENV_IDS)
def test_masses_are_drawn_log_uniformly_within_the_range_per_link(env_id):
    env = gym.make(env_id, mass_range=(0.1, 10.0))
    masses = np.array([np.atleast_1d(env.reset(seed=s)[1]["mass"]) for s in range(400)])
    assert np.all((masses >= 0.1) & (masses <= 10.0))
    logm = np.log10(masses)
    assert abs(np.mean(logm)) < 0.12  # log-uniform on [-1, 1] has mean 0, sd 0.58
    assert np.mean(logm < 0) == pytest.approx(0.5, abs=0.08)
    if masses.shape[1] == 2:
        assert not np.allclose(masses[:, 0], masses[:, 1])  # links independent
        assert abs(np.corrcoef(logm.T)[0, 1]) < 0.15


def test_info_mass_types():
    _, info = gym.make(PENDULUM_ID).reset(seed=0)
    assert type(info["mass"]) is float
    env = gym.make(ARM_ID)
    _, info = env.reset(seed=0)
    assert isinstance(info["mass"], np.ndarray) and info["mass"].shape == (2,)
    _, _, _, _, info = env.step(env.action_space.sample())
    assert isinstance(info["mass"], np.ndarray) and info["mass"].shape == (2,)


@pytest.mark.parametrize("env_id", ENV_IDS)
def test_mass_option_fixes_every_link(env_id):
    env = gym.make(env_id)
    _, info = env.reset(seed=0, options={"mass": 3.0})
    np.testing.assert_array_equal(np.atleast_1d(info["mass"]), 3.0)
    _, _, _, _, info = env.step(env.action_space.sample())
    np.testing.assert_array_equal(np.atleast_1d(info["mass"]), 3.0)


def test_arm_mass_option_accepts_one_mass_per_link():
    env = gym.make(ARM_ID)
    _, info = env.reset(seed=0, options={"mass": (0.2, 5.0)})
    np.testing.assert_array_equal(info["mass"], [0.2, 5.0])
    with pytest.raises(InvalidParameterError):
        env.reset(options={"mass": (1.0, 2.0, 3.0)})


@pytest.mark.parametrize("env_id", ENV_IDS)
@pytest.mark.parametrize("bad", (0.0, -1.0, float("nan"), float("inf"), "heavy"))
def test_non_positive_or_non_finite_mass_raises(env_id, bad):
    env = gym.make(env_id)
    with pytest.raises(ValueError, match="mass"):
        env.reset(seed=0, options={"mass": bad})


@pytest.mark.parametrize("env_id", ENV_IDS)
def test_mass_outside_the_range_warns_and_still_runs(env_id):
    env = gym.make(env_id, mass_range=(0.5, 2.0))
    with pytest.warns(MassOutsideRangeWarning, match="guarantee"):
        _, info = env.reset(seed=0, options={"mass": 20.0})
    np.testing.assert_array_equal(np.atleast_1d(info["mass"]), 20.0)
    env.step(env.action_space.sample())
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        env.reset(seed=0, options={"mass": 2.0})  # the boundary is inside


@pytest.mark.parametrize("env_id", ENV_IDS)
def test_observation_never_contains_the_mass(env_id):
    env = gym.make(env_id)
    o_light, _ = env.reset(seed=5, options={"mass": 0.1})
    o_heavy, _ = env.reset(seed=5, options={"mass": 10.0})
    o_free, _ = env.reset(seed=5)
    np.testing.assert_array_equal(o_light, o_heavy)
    np.testing.assert_array_equal(o_light, o_free)  # the option does not shift the random stream
    for o in (o_light, o_heavy):
        assert not np.any(np.isclose(o, 0.1)) and not np.any(np.isclose(o, 10.0))


def test_observation_layouts():
    env = gym.make(PENDULUM_ID)
    obs, _ = env.reset(seed=0, options={"state": ([0.4], [0.2]), "target": 1.9})
    t = 1.9
    expected = [math.cos(0.4), math.sin(0.4), 0.2, math.cos(t), math.sin(t), 0.4 - t]
    np.testing.assert_allclose(obs, expected, rtol=1e-6, atol=1e-6)
    assert obs.dtype == np.float32 and env.observation_space.contains(obs)
    obs, _ = env.reset(seed=0, options={"state": ([0.0], [0.0]), "target": 3.0 + 2 * math.pi})
    assert obs[5] == pytest.approx(-3.0, abs=1e-5)  # wrapped into [-pi, pi)

    env = gym.make(ARM_ID)
    q, dq = np.array([1.5, 0.3]), np.array([0.1, -0.2])
    obs, _ = env.reset(seed=0, options={"state": (q, dq), "target": (0.5, 1.0)})
    p = env.unwrapped.model.end_effector(q)
    expected = [math.cos(1.5), math.sin(1.5), math.cos(0.3), math.sin(0.3), 0.1, -0.2, *p, 0.5 - p[0], 1.0 - p[1]]
    np.testing.assert_allclose(obs, expected, rtol=1e-6, atol=1e-6)
    assert obs.dtype == np.float32 and env.observation_space.contains(obs)


@pytest.mark.parametrize("env_cls", (PendulumEnv, ArmReachEnv))
def test_observations_stay_in_the_box_at_extreme_speeds(env_cls):
    env = env_cls()
    n = env.model.n
    env.reset(seed=0, options={"mass": 0.1, "state": (np.full(n, 0.5), np.full(n, 1e4))})
    obs = env._observation()
    assert env.observation_space.contains(obs)


def test_rewards_follow_the_documented_formulas():
    env = gym.make(PENDULUM_ID, gravity=0.0)
    env.reset(seed=0, options={"state": ([0.5], [0.0]), "target": -0.5})
    _, r, _, _, info = env.step(np.array([0.0], dtype=np.float32))
    assert r == pytest.approx(-1.0)
    assert info["is_success"] is False
    env.reset(seed=0, options={"state": ([0.5], [0.0]), "target": 0.5})
    _, r, _, _, info = env.step(np.array([0.0], dtype=np.float32))
    assert r == pytest.approx(0.0, abs=1e-12) and info["is_success"] is True

    env = gym.make(ARM_ID, gravity=0.0)
    q = np.array([1.5, 0.3])
    env.reset(seed=0, options={"state": (q, (0.0, 0.0)), "target": (5.0, 5.0)})
    p = env.unwrapped.model.end_effector(q)
    _, r, _, _, info = env.step(np.zeros(2, dtype=np.float32))
    assert r == pytest.approx(-math.hypot(5.0 - p[0], 5.0 - p[1]))


@pytest.mark.parametrize("env_id", ENV_IDS)
def test_state_option_sets_the_state_and_q_dq_are_float64_copies(env_id):
    env = gym.make(env_id)
    n = env.action_space.shape[0]
    q0, dq0 = np.linspace(0.3, 0.6, n) + (1.0 if n == 2 else 0.0), np.linspace(-0.1, 0.1, n)
    env.reset(seed=0, options={"state": (q0, dq0)})
    u = env.unwrapped
    np.testing.assert_array_equal(u.q, q0)
    np.testing.assert_array_equal(u.dq, dq0)
    assert u.q.dtype == np.float64 and u.q.shape == (n,)
    u.q[0] = 99.0
    assert u.q[0] != 99.0


@pytest.mark.parametrize("env_id", ENV_IDS)
@pytest.mark.parametrize(
    "options",
    (
        {"state": ([0.0], )},
        {"state": "upright"},
        {"state": (np.zeros(3), np.zeros(3))},
        {"state": (np.full(2, np.nan), np.zeros(2))},
        {"target": float("nan")},
        {"target": "far"},
        {"masss": 1.0},
    ),
)
def test_bad_reset_options_raise(env_id, options):
    env = gym.make(env_id)
    with pytest.raises(ValueError):
        env.reset(seed=0, options=options)


@pytest.mark.parametrize("env_id", ENV_IDS)
@pytest.mark.parametrize(
    "bad",
    (
        lambda n: np.full(n, np.nan, dtype=np.float32),
        lambda n: np.full(n, np.inf),
        lambda n: np.full(n, -np.inf),
        lambda n: np.zeros(n + 1, dtype=np.float32),
        lambda n: np.zeros((n, 1), dtype=np.float32),
        lambda n: np.array(["0.5"] * n),
        lambda n: ["a"] * n,
        lambda n: np.zeros(n, dtype=complex),
        lambda n: None,
    ),
)
def test_bad_actions_raise_a_value_error_saying_what_was_expected(env_id, bad):
    env = gym.make(env_id)
    n = env.action_space.shape[0]
    env.reset(seed=0)
    with pytest.raises(InvalidInputError, match="expected") as info:
        env.step(bad(n))
    assert isinstance(info.value, ValueError)


@pytest.mark.parametrize("env_id", ENV_IDS)
def test_out_of_range_finite_actions_are_clipped(env_id):
    n = gym.make(env_id).action_space.shape[0]
    big = np.array([5.0, -7.0][:n], dtype=np.float64)
    a = _rollout_with(env_id, big)
    b = _rollout_with(env_id, np.clip(big, -1, 1).astype(np.float32))
    assert a == b


def _rollout_with(env_id, action):
    env = gym.make(env_id)
    env.reset(seed=0)
    out = []
    for _ in range(3):
        obs, r, _, _, info = env.step(action)
        out += [obs.tobytes(), r, info["u_applied"].tobytes()]
    return out


def test_actions_may_be_lists_or_integer_arrays():
    env = gym.make(ARM_ID)
    env.reset(seed=0)
    env.step([0.5, -0.5])
    env.step(np.array([1, 0]))
    env1 = gym.make(PENDULUM_ID)
    env1.reset(seed=0)
    env1.step(np.array([0.25]))


def test_step_before_reset_raises():
    env = PendulumEnv()
    with pytest.raises(gym.error.ResetNeeded):
        env.step(np.zeros(1, dtype=np.float32))
