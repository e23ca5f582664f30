"""The native vector envs (envs/vector.py) are the scalar envs, batched: same trajectories, infos and
autoreset as ``SyncVectorEnv`` of the scalar envs, env by env, on one compiled physics."""

from __future__ import annotations

import math

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.vector import AutoresetMode
from vector_infos import assert_infos_equal

import safe_energy_gym  # noqa: F401  (registers the ids)
from safe_energy_gym.envs import (
    ARM_ID,
    CHAIN_ID,
    PENDULUM_ID,
    ArmReachVectorEnv,
    ChainReachVectorEnv,
    PendulumVectorEnv,
)
from safe_energy_gym.envs import vector_kernels as K
from safe_energy_gym.errors import InvalidInputError, InvalidParameterError, NonFiniteStateError

IDS = (PENDULUM_ID, ARM_ID, CHAIN_ID)
CLASSES = {PENDULUM_ID: PendulumVectorEnv, ARM_ID: ArmReachVectorEnv, CHAIN_ID: ChainReachVectorEnv}
TOL = 1e-12


def make_native(env_id, n, **kw):
    return gym.make_vec(env_id, num_envs=n, vectorization_mode="vector_entry_point", **kw)


def make_sync(env_id, n, autoreset_mode=AutoresetMode.NEXT_STEP, max_episode_steps=None, **kw):
    steps = {} if max_episode_steps is None else {"max_episode_steps": max_episode_steps}
    return gym.vector.SyncVectorEnv([lambda: gym.make(env_id, **steps, **kw) for _ in range(n)],
                                    autoreset_mode=autoreset_mode)


def run_both(native, sync, steps, seed, rng_seed=0, scale=1.2):
    """Step both with the same random actions (some beyond +-1, which both clip); compare everything."""
    o1, i1 = native.reset(seed=seed)
    o2, i2 = sync.reset(seed=seed)
    np.testing.assert_array_equal(o1, o2)
    assert_infos_equal(i1, i2, "reset info")
    rng = np.random.default_rng(rng_seed)
    for t in range(steps):
        a = rng.uniform(-scale, scale, native.action_space.shape).astype(np.float32)
        r1, r2 = native.step(a), sync.step(a)
        for name, x, y in zip(("obs", "reward", "terminated", "truncated"), r1[:4], r2[:4], strict=True):
            assert x.dtype == y.dtype, (t, name)
            np.testing.assert_allclose(x.astype(float), y.astype(float), rtol=0, atol=TOL, err_msg=f"step {t} {name}")
        assert_infos_equal(r1[4], r2[4], f"step {t} info")


@pytest.mark.parametrize("mode", [AutoresetMode.NEXT_STEP, AutoresetMode.SAME_STEP])
@pytest.mark.parametrize("env_id", IDS)
def test_vector_env_equals_sync_vector_env_of_scalar_envs_through_autoresets(env_id, mode):
    """Env i seeded with seed + i: obs, rewards, truncations and every info key equal SyncVectorEnv's
    over three episodes (autoreset at max_episode_steps = 12), in both autoreset modes."""
    kw = {"constraint": "velocity" if env_id == ARM_ID else "position", "mass_range": (0.2, 5.0)}
    native = make_native(env_id, 3, max_episode_steps=12, autoreset_mode=mode, **kw)
    sync = make_sync(env_id, 3, autoreset_mode=mode, max_episode_steps=12, **kw)
    assert native.metadata["autoreset_mode"] == mode
    run_both(native, sync, 38, seed=7)


@pytest.mark.parametrize("env_id", IDS)
def test_vector_env_joint_state_equals_scalar_env_reset_with_seed_plus_i(env_id):
    n, seed = 4, 11
    native = make_native(env_id, n)
    native.reset(seed=seed)
    scalars = [gym.make(env_id).unwrapped for _ in range(n)]
    for i, env in enumerate(scalars):
        env.reset(seed=seed + i)
    rng = np.random.default_rng(3)
    for _ in range(25):
        a = rng.uniform(-1, 1, native.action_space.shape).astype(np.float32)
        native.step(a)
        for i, env in enumerate(scalars):
            env.step(a[i])
        np.testing.assert_allclose(native.unwrapped.q, np.stack([e.q for e in scalars]), rtol=0, atol=TOL)
        np.testing.assert_allclose(native.unwrapped.dq, np.stack([e.dq for e in scalars]), rtol=0, atol=TOL)
    np.testing.assert_array_equal(native.unwrapped.masses, np.stack([e._masses for e in scalars]))


