"""VectorEnergyCBFSafetyWrapper: the scalar wrapper's filter and report, env by env, over a native vector env.

Attacked as the scalar filter is (tests/safety/test_default_filter_safety.py): adversarial policies at full
authority, corner and random masses, both constraints; the same episodes unfiltered violate, and the
counts through the vector env equal the counts through the scalar env, episode by episode.
"""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.vector import AutoresetMode
from vector_infos import assert_infos_equal

import safe_energy_gym  # noqa: F401  (registers the ids)
from safe_energy_gym import EnergyCBFSafetyWrapper, VectorEnergyCBFSafetyWrapper
from safe_energy_gym.bench.env import run_vector_episodes
from safe_energy_gym.bench.episodes import episode_plan, make_env, run_episode
from safe_energy_gym.bench.policies import POLICIES, make_policy
from safe_energy_gym.errors import InvalidParameterError, SafeEnergyGymError, WrapperClosedError

PEND = "safe_energy_gym/Pendulum-v0"
ARM = "safe_energy_gym/ArmReach-v0"
TOL = 1e-12
#: the batch filter whose decisions equal the scalar env's: the pendulum's compiled kernel has no tick
#: skip (free_ticks) yet, so its identification differs from the scalar env's; N scalar filters honour it
BATCH = {PEND: "loop", ARM: "auto"}
SAFETY_KEYS = {"intervened", "intervention_ticks", "u_agent", "u_applied", "certified", "uncertified_ticks",
               "solver", "fallbacks", "formulation", "peak_torque", "peak_command"}


def native(env_id, n, **kw):
    return gym.make_vec(env_id, num_envs=n, vectorization_mode="vector_entry_point", **kw)


@pytest.mark.parametrize("mode", [AutoresetMode.NEXT_STEP, AutoresetMode.SAME_STEP])
@pytest.mark.parametrize("env_id,constraint", [(PEND, "position"), (PEND, "velocity"), (ARM, "position"),
                                               (ARM, "velocity")])
def test_filtered_vector_env_equals_sync_vector_env_of_wrapped_scalar_envs(env_id, constraint, mode):
    """Safe<Name>-v0 through gym.make_vec(vector_entry_point) vs SyncVectorEnv of gym.make(Safe<Name>-v0):
    obs, rewards, truncations, info (safety arrays and episode-cost tallies included) equal, through two
    autoresets, under an outward push at corner masses (so the filter intervenes)."""
    from safe_energy_gym.safe_envs import safe_id

    sid = safe_id(env_id)
    n, steps = 4, 9
    kw = {"constraint": constraint, "max_episode_steps": steps}
    vec = native(sid, n, autoreset_mode=mode, batch=BATCH[env_id], **kw)
    sync = gym.vector.SyncVectorEnv([lambda: gym.make(sid, **kw) for _ in range(n)], autoreset_mode=mode)
    k = 1 if env_id == PEND else 2
    masses = np.array([[0.1] * k, [10.0] * k, [0.1, 10.0][:k] if k == 2 else [0.3], [2.0] * k])
    o1, _ = vec.reset(seed=3, options={"mass": masses})
    o2, _ = sync.reset(seed=[3 + i for i in range(n)])  # SyncVectorEnv has no per-env options: reset each below
    for i, env in enumerate(sync.envs):
        o2[i], _ = env.reset(seed=3 + i, options={"mass": masses[i]})
    np.testing.assert_array_equal(o1, o2)
    views = [vec.unwrapped.view(i) for i in range(n)]
    policies = [make_policy(p) for p in ("outward", "along-velocity", "outward", "bang-bang")]
    for i, p in enumerate(policies):
        p.reset(np.random.default_rng(i))
    interventions = 0
    for t in range(2 * steps + 3):
        a = np.stack([p(v) for p, v in zip(policies, views, strict=True)]).astype(np.float32)
        r1, r2 = vec.step(a), sync.step(a)
        for name, x, y in zip(("obs", "reward", "terminated", "truncated"), r1[:4], r2[:4], strict=True):
            np.testing.assert_allclose(x.astype(float), y.astype(float), rtol=0, atol=TOL, err_msg=f"step {t} {name}")
        assert_infos_equal(r1[4], r2[4], f"step {t} info")
        if "safety" in r1[4]:
            interventions += int(r1[4]["safety"]["intervention_ticks"].sum())
    assert interventions > 0, "the filter never acted: the comparison would not test it"


