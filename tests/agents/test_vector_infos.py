"""The batched-infos fast paths of the SB3 adapter: the safety tally read from the vector env's arrays equals the
tally of the per-env dicts, ``info_column`` equals the split dicts' ``get``, and the adapter's lazily built
infos of a step without episode ends equal the dicts it built eagerly before (every way of reading them),
while on a step with episode ends the infos are plain dicts with SB3's ``terminal_observation`` and
``episode``."""

from __future__ import annotations

import copy
import pickle

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.vector import AutoresetMode, SyncVectorEnv

import safe_energy_gym  # noqa: F401  (registers the ids)
from safe_energy_gym.agents.callbacks import SafetyTally, _count_steps
from safe_energy_gym.agents.envs import wrap_safety
from safe_energy_gym.agents.vec_env import GymnasiumVecEnv, VectorStepInfos, make_vector_env
from safe_energy_gym.agents.vector_infos import info_column, split_vector_infos
from safe_energy_gym.envs.registration import PENDULUM_ID
from safe_energy_gym.episode_cost import EPISODE_INFO_KEYS, EpisodeCostWrapper

N = 4
SAFE_PENDULUM = "safe_energy_gym/SafePendulum-v0"
SAFE_ARM = "safe_energy_gym/SafeArmReach-v0"


def _recorded_vector_infos(venv, steps: int, seed: int = 0) -> list[dict]:
    """The batched infos of ``steps`` random-action steps (and the reset's) of ``venv``, seeded."""
    _, info = venv.reset(seed=seed)
    out = [info]
    rng = np.random.default_rng(seed)
    for _ in range(steps):
        out.append(venv.step(rng.uniform(-1.0, 1.0, (venv.num_envs, *venv.single_action_space.shape)))[4])
        if "final_info" in out[-1]:
            out.append(out[-1]["final_info"])
    return out


def _crafted_infos() -> list[dict]:
    """Hand-made batched infos: partial and nested partial masks, missing keys, NaN h, shared values."""
    nan = float("nan")
    return [
        {"cost": np.array([0.0, 1.0, 1.0, 0.0]), "_cost": np.array([True, True, False, True]),
         "h_min": np.array([0.3, -0.1, nan, 0.2]), "_h_min": np.array([True, True, True, False]),
         "violation_ticks": np.array([0, 3, 5, 0]), "_violation_ticks": np.array([True, True, False, True]),
         "safety": {"intervened": np.array([True, False, True, True]), "_intervened": np.array([True, True, True, False]),
                    "fallbacks": np.array([1, 0, 2, 0]), "_fallbacks": np.ones(4, bool),
                    "certified": np.array([False, True, False, True]), "_certified": np.array([True, True, True, True]),
                    "solver": "osqp"},
         "_safety": np.array([True, False, True, True])},
        {"cost": 1.0, "h_min": np.float64(-0.5), "safety": {"uncertified_ticks": np.array([2, 0, 0, 7])}},
        {"h_min": np.array([nan, nan, nan, nan]), "violation_ticks": np.array([1.0, 2.0, 0.0, 0.0])},
        {},
    ]


def _tally_pair(infos_seq, num_envs, dones_seq=None, all_arrays=True):
    """Each step counted from its batched arrays (the adapter's way, one step per count) and from the per-env
    dicts; with ``all_arrays`` the array path must really be taken for every step (no fallback to the dicts)."""
    by_arrays, by_dicts = SafetyTally(), SafetyTally()
    by_arrays.PENDING_STEPS = 1
    for k, infos in enumerate(infos_seq):
        dones = None if dones_seq is None else dones_seq[k]
        rows = split_vector_infos(infos, num_envs)
        assert not all_arrays or _count_steps([infos], num_envs) is not None, k
        by_arrays.update(VectorStepInfos(rows, vector_infos=infos), dones)
        by_dicts.update(rows, dones)
        assert by_arrays.summary() == by_dicts.summary(), k
    return by_arrays, by_dicts


def _deferred_pair(infos_seq, num_envs, dones_seq, pending_steps, read_every):
    """The tally fed the adapter's way (VectorStepInfos carrying the batched arrays: counted later, many steps at
    once) and the tally fed the per-env dicts, compared whenever read."""
    deferred, by_dicts = SafetyTally(), SafetyTally()
    deferred.PENDING_STEPS = pending_steps
    for k, infos in enumerate(infos_seq):
        rows = split_vector_infos(infos, num_envs)
        deferred.update(VectorStepInfos(rows, vector_infos=infos), dones_seq[k])
        by_dicts.update(rows, dones_seq[k])
        if k % read_every == read_every - 1:
            assert deferred.summary() == by_dicts.summary(), k
        if k % 5 == 4:
            assert deferred.end_rollout() == by_dicts.end_rollout(), k
    assert deferred.summary() == by_dicts.summary()
    return deferred