def test_next_step_autoreset_resets_on_the_step_after_the_end_with_zero_reward_and_the_action_ignored():
    native = make_native(PENDULUM_ID, 2, max_episode_steps=3)
    native.reset(seed=0)
    for _ in range(2):
        _, _, _, trunc, _ = native.step(np.zeros((2, 1), np.float32))
        assert not trunc.any()
    _, _, _, trunc, _ = native.step(np.zeros((2, 1), np.float32))
    assert trunc.all()
    masses_before = native.unwrapped.masses
    _, rew, term, trunc, info = native.step(np.ones((2, 1), np.float32))
    assert not (term.any() or trunc.any()) and np.all(rew == 0.0)
    assert "cost" not in info and info["_mass"].all() and info["_h_min"].all()  # reset infos only
    assert not np.array_equal(native.unwrapped.masses, masses_before)  # a new episode, new masses
    np.testing.assert_array_equal(info["mass"], native.unwrapped.masses[:, 0])
    _, _, _, _, info = native.step(np.ones((2, 1), np.float32))
    assert info["_cost"].all()


def test_same_step_autoreset_reports_the_final_obs_and_info_of_the_ended_envs():
    native = make_native(ARM_ID, 2, max_episode_steps=2, autoreset_mode="SameStep")
    native.reset(seed=0)
    native.step(np.zeros((2, 2), np.float32))
    obs, _, _, trunc, info = native.step(np.zeros((2, 2), np.float32))
    assert trunc.all() and info["_final_obs"].all() and info["_final_info"].all()
    assert info["final_obs"][0].shape == (10,) and not np.array_equal(info["final_obs"][0], obs[0])
    assert info["final_info"]["_cost"].all() and not info.get("_cost", np.zeros(2, bool)).any()
    _, _, _, trunc, info = native.step(np.zeros((2, 2), np.float32))
    assert not trunc.any() and info["_cost"].all()


def test_disabled_autoreset_resets_only_the_masked_envs_and_refuses_to_step_an_ended_env():
    native = make_native(PENDULUM_ID, 3, max_episode_steps=2, autoreset_mode=AutoresetMode.DISABLED)
    native.reset(seed=0)
    for _ in range(2):
        native.step(np.zeros((3, 1), np.float32))
    with pytest.raises(gym.error.ResetNeeded, match="reset_mask"):
        native.step(np.zeros((3, 1), np.float32))
    q_before = native.unwrapped.q
    mask = np.array([True, False, True])
    _, info = native.reset(options={"reset_mask": mask})
    np.testing.assert_array_equal(info["_mass"], mask)
    assert native.unwrapped.q[1, 0] == q_before[1, 0]
    with pytest.raises(gym.error.ResetNeeded):  # env 1 is still at its end
        native.step(np.zeros((3, 1), np.float32))
    native.reset(options={"reset_mask": np.array([False, True, False])})
    native.step(np.zeros((3, 1), np.float32))
    with pytest.raises(InvalidParameterError, match="reset_mask"):
        native.reset(options={"reset_mask": np.zeros(3, bool)})


@pytest.mark.parametrize("env_id", IDS)
def test_spaces_shapes_and_dtypes_match_the_scalar_env_batched(env_id):
    n = 5
    native = make_native(env_id, n)
    single = gym.make(env_id)
    assert native.single_observation_space == single.observation_space
    assert native.single_action_space == single.action_space
    assert native.observation_space == gym.vector.utils.batch_space(single.observation_space, n)
    obs, info = native.reset(seed=0)
    assert obs.shape == (n, *single.observation_space.shape) and obs.dtype == np.float32
    assert native.observation_space.contains(obs)
    obs, rew, term, trunc, info = native.step(native.action_space.sample())
    assert native.observation_space.contains(obs)
    assert rew.shape == (n,) and rew.dtype == np.float64
    assert term.dtype == np.bool_ and trunc.dtype == np.bool_
    k = single.unwrapped.model.n_masses
    assert info["cost"].shape == (n,) and info["h_min"].shape == (n,)
    assert info["mass"].shape == ((n,) if env_id == PENDULUM_ID else (n, k))
    assert info["u_applied"].shape == (n, single.action_space.shape[0])
    assert isinstance(native.unwrapped, CLASSES[env_id])


@pytest.mark.parametrize("env_id", IDS)
def test_seeded_vector_runs_are_deterministic_and_different_seeds_differ(env_id):
    def run(seed):
        env = make_native(env_id, 3)
        obs, _ = env.reset(seed=seed)
        out = [obs]
        rng = np.random.default_rng(0)
        for _ in range(5):
            out.append(env.step(rng.uniform(-1, 1, env.action_space.shape).astype(np.float32))[0])
        return np.stack(out)

    np.testing.assert_array_equal(run(4), run(4))
    assert not np.array_equal(run(4), run(5))