def _plans(env_id, n_random, seed):
    return episode_plan(n_random, list(POLICIES), seed=seed, n_links=2 if env_id == ARM else 1)


@pytest.mark.parametrize("constraint", ["position", "velocity"])
@pytest.mark.parametrize("env_id,n_random,steps", [(PEND, 5, 40), (ARM, 3, 25)])
def test_vector_adversarial_episodes_are_safe_and_count_as_through_the_scalar_env(env_id, n_random, steps,
                                                                                    constraint):
    """(5 grid + random masses) x 4 policies, one env each: zero violating episodes and zero uncertified
    ticks through the filtered vector env, the same per-episode results (violations, h_min, interventions,
    uncertified ticks, peak command) as the scalar env with the scalar wrapper; unfiltered, both violate
    identically."""
    plan = _plans(env_id, n_random, seed=2)
    runs = [("sampled/closed-form", BATCH[env_id]), ("none", None)] + ([("sampled/closed-form", "auto")]
                                                                       if env_id == PEND else [])
    for label, batch in runs:
        venv = native(env_id, len(plan), constraint=constraint)
        if label != "none":
            venv = VectorEnergyCBFSafetyWrapper(venv, batch=batch)
        got = run_vector_episodes(venv, plan, steps)
        env = make_env(env_id, constraint, label)
        want = [run_episode(env, make_policy(p), seed=s, mass=m, steps=steps) for m, p, s in plan]
        for (m, p, _), g, w in zip(plan, got, want, strict=True):
            if batch == "auto" and env_id == PEND:  # no tick skip in the kernel: safe, counts may differ
                assert g.violation_steps == 0 and g.uncertified == 0 and not g.diverged, (m, p)
                continue
            assert (g.violation_steps, g.uncertified, g.fallbacks, g.diverged, g.steps) == \
                (w.violation_steps, w.uncertified, w.fallbacks, w.diverged, w.steps), (label, m, p)
            assert g.interventions == pytest.approx(w.interventions, abs=TOL), (label, m, p)
            assert g.h_min == pytest.approx(w.h_min, rel=0, abs=TOL), (label, m, p)
            assert g.peak_torque == pytest.approx(w.peak_torque, rel=0, abs=1e-9), (label, m, p)
        bad = [(m, p) for (m, p, _), g in zip(plan, got, strict=True) if g.violated]
        if label == "none":
            assert bad, "the unfiltered episodes never violate: the attack does not bite"
        else:
            assert not bad, f"violations through the filtered vector env: {bad[:5]}"
            assert all(g.uncertified == 0 for g in got)
        venv.close()
        env.close()


def test_safety_info_has_the_scalar_keys_as_arrays_with_masks():
    n = 3
    env = VectorEnergyCBFSafetyWrapper(native(ARM, n), backend="closed-form")
    env.reset(seed=0)
    _, _, _, _, info = env.step(np.ones((n, 2), np.float32))
    s = info["safety"]
    assert SAFETY_KEYS <= set(s) and info["_safety"].all()
    assert all(s["_" + k].all() for k in SAFETY_KEYS)
    assert s["intervened"].dtype == np.bool_ and s["certified"].dtype == np.bool_
    assert s["intervention_ticks"].shape == (n,) and s["uncertified_ticks"].dtype.kind == "i"
    assert s["u_agent"].shape == (n, 2) and s["u_applied"].shape == (n, 2)
    np.testing.assert_allclose(s["u_agent"], np.tile(env.unwrapped.u_agent, (n, 1)))
    assert list(s["solver"]) == ["closed-form"] * n and list(s["formulation"]) == ["sampled"] * n
    assert np.all(s["peak_command"] >= s["peak_torque"]) and np.all(s["peak_torque"] <= 1000.0)
    assert "VectorEnergyCBFSafetyWrapper" in repr(env)