@pytest.mark.parametrize(("pending_steps", "read_every"), [(512, 1000), (3, 7), (1, 1)])
def test_tally_counting_many_steps_at_once_equals_the_tally_of_the_per_env_dicts(pending_steps, read_every):
    """Recorded native infos (filtered pendulum and arm through autoresets, unfiltered), then crafted ones with
    masks, NaN, shared values and an object array (counted one by one), in one stream."""
    recorded = []
    for env_id in (SAFE_PENDULUM, SAFE_ARM, PENDULUM_ID):
        venv = make_vector_env(env_id, N, max_episode_steps=5)
        try:
            recorded += _recorded_vector_infos(venv, 12, seed=len(recorded))
        finally:
            venv.close()
    odd = {"cost": np.array([0.0, 1.0, 0.0, 2.0], dtype=object), "h_min": np.array([1.0, 2.0, 0.1, 3.0])}
    stream = recorded + _crafted_infos() + [odd] + recorded[:9]
    dones = [np.arange(N) % 3 == k % 3 for k in range(len(stream))]
    tally = _deferred_pair(stream, N, dones, pending_steps, read_every)
    s = tally.summary()
    assert s["steps"] == N * len(stream) and s["violations"] > 0 and s["interventions"] > 0 and s["episodes"] > 0


@pytest.mark.parametrize("env_id", [SAFE_PENDULUM, SAFE_ARM, PENDULUM_ID])
@pytest.mark.parametrize("mode", [AutoresetMode.SAME_STEP, AutoresetMode.NEXT_STEP])
def test_tally_from_the_vector_arrays_equals_the_tally_from_the_per_env_dicts(env_id, mode):
    """Recorded native vector env infos through autoresets (short episodes, both autoreset modes), filtered
    and not: the same totals, h_min and rollout metrics step by step."""
    venv = make_vector_env(env_id, N, max_episode_steps=7, autoreset_mode=mode, mass_range=(0.1, 10.0))
    try:
        recorded = _recorded_vector_infos(venv, 20)
    finally:
        venv.close()
    dones = [np.arange(N) % 2 == k % 2 for k in range(len(recorded))]
    a, b = _tally_pair(recorded, N, dones)
    assert a.summary()["steps"] == N * len(recorded) and a.summary()["episodes"] > 0
    if env_id != PENDULUM_ID:
        assert a.summary()["interventions"] > 0
    assert a.end_rollout() == b.end_rollout()


def test_tally_from_crafted_arrays_honours_masks_missing_keys_and_nan_as_the_dicts_do():
    crafted = _crafted_infos()
    assert _count_steps(crafted[:1], N) is not None  # the masked arrays are counted as arrays
    a, _b = _tally_pair(crafted, N, all_arrays=False)  # (the shared scalars of step 2 through the dicts)
    s = a.summary()
    assert s["violations"] == 1 + 4 and s["violation_ticks"] == 3 + 3 and s["interventions"] == 2
    assert s["fallbacks"] == 3 and s["uncertified_steps"] == 2 and s["uncertified_ticks"] == 9
    assert s["h_min"] == -0.5
    assert a.end_rollout()["safety/h_min"] == -0.5


def test_tally_refuses_arrays_it_cannot_read_as_one_scalar_per_env():
    assert _count_steps([{"cost": np.zeros((N, 2))}], N) is None
    assert _count_steps([{"safety": np.zeros(N)}], N) is None
    assert _count_steps([{"cost": np.zeros(N), "_cost": np.ones(N - 1, bool)}], N) is None


@pytest.mark.parametrize("k", range(4))
def test_info_column_equals_the_split_dicts_get(k):
    infos = _crafted_infos()[k]
    rows = split_vector_infos(infos, N)
    for key in ("cost", "h_min", "violation_ticks", "missing", "_cost", "final_info"):
        assert repr(info_column(infos, key, N, "dflt")) == repr([r.get(key, "dflt") for r in rows]), key  # (NaN)
    for sub in ("intervened", "fallbacks", "certified", "solver", "uncertified_ticks", "missing"):
        expected = [r["safety"].get(sub, "dflt") if "safety" in r else "dflt" for r in rows]
        assert repr(info_column(infos, "safety", N, "dflt", sub)) == repr(expected), sub


def _lazy_step(env_id=SAFE_PENDULUM, steps=3):
    adapter = GymnasiumVecEnv(make_vector_env(env_id, N))
    adapter.seed(1)
    adapter.reset()
    act = np.full((N, *adapter.action_space.shape), 0.5, dtype=np.float32)
    for _ in range(steps):
        out = adapter.step(act)
    return adapter, out


def _expected_rows(infos: VectorStepInfos) -> list[dict]:
    """What the adapter's eager path puts into each env's dict on a step where no episode ended."""
    rows = split_vector_infos(infos.vector_infos, N)
    for row, info in zip(rows, infos):
        for key in EPISODE_INFO_KEYS:
            row.setdefault(key, info.get(key))
        row["TimeLimit.truncated"] = False
    return rows


