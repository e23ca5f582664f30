"""The filter at every physics step of Gymnasium MuJoCo envs: hook, costs, scales, unmodelled forces, safety."""

from __future__ import annotations

import math
import warnings

import gymnasium as gym
import mujoco
import numpy as np
import pytest
from mj_helpers import needs_general_filter, run_episode

import safe_energy_gym  # noqa: F401  (registers the ids)
from safe_energy_gym import EnergyCBFSafetyWrapper
from safe_energy_gym.bench.policies import POLICIES, make_policy
from safe_energy_gym.cbf.base import SafetyFilter
from safe_energy_gym.cbf.constraints import JointLimits, PositionLimits
from safe_energy_gym.envs.arm_reach import ArmReachEnv
from safe_energy_gym.mujoco import MujocoSafetySpec

CORNERS = [(0.1, 0.1), (10.0, 10.0), (0.1, 10.0), (10.0, 0.1)]
#: (env id, agent steps per episode): 100, 300 and 300 physics steps (the filter runs ~1 ms per tick)
ADVERSARIAL = [("safe_energy_gym/MujocoReacher-v5", 50), ("safe_energy_gym/MujocoReacherLowArmature-v5", 15),
               ("safe_energy_gym/MujocoArmReach-v0", 15)]


class PassThrough(SafetyFilter):
    """Returns the agent's torque and *claims* every tick certified (to see the hook revoke it)."""

    formulation = "pass-through"

    def __init__(self, spec):
        super().__init__(spec)
        self.calls = []
        self.guarantee = {"certified_config": True}

    def filter_tick(self, q, dq, u_ref):
        self.calls.append((tuple(q), tuple(dq), tuple(u_ref)))
        return self._record(u_ref, tuple(u_ref), True)

    discarded = 0

    def discard_tick(self):
        self.discarded += 1


def _reacher_spec(env, **kw):
    return MujocoSafetySpec.from_env(
        env, joints=["joint0", "joint1"], body="fingertip",
        limits=(PositionLimits((-0.1, -0.1), (0.25, 0.1)), JointLimits((-math.inf, -2.5), (math.inf, 2.5))),
        scale_range=(0.1, 10.0), **kw)


def test_the_filter_sees_every_physics_step_and_its_torque_is_applied():
    env = gym.make("Reacher-v5")
    spec = _reacher_spec(env)
    base = env.unwrapped
    assert base.ticks_per_step == base.frame_skip == 2 and spec.tick_dt == base.model.opt.timestep
    f = PassThrough(spec)
    base.set_torque_filter(f)
    env.reset(seed=0)
    for _ in range(5):
        before = len(f.calls)
        q0 = base.data.qpos[:2].copy()
        env.step(np.array([0.3, -0.7]))
        assert len(f.calls) == before + 2
        assert np.array_equal(np.array(f.calls[before][0]), q0)
        assert np.allclose(f.calls[before][2], (0.3 * 200.0, -0.7 * 200.0))
    assert np.allclose(base.data.ctrl, [0.3, -0.7])

    class Halve(PassThrough):
        def filter_tick(self, q, dq, u_ref):
            return self._record(u_ref, tuple(0.5 * u for u in u_ref), True)

    base.set_torque_filter(Halve(spec))
    env.step(np.array([0.8, -0.4]))
    assert np.allclose(base.data.ctrl, [0.4, -0.2])


@needs_general_filter
def test_energy_cbf_wrapper_filters_gymnasium_reacher_with_info_as_for_bundled_envs():
    env = gym.make("Reacher-v5")
    spec = _reacher_spec(env)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        wrapped = EnergyCBFSafetyWrapper(env, spec=spec)
    _, info = wrapped.reset(seed=1)
    assert set(info) >= {"scales", "mass", "h_min"}
    _, _, _, _, info = wrapped.step(wrapped.action_space.sample())
    assert {"cost", "h_min", "violation_ticks", "scales", "unmodelled_ticks", "unmodelled", "safety"} <= set(info)
    s = info["safety"]
    assert {"intervened", "u_agent", "u_applied", "certified", "solver", "fallbacks", "uncertified_ticks"} <= set(s)
    assert 0 <= s["uncertified_ticks"] <= 2 and s["certified"] == (s["uncertified_ticks"] == 0)
    # MujocoRobot has no rigorous enclosures: the configuration is not proven, and the filter says so
    g = wrapped.filter.guarantee
    assert g["certified_config"] is False and g["conditions"]["within_tick_drift"]["holds"] is False
    wrapped.close()
    assert env.unwrapped.torque_filter is None


