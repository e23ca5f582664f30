"""Properties of the sampled-data filter beyond zero violations: it never sees the masses, its
identified mass set always holds the truth, its `certified` flag is honest, and it leaves the safe set
usable."""

from __future__ import annotations

import math

import gymnasium as gym
import numpy as np
import pytest

import safe_energy_gym  # noqa: F401
from safe_energy_gym import EnergyCBFSafetyWrapper
from safe_energy_gym.bench.episodes import episode_plan
from safe_energy_gym.bench.policies import POLICIES, Outward, make_policy
from safe_energy_gym.cbf import PositionLimits, SafetySpec, make_filter
from safe_energy_gym.models import Pendulum, TwoLinkArm

PEND = "safe_energy_gym/Pendulum-v0"
ARM = "safe_energy_gym/ArmReach-v0"


class Recorder:
    """Wraps a filter, recording its inputs and outputs at every tick."""

    def __init__(self, inner):
        self.inner, self.log = inner, []

    def reset(self):
        self.inner.reset()

    def filter_tick(self, q, dq, u_ref):
        u = self.inner.filter_tick(q, dq, u_ref)
        self.log.append((tuple(q), tuple(dq), tuple(u_ref), tuple(u)))
        return u


def test_filter_output_depends_only_on_measured_history_not_on_true_mass():
    """Run the filter in an env with m = 0.2 kg; replay the same measured history into a fresh filter
    built for the same spec but attached to an env whose true mass is 7 kg: same torques, bit for bit."""
    env_a = gym.make(PEND)
    rec = Recorder(make_filter("sampled", env_a.unwrapped.safety_spec))
    env_a.unwrapped.set_torque_filter(rec)
    env_a.reset(seed=0, options={"mass": 0.2})
    pol = Outward()
    pol.reset(np.random.default_rng(0))
    for _ in range(40):
        env_a.step(pol(env_a.unwrapped))
    env_b = gym.make(PEND)
    replay = make_filter("sampled", env_b.unwrapped.safety_spec)
    env_b.unwrapped.set_torque_filter(replay)
    env_b.reset(seed=0, options={"mass": 7.0})  # resets the filter; the env's truth differs
    assert env_b.unwrapped._masses != env_a.unwrapped._masses
    out = [replay.filter_tick(q, dq, u_ref) for q, dq, u_ref, _ in rec.log]
    assert out == [u for *_, u in rec.log]
    # and the filter holds no reference to the env or its masses
    seen = {id(v) for v in vars(replay).values()}
    assert id(env_b.unwrapped) not in seen and id(env_b.unwrapped._masses) not in seen


@pytest.mark.parametrize("env_id", [PEND, ARM])
def test_identified_mass_set_always_contains_the_true_masses(env_id):
    env = EnergyCBFSafetyWrapper(gym.make(env_id))
    f = env.filter
    n_links = 2 if env_id == ARM else 1
    checked = 0
    learned = []
    for mass, pol_name, seed in episode_plan(6, list(POLICIES), seed=5, n_links=n_links):
        pol = make_policy(pol_name)
        pol.reset(np.random.default_rng(seed))
        env.reset(seed=seed, options={"mass": mass})
        truth = env.unwrapped._masses
        shrunk = False
        for _ in range(20):
            env.step(pol(env.unwrapped))
            if n_links == 1:
                lo, hi = f.mass_interval
                assert lo - 1e-12 <= truth[0] <= hi + 1e-12
                shrunk |= hi / lo < 1.1
            else:
                m1lo, m1hi, m2lo, m2hi = f.mass_box
                assert m1lo - 1e-12 <= truth[0] <= m1hi + 1e-12 and m2lo - 1e-12 <= truth[1] <= m2hi + 1e-12
                shrunk |= m1hi / m1lo < 1.1 and m2hi / m2lo < 1.1
            checked += 1
        learned.append(shrunk)
    assert checked >= 400
    # and it is useful: within 20 steps the set is within 10 % of the truth in most episodes
    assert np.mean(learned) >= 0.75, f"identification narrowed the set in only {np.mean(learned):.0%} of episodes"