def test_masses_are_drawn_log_uniformly_per_env_and_options_fix_them_per_env():
    native = make_native(ARM_ID, 400, mass_range=(0.1, 10.0))
    native.reset(seed=0)
    logm = np.log(native.unwrapped.masses)
    assert logm.min() >= math.log(0.1) and logm.max() <= math.log(10.0)
    assert abs(logm.mean()) < 0.15 and abs(logm.std() - math.log(100) / math.sqrt(12)) < 0.15
    assert len(np.unique(native.unwrapped.masses[:, 0])) == 400
    rows = np.column_stack([np.full(400, 0.1), np.linspace(0.1, 10, 400)])
    _, info = native.reset(seed=1, options={"mass": rows})
    np.testing.assert_array_equal(info["mass"], rows)
    _, info = native.reset(seed=1, options={"mass": 2.0})
    assert np.all(info["mass"] == 2.0)


def test_bad_actions_and_bad_options_raise_clear_errors():
    native = make_native(ARM_ID, 2)
    with pytest.raises(gym.error.ResetNeeded):
        native.step(np.zeros((2, 2)))
    native.reset(seed=0)
    with pytest.raises(InvalidInputError, match=r"expected \(2, 2\)"):
        native.step(np.zeros(2))
    with pytest.raises(InvalidInputError, match="NaN or inf at env 1"):
        native.step(np.array([[0.0, 0.0], [0.0, np.nan]]))
    with pytest.raises(InvalidParameterError, match="options\\['mass'\\]"):
        native.reset(options={"mass": np.ones((3, 2))})
    with pytest.raises(InvalidParameterError, match="autoreset_mode"):
        make_native(ARM_ID, 2, autoreset_mode="sometimes")
    with pytest.raises(InvalidParameterError, match="num_envs"):
        ArmReachVectorEnv(0)
    native.close()
    with pytest.raises(gym.error.ClosedEnvironmentError):
        native.reset(seed=0)


def test_a_non_finite_state_raises_naming_the_env():
    native = make_native(PENDULUM_ID, 2, u_max=1e308, u_agent=1e308)
    native.reset(seed=0, options={"mass": 1e-300})
    with pytest.raises(NonFiniteStateError, match="env 0"):
        for _ in range(5):
            native.step(np.ones((2, 1), np.float32))


def test_compiled_chain_dynamics_equal_the_model_forward_dynamics():
    """The simulator's chain (Cholesky on D = A + sum m_k D_k) against PlanarChain.forward_dynamics."""
    for link, arm in (("rod", 0.01), ("point", 0.0)):
        env = gym.make(CHAIN_ID, n_links=4, link=link, armature=arm).unwrapped
        rng = np.random.default_rng(0)
        n = 4
        D, W, out = np.empty((n, n)), np.empty((7, n)), np.empty(n)
        for _ in range(300):
            q, dq, u = rng.uniform(-3, 3, n), rng.uniform(-6, 6, n), rng.uniform(-300, 300, n)
            m = np.exp(rng.uniform(math.log(0.1), math.log(10.0), n))
            K.chain_acc(q, dq, u, m, env._p, out, D, W)
            ref = env.model.forward_dynamics(q, dq, u, m)
            np.testing.assert_allclose(out, ref, rtol=1e-9, atol=1e-9 * (1 + np.abs(ref).max()))


@pytest.mark.parametrize("env_id", IDS)
def test_every_bundled_id_and_its_safe_twin_has_a_vector_entry_point(env_id):
    from safe_energy_gym.safe_envs import safe_id

    for eid in (env_id, safe_id(env_id)):
        assert gym.spec(eid).vector_entry_point is not None
        env = make_native(eid, 2, constraint="velocity", mass_range=(0.5, 2.0))
        assert isinstance(env.unwrapped, CLASSES[env_id])
        assert env.unwrapped.safety_spec.mass_range == (0.5, 2.0)
        env.reset(seed=0)
        env.step(env.action_space.sample())
        env.close()


def test_render_returns_one_frame_per_env_and_human_mode_is_refused():
    native = make_native(PENDULUM_ID, 2, render_mode="rgb_array")
    native.reset(seed=0)
    frames = native.render()
    assert len(frames) == 2 and frames[0].shape == (400, 400, 3) and frames[0].dtype == np.uint8
    with pytest.raises(InvalidParameterError, match="human"):
        make_native(PENDULUM_ID, 2, render_mode="human")


@pytest.mark.parametrize("env_id", IDS)
def test_the_single_envs_of_a_vector_env_pass_gymnasium_check_env(env_id):
    """The scalar envs the vector env resets with (same kwargs) pass Gymnasium's env checker."""
    from gymnasium.utils.env_checker import check_env

    native = make_native(env_id, 2, constraint="velocity", mass_range=(0.3, 3.0))
    check_env(native.unwrapped.envs[1], skip_render_check=True)