def test_scales_are_drawn_per_episode_in_range_and_mujoco_constants_refreshed():
    env = gym.make("safe_energy_gym/MujocoReacherLowArmature-v5")
    base = env.unwrapped
    hook = base.mujoco_hook
    robot = base.safety_spec.model
    q, dq = np.array([0.4, -0.9]), np.array([1.0, 2.0])
    basis = robot.inertia_basis(q), robot.bias_basis(q, dq)
    seen = []
    for seed in range(6):
        _, info = env.reset(seed=seed)
        s = info["scales"]
        assert np.all((0.1 <= s) & (s <= 10.0))
        seen.append(tuple(s))
        m = base.model
        for g, si in zip(robot.groups, s, strict=True):
            for b in g:
                assert m.body_mass[b] == pytest.approx(hook.nominal_mass[b] * si, rel=1e-15)
                assert np.allclose(m.body_inertia[b], hook.nominal_inertia[b] * si, rtol=1e-15)
        # derived constants are not stale: the subtree masses follow the scaled masses
        sub = np.array(m.body_mass, dtype=float)
        for b in range(m.nbody - 1, 0, -1):
            sub[m.body_parentid[b]] += sub[b]
        assert np.allclose(m.body_subtreemass, sub, rtol=1e-12)
    assert len(set(seen)) == 6
    _, info = env.reset(seed=0)
    again = env.reset(seed=0)[1]["scales"]
    assert np.array_equal(info["scales"], again)  # reproducible per seed
    _, info = env.reset(options={"scales": (0.2, 7.0)})
    assert info["scales"].tolist() == [0.2, 7.0]
    _, info = env.reset(options={"mass": robot.nominal_mass[0] * 3.0})
    assert info["scales"][0] == pytest.approx(3.0)
    # the filter's model never saw any of it
    q2 = q + 1e-3
    robot.inertia_basis(q2)  # leave the cache
    for a, b in zip(basis[0][1], robot.inertia_basis(q)[1], strict=True):
        assert np.array_equal(a, b)
    assert np.array_equal(basis[1][0], robot.bias_basis(q, dq)[0])


def test_mujoco_arm_reach_agrees_with_the_bundled_arm_reach_simulator():
    """Same masses, initial state, target and torques: MuJoCo's RK4 at 1 kHz vs the bundled RK4 at the 1 kHz
    tick; the MJCF's only difference is the 1e-12 kg m^2 rotational inertia MuJoCo requires per body."""
    mj = gym.make("safe_energy_gym/MujocoArmReach-v0").unwrapped
    ref = ArmReachEnv()
    rng = np.random.default_rng(5)
    for masses in [(0.1, 10.0), (10.0, 0.1), (1.3, 0.4)]:
        obs, info = mj.reset(seed=int(rng.integers(1000)), options={"mass": masses})
        assert np.allclose(info["mass"], masses)
        obs_ref, _ = ref.reset(seed=0, options={"mass": masses, "state": (mj.q, mj.dq), "target": mj._target})
        assert np.allclose(obs, obs_ref, atol=1e-6)
        err = 0.0
        for _ in range(50):
            a = rng.uniform(-1.0, 1.0, 2).astype(np.float32)
            _, r1, _, _, i1 = mj.step(a)
            _, r2, _, _, i2 = ref.step(a)
            err = max(err, float(np.abs(mj.q - ref.q).max()))
            assert i1["cost"] == i2["cost"]
            assert r1 == pytest.approx(r2, abs=1e-6)
        assert err < 1e-6, err


@needs_general_filter
@pytest.mark.parametrize("env_id, steps", ADVERSARIAL)
def test_adversarial_policies_never_leave_the_limits_at_any_physics_step_and_unfiltered_they_do(env_id, steps):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        filtered = EnergyCBFSafetyWrapper(gym.make(env_id))
    raw = gym.make(env_id)
    bad, unfiltered_violating, episodes = [], 0, 0
    for i, name in enumerate(sorted(POLICIES)):
        for j, scales in enumerate([*CORNERS, None]):  # None: the env's own random draw
            seed = 100 * i + j
            out = run_episode(filtered, make_policy(name), seed, steps, scales)
            if out["violation_ticks"] or out["cost"] or out["unmodelled_ticks"]:
                bad.append((name, scales, out))
            raw_out = run_episode(raw, make_policy(name), seed, steps, scales, filtered=False)
            unfiltered_violating += raw_out["cost"] > 0
            episodes += 1
    assert not bad, bad
    assert unfiltered_violating >= episodes // 2, (unfiltered_violating, episodes)


def test_joint_limit_forces_are_reported_uncertified_never_trusted():
    env = gym.make("Reacher-v5")
    spec = _reacher_spec(env)
    base = env.unwrapped
    f = PassThrough(spec)
    base.set_torque_filter(f)
    env.reset(seed=0)
    limit_ticks = 0
    for _ in range(40):  # drive the elbow into MuJoCo's own range [-3, 3]
        _, _, _, _, info = env.step(np.array([0.0, 1.0]))
        st = f.pop_stats()
        limit_ticks += info["unmodelled"]["limit"]
        assert st.uncertified == info["unmodelled_ticks"]  # exactly the flagged ticks lose their certificate
    assert limit_ticks > 0 and base.mujoco_hook.total_unmodelled["limit"] == limit_ticks
    assert f.discarded == f.total_uncertified == limit_ticks  # kept out of identification too