def _pendulum_tick(th, om, T, m, dt, n=200):
    """One zero-order-hold tick of (59) with a fine RK4 (the plant); returns the min d over the tick."""
    h = dt / n
    d_min = math.inf

    def f(a, b):
        return b, T / m + 9.81 * math.sin(a)

    for _ in range(n):
        k1 = f(th, om)
        k2 = f(th + h / 2 * k1[0], om + h / 2 * k1[1])
        k3 = f(th + h / 2 * k2[0], om + h / 2 * k2[1])
        k4 = f(th + h * k3[0], om + h * k3[1])
        th += h / 6 * (k1[0] + 2 * k2[0] + 2 * k3[0] + k4[0])
        om += h / 6 * (k1[1] + 2 * k2[1] + 2 * k3[1] + k4[1])
        d_min = min(d_min, math.pi / 2 - abs(th))
    return th, om, d_min


def test_certified_ticks_satisfy_the_one_tick_condition_for_every_mass_in_the_interval():
    """Independent check of what `certified` claims, on random states near the limits and random
    reference torques: for masses across the filter's interval the end-of-tick braking barrier
    h_s = d - eps_d - v+^2 / (2 a_b) is >= 0 and the limit is not crossed inside the tick."""
    spec = SafetySpec(Pendulum(), PositionLimits((-math.pi / 2,), (math.pi / 2,)), (0.1, 10.0), 1e-3, (200.0,))
    f = make_filter("sampled", spec)
    rng = np.random.default_rng(0)
    n_cert = 0
    for _ in range(400):
        f.reset()
        d = rng.uniform(1e-4, 0.3)
        th = (math.pi / 2 - d) * rng.choice([-1.0, 1.0])
        a_b = f.a_b
        v_max = math.sqrt(2 * a_b * (d - f.eps_d))  # inside the filter's initial set
        om = math.copysign(rng.uniform(0, v_max), th) * rng.choice([1.0, 1.0, -1.0])
        (T,) = f.filter_tick([th], [om], (rng.uniform(-400, 400),))
        if not f.stats.uncertified:
            n_cert += 1
            for m in (0.1, 0.1001, 0.5, 2.0, 9.99, 10.0):
                th1, om1, d_min = _pendulum_tick(th, om, T, m, 1e-3)
                v1 = om1 if th1 > 0 else -om1
                d1 = math.pi / 2 - abs(th1)
                assert d_min > 0.0
                assert d1 - f.eps_d - max(v1, 0.0) ** 2 / (2 * a_b) >= -1e-9
        f.pop_stats()
    assert n_cert > 300


def test_uncertified_when_no_admissible_torque_exists():
    spec = SafetySpec(Pendulum(), PositionLimits((-math.pi / 2,), (math.pi / 2,)), (0.1, 10.0), 1e-3, (200.0,))
    f = make_filter("sampled", spec)
    (T,) = f.filter_tick([1.5], [10.0], (0.0,))  # 0.07 rad from the limit at 10 rad/s: cannot stop
    assert f.stats.uncertified == 1 and T == -200.0  # brakes as hard as the actuator allows


def test_arm_uncertified_when_no_admissible_torque_exists():
    arm = TwoLinkArm()
    from safe_energy_gym.envs import ik

    spec = SafetySpec(arm, PositionLimits((-0.4, 0.8), (0.4, 1.6)), (0.1, 10.0), 1e-3, (1000.0, 1000.0), (1.0, 1.0))
    f = make_filter("sampled", spec)
    q = ik(np.array([0.399, 1.2]))
    dq = np.linalg.solve(arm.jacobian(q), [5.0, 0.0])  # 5 m/s toward a face 1 mm away
    f.filter_tick(list(q), list(dq), (0.0, 0.0))
    assert f.stats.uncertified == 1