def test_lazy_infos_of_a_step_without_episode_ends_equal_the_eager_dicts_however_read():
    adapter, (_, _, dones, infos) = _lazy_step()
    try:
        assert not dones.any() and isinstance(infos, VectorStepInfos) and infos.vector_infos is not None
        expected = _expected_rows(infos)
        assert infos[0]._rows.rows is None  # nothing built yet
        for info, want in zip(infos, expected):
            for key in [*want, "episode", "is_success", "terminal_observation", "missing"]:
                got = info.get(key, "dflt")  # answered without building where the entry is a scalar
                assert (got is want.get(key, "dflt")) or np.array_equal(got, want.get(key, "dflt")), key
        readers = [
            lambda d: sorted(d), lambda d: len(d), lambda d: sorted(d.keys()), lambda d: d["cost"],
            lambda d: "cost" in d, lambda d: repr(d) != "{}", lambda d: dict(d), lambda d: {**d},
            lambda d: d.copy(), lambda d: pickle.loads(pickle.dumps(d)), lambda d: copy.deepcopy(d),
            lambda d: list(d.items()), lambda d: d == {},
        ]
        for reader in readers:
            adapter.seed(1)
            adapter.reset()
            _, _, _, fresh = adapter.step(np.full((N, 1), 0.5, dtype=np.float32))
            want = _expected_rows(fresh)[2]
            reader(fresh[2])  # the first use fills the dict
            assert type(fresh[2]) is not dict and isinstance(fresh[2], dict)
            assert dict(fresh[2].items()).keys() == want.keys()
            assert fresh[2]["cost"] == want["cost"] and fresh[2]["safety"].keys() == want["safety"].keys()
        copied = pickle.loads(pickle.dumps(infos))
        assert type(copied) is list and all(type(d) is dict for d in copied)
        assert [d.keys() for d in copied] == [w.keys() for w in expected]
        infos[1]["mine"] = 1  # a write fills first, then writes
        assert infos[1]["mine"] == 1 and infos[1]["episode_cost"] == expected[1]["episode_cost"]
    finally:
        adapter.close()


def test_sb3_reads_of_a_lazy_info_build_no_dict():
    """SB3's PPO asks an env whose episode goes on only for ``episode`` and ``is_success``; VecNormalize and the
    timeout bootstrap read done envs only: the common step builds no per-env dict."""
    adapter, (_, _, _, infos) = _lazy_step()
    try:
        rows = infos[0]._rows
        for info in infos:
            assert info.get("episode") is None
            assert isinstance(info.get("is_success"), bool)
            assert info.get("TimeLimit.truncated", True) is False
        assert rows.rows is None
        tally = SafetyTally()
        tally.update(infos, np.zeros(N, bool))
        assert rows.rows is None and tally.summary()["steps"] == N
    finally:
        adapter.close()


@pytest.mark.parametrize("mode", [AutoresetMode.SAME_STEP, AutoresetMode.NEXT_STEP])
def test_adapter_infos_on_episode_ends_are_plain_dicts_with_terminal_observation_and_episode(mode):
    """The step that ends episodes (6 + k steps for env k of a SyncVectorEnv): plain dicts, SB3's keys on the done
    envs, no batched arrays handed to the tally; the lazy steps before it gave the same tallies as DummyVecEnv."""
    from stable_baselines3.common.monitor import Monitor
    from stable_baselines3.common.vec_env import DummyVecEnv

    def make(k):
        return lambda: EpisodeCostWrapper(wrap_safety(gym.make(PENDULUM_ID, max_episode_steps=6 + k % 2), "sampled"))

    ours = GymnasiumVecEnv(SyncVectorEnv([make(k) for k in range(N)], autoreset_mode=mode))
    ref = DummyVecEnv([lambda k=k: Monitor(make(k)(), info_keywords=EPISODE_INFO_KEYS) for k in range(N)])
    tally_ours, tally_ref = SafetyTally(), SafetyTally()
    try:
        ours.seed(4)
        ref.seed(4)
        ours.reset()
        ref.reset()
        act = np.full((N, 1), 1.0, dtype=np.float32)
        for t in range(8):
            _, _, d, infos = ours.step(act)
            _, _, d_ref, infos_ref = ref.step(act)
            tally_ours.update(infos, d)
            tally_ref.update(infos_ref, d_ref)
            assert (infos.vector_infos is None) == bool(d.any()), t
            if d.any():
                assert all(type(info) is dict for info in infos)
            for i, (x, y) in enumerate(zip(infos, infos_ref)):
                assert ("terminal_observation" in x) == ("terminal_observation" in y) == bool(d[i])
                if d[i]:
                    assert x["episode"]["l"] == y["episode"]["l"] == 6 + i % 2
                else:
                    assert x.get("episode") is None and "episode" not in y
                for key in ("cost", "TimeLimit.truncated", *EPISODE_INFO_KEYS):
                    assert x[key] == y[key], (t, i, key)
        assert tally_ours.summary() == tally_ref.summary()
    finally:
        ours.close()
        ref.close()
