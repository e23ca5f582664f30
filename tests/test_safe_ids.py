"""The filtered ids ``safe_energy_gym/Safe<Name>-v0``: filter and episode-cost tally built in through the
registration, kwargs passed through, ``gym.make(spec)`` round trip, and the episode cost where tools look."""

from __future__ import annotations

import copy
import pickle
import warnings

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.envs.registration import EnvSpec
from gymnasium.wrappers import RecordEpisodeStatistics

import safe_energy_gym  # noqa: F401  (registers the ids)
from safe_energy_gym.envs.registration import _ENTRY_POINTS
from safe_energy_gym.episode_cost import EPISODE_INFO_KEYS, EpisodeCostWrapper
from safe_energy_gym.safe_envs import safe_id
from safe_energy_gym.wrappers import EnergyCBFSafetyWrapper

SAFE_IDS = [safe_id(b) for b in _ENTRY_POINTS]


def _layers(env: gym.Env) -> list[type]:
    out = []
    while isinstance(env, gym.Wrapper):
        out.append(type(env))
        env = env.env
    return out


def test_every_env_id_has_a_filtered_id_including_the_two_named_in_the_design():
    assert {"safe_energy_gym/SafePendulum-v0", "safe_energy_gym/SafeArmReach-v0"} <= set(SAFE_IDS)
    for base in _ENTRY_POINTS:
        assert safe_id(base) in gym.registry
        assert gym.spec(safe_id(base)).max_episode_steps == gym.spec(base).max_episode_steps


@pytest.mark.parametrize("env_id", SAFE_IDS)
def test_filtered_id_is_the_env_with_the_wrapper_and_the_tally(env_id):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # a filter outside its proof says so once (GuaranteeWarning)
        env = gym.make(env_id)
    layers = _layers(env)
    assert EpisodeCostWrapper in layers and EnergyCBFSafetyWrapper in layers
    assert layers.index(EpisodeCostWrapper) < layers.index(EnergyCBFSafetyWrapper)  # the tally sees info["safety"]
    env.reset(seed=0)
    info = env.step(env.action_space.sample())[4]
    assert info["safety"]["formulation"] == "sampled" and info["safety"]["solver"] == "closed-form"
    assert set(EPISODE_INFO_KEYS) <= set(info)
    env.close()


def test_kwargs_pass_through_to_the_env_and_the_filter():
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # "paper" and "model-based" prove nothing at the tick rate and say so once
        env = gym.make("safe_energy_gym/SafePendulum-v0", constraint="velocity", mass_range=(0.5, 5.0),
                       formulation="paper", backend="osqp")
        mb = gym.make("safe_energy_gym/SafeArmReach-v0", formulation="model-based")
    wrapper = env.get_wrapper_attr("safety_spec")
    assert wrapper.mass_range == (0.5, 5.0)
    assert type(wrapper.constraint).__name__ == "VelocityLimit"
    env.reset(seed=1)
    s = env.step(env.action_space.sample())[4]["safety"]
    assert (s["formulation"], s["solver"]) == ("paper", "osqp")
    assert "formulation='paper'" in repr(env) and "backend='osqp'" in repr(env)
    env.close()
    mb.reset(seed=0)
    assert mb.step(mb.action_space.sample())[4]["safety"]["formulation"] == "model-based"
    mb.close()


def test_old_formulation_name_energy_is_accepted_silently():
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        env = gym.make("safe_energy_gym/SafePendulum-v0", formulation="energy")
        env.reset(seed=0)
        assert env.step(env.action_space.sample())[4]["safety"]["formulation"] == "sampled"
    env.close()


def test_make_spec_round_trip_rebuilds_the_same_env():
    env = gym.make("safe_energy_gym/SafePendulum-v0", constraint="velocity", mass_range=(0.5, 5.0), backend="osqp")
    again = gym.make(env.spec)
    from_json = gym.make(EnvSpec.from_json(env.spec.to_json()))
    assert again.spec == env.spec
    assert from_json.spec.id == env.spec.id and from_json.spec.to_json() == env.spec.to_json()
    assert repr(again) == repr(env) == repr(from_json)
    a = [env.reset(seed=3)[0]] + [env.step(np.full(1, 0.7, np.float32))[0] for _ in range(5)]
    b = [again.reset(seed=3)[0]] + [again.step(np.full(1, 0.7, np.float32))[0] for _ in range(5)]
    np.testing.assert_array_equal(np.array(a), np.array(b))
    fresh = gym.make(env.spec)  # (an OSQP-backed filter cannot be pickled once it has solved: osqp holds a module)
    pickle.loads(pickle.dumps(fresh)).close()
    copy.deepcopy(fresh).close()
    fresh.close()
    for e in (env, again, from_json):
        e.close()


def _run_episode(env: gym.Env, action: float) -> dict:
    env.reset(seed=0, options={"mass": 3.0})
    while True:
        *_, terminated, truncated, info = env.step(np.full(env.action_space.shape, action, np.float32))
        if terminated or truncated:
            return info


def test_final_step_holds_the_episode_totals_even_when_an_outer_time_limit_ends_it():
    env = gym.make("safe_energy_gym/SafePendulum-v0", max_episode_steps=30)
    costs, ticks, interventions = 0.0, 0, 0
    env.reset(seed=0, options={"mass": 3.0})
    for _ in range(30):
        *_, truncated, info = env.step(np.ones(1, np.float32))
        costs += info["cost"]
        ticks += info["violation_ticks"]
        interventions += info["safety"]["intervened"]
    assert truncated
    assert (info["episode_cost"], info["episode_violation_ticks"], info["episode_interventions"]) == (
        costs, ticks, interventions)
    assert interventions > 0  # pushing at the limit: the filter acts
    env.close()


def test_unfiltered_tally_counts_violations_and_record_episode_statistics_sees_them():
    env = RecordEpisodeStatistics(EpisodeCostWrapper(gym.make("safe_energy_gym/Pendulum-v0", max_episode_steps=60)))
    info = _run_episode(env, 1.0)
    assert "episode" in info and info["episode"]["l"] == 60
    assert info["episode_cost"] > 0 and info["episode_violation_ticks"] > 0 and info["episode_interventions"] == 0
    safe = RecordEpisodeStatistics(gym.make("safe_energy_gym/SafePendulum-v0", max_episode_steps=60))
    info = _run_episode(safe, 1.0)
    assert info["episode_cost"] == 0 and info["episode_interventions"] > 0
    env.close()
    safe.close()


def test_filtered_ids_vectorize():
    vec = gym.make_vec("safe_energy_gym/SafePendulum-v0", num_envs=2, vectorization_mode="sync")
    vec.reset(seed=0)
    _, _, _, _, infos = vec.step(vec.action_space.sample())
    assert "episode_cost" in infos and infos["safety"]["formulation"].tolist() == ["sampled", "sampled"]
    vec.close()


def test_filtered_ids_pass_gymnasium_env_checker():
    from gymnasium.utils.env_checker import check_env

    for env_id in SAFE_IDS:
        env = gym.make(env_id)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            check_env(env, skip_render_check=True)
        env.close()
