"""GymnasiumVecEnv: SB3 VecEnv semantics over Gymnasium vector envs (SyncVectorEnv of the scalar envs, and
the native ``vector_entry_point`` envs once they exist), step for step against SB3's DummyVecEnv of Monitors."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.vector import AutoresetMode, SyncVectorEnv

import safe_energy_gym  # noqa: F401  (registers the ids)
from safe_energy_gym.agents.envs import wrap_safety
from safe_energy_gym.agents.vec_env import GymnasiumVecEnv, has_vector_entry_point, split_vector_infos
from safe_energy_gym.envs.registration import ARM_ID, PENDULUM_ID
from safe_energy_gym.episode_cost import EPISODE_INFO_KEYS, EpisodeCostWrapper
from safe_energy_gym.errors import InvalidParameterError

N = 3
#: info keys compared between the adapter and DummyVecEnv (the env's, the tally's and SB3's)
KEYS = ("cost", "h_min", "mass", "violation_ticks", "TimeLimit.truncated", *EPISODE_INFO_KEYS)
MODES = (AutoresetMode.SAME_STEP, AutoresetMode.NEXT_STEP)


def _scalar_factory(env_id: str, k: int, safety: str = "sampled"):
    """Env k of a batch: the filtered, tallied scalar env with episodes of 5 + k steps (so dones differ per env)."""
    def make():
        return EpisodeCostWrapper(wrap_safety(gym.make(env_id, max_episode_steps=5 + k), safety))

    return make


def _pair(env_id: str, mode: AutoresetMode, safety: str = "sampled", seed: int = 3):
    from stable_baselines3.common.monitor import Monitor
    from stable_baselines3.common.vec_env import DummyVecEnv

    ours = GymnasiumVecEnv(SyncVectorEnv([_scalar_factory(env_id, k, safety) for k in range(N)],
                                         autoreset_mode=mode))
    ref = DummyVecEnv([lambda k=k: Monitor(_scalar_factory(env_id, k, safety)(), info_keywords=EPISODE_INFO_KEYS)
                       for k in range(N)])
    ours.seed(seed)
    ref.seed(seed)
    return ours, ref


def _assert_same_step(a, b, where):
    (oa, ra, da, ia), (ob, rb, db, ib) = a, b
    np.testing.assert_array_equal(oa, ob, err_msg=where)
    np.testing.assert_array_equal(ra, rb, err_msg=where)
    np.testing.assert_array_equal(da, db, err_msg=where)
    assert ra.dtype == rb.dtype and da.dtype == db.dtype, where
    for i, (x, y) in enumerate(zip(ia, ib)):
        for key in KEYS:
            assert np.array_equal(x[key], y[key]), (where, i, key, x[key], y[key])
        assert x["safety"].keys() == y["safety"].keys(), where
        assert x["safety"]["intervened"] == y["safety"]["intervened"], where
        np.testing.assert_array_equal(x["safety"]["u_applied"], y["safety"]["u_applied"], err_msg=where)
        assert ("terminal_observation" in x) == ("terminal_observation" in y) == bool(db[i]), where
        if db[i]:
            np.testing.assert_array_equal(x["terminal_observation"], y["terminal_observation"], err_msg=where)
            ex, ey = dict(x["episode"]), dict(y["episode"])
            assert ex.pop("t") >= 0 and ey.pop("t") >= 0
            assert ex == ey, (where, i, ex, ey)


@pytest.mark.parametrize("mode", MODES, ids=lambda m: m.name)
def test_adapter_equals_dummy_vec_env_of_monitors_step_by_step(mode):
    ours, ref = _pair(PENDULUM_ID, mode)
    try:
        np.testing.assert_array_equal(ours.reset(), ref.reset())
        rng = np.random.default_rng(0)
        episodes = 0
        for t in range(16):  # envs end episodes at steps 5, 6, 7, 10, 12, 14, 15: dones in one env, then another
            act = rng.uniform(-1.0, 1.0, (N, 1)).astype(np.float32)
            step_ref = ref.step(act)
            _assert_same_step(ours.step(act), step_ref, f"{mode.name} step {t}")
            episodes += int(step_ref[2].sum())
            for i in np.flatnonzero(step_ref[2]):  # the next episode's reset info, as DummyVecEnv keeps it
                np.testing.assert_array_equal(ours.reset_infos[i]["mass"], ref.reset_infos[i]["mass"])
        assert episodes == 7
    finally:
        ours.close()
        ref.close()


def test_adapter_on_the_arm_with_the_paper_filter_equals_dummy_vec_env():
    ours, ref = _pair(ARM_ID, AutoresetMode.NEXT_STEP, safety="paper", seed=11)
    try:
        np.testing.assert_array_equal(ours.reset(), ref.reset())
        rng = np.random.default_rng(1)
        for t in range(7):
            act = rng.uniform(-1.0, 1.0, (N, 2)).astype(np.float32)
            _assert_same_step(ours.step(act), ref.step(act), f"arm step {t}")
    finally:
        ours.close()
        ref.close()


def test_unfiltered_episode_cost_counts_the_violating_steps():
    """No filter, a policy pushing to the limit: the episode cost in info["episode"] is the sum of the costs."""
    venv = SyncVectorEnv([_scalar_factory(PENDULUM_ID, 40, "none") for _ in range(2)])
    ours = GymnasiumVecEnv(venv, info_keywords=("episode_cost",))
    ours.seed(0)
    ours.reset()
    costs = np.zeros(2)
    ends = []
    for _ in range(45):
        _, _, _, infos = ours.step(np.ones((2, 1), dtype=np.float32))
        costs += [info["cost"] for info in infos]
        ends += [info["episode"] for info in infos if "episode" in info]
    ours.close()
    assert len(ends) == 2 and all(e["l"] == 45 for e in ends)
    assert [e["episode_cost"] for e in ends] == list(costs) and costs.min() > 0


def test_seeded_adapter_runs_are_reproducible_and_seed_dependent():
    def run(seed):
        ours = GymnasiumVecEnv(SyncVectorEnv([_scalar_factory(PENDULUM_ID, k) for k in range(N)]))
        ours.seed(seed)
        obs = [ours.reset()]
        for _ in range(8):
            obs.append(ours.step(np.full((N, 1), 0.3, dtype=np.float32))[0])
        ours.close()
        return np.stack(obs)

    a, b, c = run(5), run(5), run(6)
    np.testing.assert_array_equal(a, b)
    assert not np.array_equal(a, c)


def test_adapter_meets_the_vec_env_contract_and_takes_vec_normalize():
    """What SB3's check_env checks of a gym env, for the VecEnv: spaces, shapes, dtypes, obs in the space;
    VecCheckNan and VecNormalize on top."""
    from stable_baselines3.common.vec_env import VecCheckNan, VecNormalize

    ours = GymnasiumVecEnv(SyncVectorEnv([_scalar_factory(PENDULUM_ID, k) for k in range(N)]))
    single = gym.make(PENDULUM_ID)
    assert ours.num_envs == N
    assert ours.observation_space == single.observation_space and ours.action_space == single.action_space
    single.close()
    env = VecNormalize(VecCheckNan(ours, raise_exception=True), gamma=0.95)
    env.seed(0)
    obs = env.reset()
    assert obs.shape == (N, *ours.observation_space.shape)
    for _ in range(7):
        raw = ours.step(np.zeros((N, 1), dtype=np.float32))  # the raw step, then one through the wrappers
        assert raw[0].dtype == ours.observation_space.dtype and raw[1].dtype == np.float32
        assert raw[2].dtype == np.bool_ and len(raw[3]) == N and all(isinstance(i, dict) for i in raw[3])
        assert all(ours.observation_space.contains(o) for o in raw[0])
        obs, rew, dones, _ = env.step(np.zeros((N, 1), dtype=np.float32))
        assert obs.shape == (N, *ours.observation_space.shape) and rew.shape == (N,) and dones.shape == (N,)
    assert ours.get_attr("render_mode") == [None] * N
    assert ours.env_method("get_wrapper_attr", "episode_cost", indices=[1]) == [ours.get_attr("episode_cost")[1]]
    from stable_baselines3.common.monitor import Monitor

    assert ours.env_is_wrapped(Monitor) == [True] * N  # evaluate_policy then reads info["episode"]
    env.close()


def test_adapter_refuses_a_single_env_naming_dummy_vec_env():
    env = gym.make(PENDULUM_ID)
    with pytest.raises(InvalidParameterError, match="DummyVecEnv"):
        GymnasiumVecEnv(env)  # type: ignore[arg-type]
    env.close()


def test_split_vector_infos_honours_masks_nested_dicts_and_shared_values():
    infos = {
        "cost": np.array([1.0, 0.0, 0.0]), "_cost": np.array([True, False, True]),
        "u": np.arange(6.0).reshape(3, 2),
        "safety": {"intervened": np.array([True, False, True]), "solver": "closed-form"},
        "_safety": np.array([True, True, False]),
        "final_obs": np.array([None, None, None], dtype=object),
    }
    rows = split_vector_infos(infos, 3)
    assert rows[0]["cost"] == 1.0 and "cost" not in rows[1] and rows[2]["cost"] == 0.0
    assert type(rows[0]["cost"]) is float
    np.testing.assert_array_equal(rows[2]["u"], [4.0, 5.0])
    assert rows[1]["safety"] == {"intervened": False, "solver": "closed-form"} and "safety" not in rows[2]
    assert all("final_obs" not in r and "_cost" not in r for r in rows)


def _native_or_skip(env_id: str, n: int, **kwargs):
    """The native vector env of ``env_id`` (every bundled id has one: a missing one fails, never skips)."""
    from safe_energy_gym.agents.vec_env import make_vector_env

    assert has_vector_entry_point(env_id), f"{env_id} has no vector_entry_point"
    return make_vector_env(env_id, n, **kwargs)


@pytest.mark.parametrize(("env_id", "mode"), [(PENDULUM_ID, AutoresetMode.SAME_STEP), (PENDULUM_ID, AutoresetMode.NEXT_STEP),
                                             ("safe_energy_gym/SafePendulum-v0", None)], ids=str)
def test_native_vector_env_through_the_adapter_equals_dummy_vec_env_of_scalar_envs(env_id, mode):
    """Seeded, env by env, over a full 200-step episode and into the next: the native env's autoreset seen
    through the adapter is SB3's (terminal_observation, episode stats, no reset step)."""
    from stable_baselines3.common.monitor import Monitor
    from stable_baselines3.common.vec_env import DummyVecEnv

    n = 4
    native = _native_or_skip(env_id, n, **({} if mode is None else {"autoreset_mode": mode}))
    assert mode is None or native.metadata["autoreset_mode"] == mode
    ours = GymnasiumVecEnv(native)
    ref = DummyVecEnv([lambda: Monitor(EpisodeCostWrapper(gym.make(env_id)), info_keywords=EPISODE_INFO_KEYS)
                       for _ in range(n)])
    try:
        ours.seed(7)
        ref.seed(7)
        np.testing.assert_allclose(ours.reset(), ref.reset(), rtol=0, atol=1e-12)
        rng = np.random.default_rng(2)
        for t in range(205):
            act = rng.uniform(-1.0, 1.0, (n, 1)).astype(np.float32)
            oa, ra, da, ia = ours.step(act)
            ob, rb, db, ib = ref.step(act)
            np.testing.assert_allclose(oa, ob, rtol=0, atol=1e-12, err_msg=f"step {t}")
            np.testing.assert_allclose(ra, rb, rtol=1e-6, err_msg=f"step {t}")
            np.testing.assert_array_equal(da, db, err_msg=f"step {t}")
            for x, y in zip(ia, ib):
                assert x["cost"] == y["cost"] and x["TimeLimit.truncated"] == y["TimeLimit.truncated"]
                if "episode" in y:
                    assert x["episode"]["l"] == y["episode"]["l"] == 200
                    assert x["episode"]["episode_cost"] == y["episode"]["episode_cost"]
                    np.testing.assert_allclose(x["terminal_observation"], y["terminal_observation"], atol=1e-12)
    finally:
        ours.close()
        ref.close()


def test_safety_eval_callback_and_evaluate_policy_read_the_adapters_episodes():
    """SB3's evaluate_policy (through SafetyEvalCallback) on the adapter: one return and one cost per episode."""
    from stable_baselines3 import PPO
    from stable_baselines3.common.evaluation import evaluate_policy

    from safe_energy_gym.agents.eval_callback import SafetyEvalCallback

    def make_adapter():
        return GymnasiumVecEnv(SyncVectorEnv([_scalar_factory(PENDULUM_ID, 3, "none") for _ in range(2)]))

    model = PPO("MlpPolicy", make_adapter(), n_steps=16, batch_size=16, n_epochs=1, seed=0, device="cpu")
    returns, lengths = evaluate_policy(model, make_adapter(), n_eval_episodes=4, return_episode_rewards=True)
    assert lengths == [8, 8, 8, 8] and len(returns) == 4
    cb = SafetyEvalCallback(make_adapter(), eval_freq=8, n_eval_episodes=2)
    model.learn(16, callback=cb)
    assert cb.evaluations_cost and all(len(ev) == 2 for ev in cb.evaluations_cost)
    assert all(0 <= c <= 8 for ev in cb.evaluations_cost for c, _, _ in ev)