def test_a_contact_on_the_robot_is_reported_uncertified():
    env = gym.make("Reacher-v5")
    m = env.unwrapped.model
    m.geom_contype[m.geom("target").id] = 1  # let the fingertip touch the target sphere
    spec = _reacher_spec(env)
    base = env.unwrapped
    f = PassThrough(spec)
    base.set_torque_filter(f)
    env.reset(seed=0)
    d = base.data
    d.qpos[2:4] = d.xpos[m.body("fingertip").id][:2]  # the target on the fingertip
    mujoco.mj_forward(m, d)
    f.pop_stats()
    _, _, _, _, info = env.step(np.zeros(2))
    assert info["unmodelled"]["contact"] >= 1
    assert f.pop_stats().uncertified == info["unmodelled_ticks"] >= 1


def test_velocity_mode_of_mujoco_arm_reach_declares_the_workspace():
    env = gym.make("safe_energy_gym/MujocoArmReach-v0", constraint="velocity")
    spec = env.unwrapped.safety_spec
    assert spec.workspace is not None and type(spec.constraint).__name__ == "VelocityLimit"
    _, info = env.reset(seed=2)
    assert info["h_min"] > 0.0


@pytest.mark.parametrize("env_id", ["safe_energy_gym/MujocoArmReach-v0", "safe_energy_gym/MujocoReacher-v5"])
def test_mujoco_ids_pass_gymnasium_check_env(env_id):
    from gymnasium.utils.env_checker import check_env

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        check_env(gym.make(env_id).unwrapped, skip_render_check=True)


def test_a_diverging_simulation_that_mujoco_resets_is_reported_not_hidden():
    from safe_energy_gym.mujoco.reacher import make_reacher

    # 200 N m on 0.002 kg m^2 at 10 ms steps: MuJoCo's accelerations blow up and it resets the state
    env = make_reacher(variant="low-armature", gear=200.0, timestep=0.01, frame_skip=2)
    f = PassThrough(env.safety_spec)
    env.set_torque_filter(f)
    env.reset(seed=0, options={"scales": 0.1})
    unstable = 0
    for _ in range(20):
        _, _, _, _, info = env.step(np.array([1.0, -1.0]))
        unstable += info["unmodelled"]["unstable"]
    assert unstable >= 1
    assert f.total_uncertified >= unstable


@needs_general_filter
@pytest.mark.parametrize("policy, scales", [("uniform", (0.1, 0.1)), ("along-velocity", (10.0, 0.1))])
def test_velocity_mode_keeps_the_end_effector_speed_below_its_limit(policy, scales):
    """x_e_dot <= 0.5 m/s at every physics step (uniform at (0.1, 0.1) overshot by 1.6e-4 m/s with an earlier
    state of the general filter, on the bundled ArmReach-v0 as well)."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        env = EnergyCBFSafetyWrapper(gym.make("safe_energy_gym/MujocoArmReach-v0", constraint="velocity"))
    out = run_episode(env, make_policy(policy), 3, 15, scales)
    assert out["violation_ticks"] == 0 and out["cost"] == 0.0


@needs_general_filter
def test_the_filter_never_sees_the_true_scales():
    """Same measured state and agent torque, different true scales: the same filtered torque."""
    outs = []
    for scales in [(0.1, 0.1), (10.0, 10.0), (0.1, 10.0)]:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            env = EnergyCBFSafetyWrapper(gym.make("safe_energy_gym/MujocoReacherLowArmature-v5"))
        env.reset(seed=4, options={"scales": scales})
        assert np.allclose(env.unwrapped.mujoco_hook.scales, scales)
        outs.append(env.filter.filter_tick([0.3, 1.9], [2.0, 4.0], [0.5, 0.5]))
    assert outs[0] == outs[1] == outs[2]


@needs_general_filter
@pytest.mark.xfail(strict=True, reason="issue 10's general filter (as of c6ca582): in this full-length episode "
                   "(bang-bang, masses 0.1/0.1, seed 7) 499 ticks are infeasible and the tip leaves the box at agent "
                   "step 175; the bundled ArmReachEnv with GeneralSampledFilter(env.safety_spec) (not its default "
                   "legacy arm filter) fails at the same step, states equal to 1e-12 until then: the filter, not MuJoCo")
def test_full_length_arm_episode_known_failure_of_the_general_filter():
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        env = EnergyCBFSafetyWrapper(gym.make("safe_energy_gym/MujocoArmReach-v0"))
    out = run_episode(env, make_policy("bang-bang"), 7, 180, (0.1, 0.1))
    assert out["violation_ticks"] == 0