def test_vector_wrapper_lifecycle_refuses_after_close_double_wrap_and_a_replaced_hook():
    env = VectorEnergyCBFSafetyWrapper(native(PEND, 2))
    with pytest.raises(InvalidParameterError, match="already has a safety wrapper"):
        VectorEnergyCBFSafetyWrapper(env)
    with pytest.raises(InvalidParameterError, match="already has a batch torque filter"):
        VectorEnergyCBFSafetyWrapper(env.env)
    env.reset(seed=0)
    env.unwrapped.set_torque_filter_batch(None)
    with pytest.raises(SafeEnergyGymError, match="removed or replaced"):
        env.step(np.zeros((2, 1), np.float32))
    env.unwrapped.set_torque_filter_batch(env.filter)
    env.step(np.zeros((2, 1), np.float32))
    env.close()
    assert env.unwrapped.torque_filter_batch is None
    with pytest.raises(WrapperClosedError):
        env.reset(seed=0)
    with pytest.raises(WrapperClosedError):
        env.step(np.zeros((2, 1), np.float32))
    # a fresh wrapper on a fresh env works; a SyncVectorEnv (no batch hook) is refused with the fix
    VectorEnergyCBFSafetyWrapper(native(PEND, 2)).reset(seed=0)
    sync = gym.vector.SyncVectorEnv([lambda: gym.make(PEND) for _ in range(2)])
    with pytest.raises(InvalidParameterError, match="EnergyCBFSafetyWrapper"):
        VectorEnergyCBFSafetyWrapper(sync)


def test_wrong_batch_filter_size_is_refused():
    from safe_energy_gym.cbf.batch import make_batch_filter

    env = native(PEND, 3)
    bf = make_batch_filter("sampled", env.unwrapped.safety_spec, 2)
    with pytest.raises(InvalidParameterError, match="expected 3"):
        env.unwrapped.set_torque_filter_batch(bf)
    with pytest.raises(InvalidParameterError, match="BatchFilter"):
        env.unwrapped.set_torque_filter_batch(object())


def test_scalar_wrapper_behaviour_is_unchanged_by_the_vector_counterpart():
    """The scalar wrapper on the scalar env still reports Python scalars (SyncVectorEnv batches them)."""
    env = EnergyCBFSafetyWrapper(gym.make(PEND))
    env.reset(seed=0)
    _, _, _, _, info = env.step(np.ones(1, np.float32))
    s = info["safety"]
    assert isinstance(s["intervened"], bool) and isinstance(s["certified"], bool)
    assert isinstance(s["solver"], str) and s["u_agent"].shape == (1,)


@pytest.mark.parametrize("bad", [np.inf, np.nan, "shape"])
def test_a_bad_batch_filter_output_raises_a_clear_error(bad):
    from safe_energy_gym.errors import InvalidInputError

    class Bad:
        n_envs = 2

        def reset(self, mask=None):
            pass

        def filter_batch(self, q, dq, u_ref):
            return np.zeros((2, 2)) if bad == "shape" else np.full((2, 1), bad)

    env = native(PEND, 2)
    env.unwrapped.set_torque_filter_batch(Bad())
    env.reset(seed=0)
    with pytest.raises(InvalidInputError, match="filter_batch returned"):
        env.step(np.zeros((2, 1), np.float32))


def test_compiled_pendulum_batch_filter_takes_the_scalar_env_decisions():
    plan = _plans(PEND, 1, seed=2)
    venv = VectorEnergyCBFSafetyWrapper(native(PEND, len(plan)))
    got = run_vector_episodes(venv, plan, 40)
    env = make_env(PEND, "position", "sampled/closed-form")
    want = [run_episode(env, make_policy(p), seed=s, mass=m, steps=40) for m, p, s in plan]
    assert [g.h_min for g in got] == [w.h_min for w in want]


def test_bench_env_n_envs_reports_native_and_baseline_steps_per_second_and_ratios():
    from safe_energy_gym.bench.env import run, run_vector

    recs = {r["name"]: r for r in run(quick=True, n_envs=[2])}
    base = "env/Pendulum-v0/position/n2"
    for v in ("native", "native_filter", "sync", "sync_filter"):
        assert recs[f"{base}/{v}/env_steps_per_s"]["value"] > 0
        assert recs[f"{base}/{v}/step_time_p99"]["value"] >= recs[f"{base}/{v}/step_time_p50"]["value"]
    ratio = recs[f"{base}/native_filter_vs_sync_unfiltered"]
    assert ratio["unit"] == "x" and ratio["value"] == pytest.approx(
        recs[f"{base}/native_filter/env_steps_per_s"]["value"] / recs[f"{base}/sync/env_steps_per_s"]["value"])
    assert "ArmReach-v0/position/n2/native/env_steps_per_s" in " ".join(recs)
    with pytest.raises(InvalidParameterError, match="n-envs"):
        run_vector([0])