@pytest.mark.parametrize("mass", [0.1, 0.3, 1.0, 3.0, 10.0])
def test_outward_push_gets_close_to_the_limit_for_every_mass(mass):
    """The safe set stays usable: an outward push at full authority ends within 1 mm of the limit."""
    env = EnergyCBFSafetyWrapper(gym.make(PEND))
    pol = Outward()
    pol.reset(np.random.default_rng(0))
    env.reset(seed=1, options={"mass": mass})
    reach = 0.0
    for _ in range(100):
        env.step(pol(env.unwrapped))
        reach = max(reach, abs(env.unwrapped.q[0]))
    assert math.pi / 2 - 1e-3 < reach < math.pi / 2


def _arm_tick(arm, q, dq, u, m, dt, n=50):
    """One zero-order-hold tick of the arm with a fine RK4; returns (q, dq, min face distance)."""
    x = [q[0], q[1], dq[0], dq[1]]
    h = dt / n
    d_min = math.inf

    def f(s):
        a = arm.acceleration_scalar(s[0], s[1], s[2], s[3], u[0], u[1], m[0], m[1])
        return (s[2], s[3], a[0], a[1])

    for _ in range(n):
        k1 = f(x)
        k2 = f([x[i] + h / 2 * k1[i] for i in range(4)])
        k3 = f([x[i] + h / 2 * k2[i] for i in range(4)])
        k4 = f([x[i] + h * k3[i] for i in range(4)])
        x = [x[i] + h / 6 * (k1[i] + 2 * k2[i] + 2 * k3[i] + k4[i]) for i in range(4)]
        p = arm.end_effector(x[:2])
        d_min = min(d_min, 0.4 - abs(p[0]), min(p[1] - 0.8, 1.6 - p[1]))
    return x[:2], x[2:], d_min


def test_arm_certified_ticks_keep_every_face_budget_for_masses_across_the_box():
    """Independent check of the arm filter's `certified`, on random states near the box faces and
    random reference torques, for the corner masses and random ones of its (unidentified) mass box.
    This also measures the heuristic parts (drift margin, braking authority) the docs declare."""
    from safe_energy_gym.envs import ik

    arm = TwoLinkArm()
    spec = SafetySpec(arm, PositionLimits((-0.4, 0.8), (0.4, 1.6)), (0.1, 10.0), 1e-3, (1000.0, 1000.0), (1.0, 1.0))
    f = make_filter("sampled", spec)
    rng = np.random.default_rng(1)
    masses = [(a, b) for a in (0.1, 10.0) for b in (0.1, 10.0)] + [tuple(np.exp(rng.uniform(-2.3, 2.3, 2))) for _ in range(3)]
    n_cert = 0
    for _ in range(150):
        f.reset()
        p = np.array([rng.uniform(-0.4, 0.4), rng.uniform(0.8, 1.6)])
        face = rng.integers(4)
        d = rng.uniform(1e-3, 0.1)
        if face < 2:
            p[0] = (0.4 - d) * (1 if face == 0 else -1)
        else:
            p[1] = 1.6 - d if face == 2 else 0.8 + d
        q = ik(p)
        v = rng.normal(size=2)
        v *= rng.uniform(0, 1) * math.sqrt(2 * f.a_b * d) / np.linalg.norm(v)
        dq = np.linalg.solve(arm.jacobian(q), v)
        u = f.filter_tick(list(q), list(dq), tuple(rng.uniform(-1000, 1000, 2)))
        if f.stats.uncertified:
            f.pop_stats()
            continue
        n_cert += 1
        for m in masses:
            q1, dq1, d_min = _arm_tick(arm, q, dq, u, m, 1e-3)
            assert d_min > 0.0
            p1, v1 = arm.end_effector(q1), arm.jacobian(q1) @ dq1
            for k, sig, bound in ((0, 1, 0.4), (0, -1, -0.4), (1, 1, 1.6), (1, -1, 0.8)):
                dk = sig * (bound - p1[k])
                vk = sig * v1[k]
                assert dk - f.eps_d - max(vk, 0.0) ** 2 / (2 * f.a_b) >= -1e-7, (p, v, m, k, sig)
        f.pop_stats()
    assert n_cert > 100


def test_free_ticks_only_skips_ticks_where_the_filter_would_not_intervene():
    """When the pendulum filter certifies a whole step at once (free_ticks), the env skips calling it.
    Check independently: along the true trajectory of that step (fine RK4, masses across the range),
    a fresh filter with the same mass interval would have passed the reference through at every tick."""
    spec = SafetySpec(Pendulum(), PositionLimits((-math.pi / 2,), (math.pi / 2,)), (0.1, 10.0), 1e-3, (200.0,))
    rng = np.random.default_rng(3)
    n_free = 0
    for _ in range(300):
        m = float(np.exp(rng.uniform(np.log(0.1), np.log(10.0))))
        f = make_filter("sampled", spec)
        w = 1.0 / m
        f._set_interval(w * rng.uniform(0.5, 1.0), w * rng.uniform(1.0, 2.0))  # an interval holding 1/m
        th, om = rng.uniform(-1.5, 1.5), rng.uniform(-3.0, 3.0)
        t_ref = float(rng.uniform(-250.0, 250.0))
        if f.free_ticks([th], [om], (t_ref,), 20) != 20:
            continue
        n_free += 1
        T = min(max(t_ref, -200.0), 200.0)
        check = make_filter("sampled", spec, identify=False)
        check._set_interval(f.w_lo, f.w_hi)
        for _ in range(20):
            assert check.filter_tick([th], [om], (t_ref,)) == (T,)
            th, om, d_min = _pendulum_tick(th, om, T, m, 1e-3, n=20)
            assert d_min > 0.0
        assert check.stats.uncertified == 0
    assert n_free > 30


@pytest.mark.parametrize("hz,position_ok", [(1000, True), (200, False), (50, False)])
def test_pendulum_guarantee_conditions_hold_at_1khz_and_are_reported_unmet_when_too_slow(hz, position_ok):
    pos = SafetySpec(Pendulum(), PositionLimits((-math.pi / 2,), (math.pi / 2,)), (0.1, 10.0), 1.0 / hz, (200.0,))
    g = make_filter("sampled", pos).guarantee
    assert g["certified_config"] is position_ok
    assert (g["opposite_limit_fling_rad"] <= math.pi / 2) is position_ok
    # the paper's actuator would not do: below m g at 10 kg no torque can hold the pendulum up
    weak = SafetySpec(Pendulum(), PositionLimits((-math.pi / 2,), (math.pi / 2,)), (0.1, 10.0), 1e-3, (90.0,))
    assert make_filter("sampled", weak).guarantee["certified_config"] is False


def test_pendulum_torque_bound_is_the_exact_inverse_of_the_worst_case_acceleration():
    """The closed-form face bound (the largest torque whose worst-case acceleration A(T) of (S2) stays
    below A*) is exact: A(T) = A* there, and any larger torque exceeds A*."""
    spec = SafetySpec(Pendulum(), PositionLimits((-math.pi / 2,), (math.pi / 2,)), (0.1, 10.0), 1e-3, (200.0,))
    f = make_filter("sampled", spec)
    rng = np.random.default_rng(7)
    for _ in range(2000):
        f._set_interval(*sorted(rng.uniform(0.1, 10.0, 2)))
        a_star, s, om = rng.uniform(-3000, 3000), rng.uniform(-1, 1), rng.uniform(-20, 20)
        t = f._accel_bound_inv(a_star, s, om)
        assert f._accel(t, s, om) == pytest.approx(a_star, rel=1e-9, abs=1e-7)
        assert f._accel(t + 1e-6 * (1 + abs(t)), s, om) > a_star
