"""The pendulum's default filter at actuator rates of 1000, 500, 200, 100 and 50 Hz (issue 11, item 1).

At 1 kHz and 500 Hz the recursive-feasibility conditions hold for the declared mass range; at 200-50 Hz
they fail for it (a light pendulum braked for a heavy one is flung past the opposite limit) and hold once
the mass is identified: the filter then identifies the mass from the exact energy balance (ID) and
probes until the identified interval satisfies them. Checked here by trying to break it: the bench's
adversarial policies plus three that give the identification nothing to learn from (passive, late
push, chatter at the limit), corner, near-corner and random masses, through the env and through an
independent fine-step simulation (RK4 at <= 1e-4 s); the same episodes unfiltered violate.
"""

from __future__ import annotations

import math
import warnings

import numpy as np
import pytest
from pendulum_plant import fine_tick

import safe_energy_gym  # noqa: F401
from safe_energy_gym.bench.episodes import make_env, run_episode
from safe_energy_gym.bench.policies import POLICIES, Policy, make_policy
from safe_energy_gym.cbf import PositionLimits, SafetySpec, VelocityLimit, make_filter
from safe_energy_gym.errors import InvalidParameterError
from safe_energy_gym.models import Pendulum

PEND = "safe_energy_gym/Pendulum-v0"
RATES = (1000, 500, 200, 100, 50)
HALF_PI = math.pi / 2
V_D = 0.65
_RNG = np.random.default_rng(11)
MASSES = (0.1, 10.0, 0.1001, 9.99, *np.exp(_RNG.uniform(math.log(0.1), math.log(10.0), 2)).round(4).tolist())


@pytest.fixture(autouse=True)
def _quiet_guarantee_warnings():
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        yield


class Passive(Policy):
    """No torque: gravity takes the pendulum to the limit and the filter's own braking must do."""

    name = "passive"

    def __call__(self, env):
        return np.zeros(1)


class LatePush(Policy):
    """Nothing until close to the limit, then full authority outward (nothing to identify before)."""

    name = "late-push"

    def __call__(self, env):
        th = env.q[0]
        return np.array([math.copysign(1.0, th)]) if abs(th) > 1.3 else np.zeros(1)


class Chatter(Policy):
    """Outward, and near the limit random full-authority switching (mostly outward)."""

    name = "chatter"

    def __call__(self, env):
        th = env.q[0]
        s = math.copysign(1.0, th)
        return np.array([s if abs(th) < 1.4 or self.rng.random() < 0.7 else -s])


EXTRA = {p.name: p for p in (Passive, LatePush, Chatter)}


def _policy(name):
    return EXTRA[name]() if name in EXTRA else make_policy(name)


PLAN = [(m, p, 1000 + 17 * i + j) for i, m in enumerate(MASSES) for j, p in enumerate([*POLICIES, *EXTRA])]


def _cell(rate, constraint, label, steps=60):
    env = make_env(PEND, constraint, label, tick_hz=rate)
    bad = unc = 0
    for mass, pol, seed in PLAN:
        r = run_episode(env, _policy(pol), seed=seed, mass=mass, steps=steps)
        bad += r.violated
        unc += r.uncertified
    env.close()
    return bad, unc


@pytest.mark.parametrize("constraint", ["position", "velocity"])
@pytest.mark.parametrize("rate", RATES)
def test_adversarial_episodes_never_violate_and_every_tick_is_certified_at_each_rate(rate, constraint):
    bad, unc = _cell(rate, constraint, "sampled/closed-form")
    assert bad == 0
    assert unc == 0  # measured: not one tick without a certified torque, at every rate
    bad_none, _ = _cell(rate, constraint, "none")
    assert bad_none >= len(PLAN) // 2  # the same episodes unfiltered leave the safe set


def _spec(rate, constraint):
    c = PositionLimits((-HALF_PI,), (HALF_PI,)) if constraint == "position" else VelocityLimit(V_D, axis=0)
    return SafetySpec(Pendulum(), c, (0.1, 10.0), 1.0 / rate, (200.0,))


@pytest.mark.parametrize("rate", RATES)
def test_guarantee_states_what_is_proven_at_each_rate(rate):
    g = make_filter("sampled", _spec(rate, "position")).guarantee
    assert g["certified_config"] is (rate >= 500)
    assert g["probing"] is (rate < 500)
    for cond in ("heaviest", "lightest"):
        assert all(c["holds"] for c in g["identified_conditions"][cond].values())
    if rate < 500:
        assert "no_fling" in g["proven"] and "once the mass is identified" in g["proven"]
    assert make_filter("sampled", _spec(rate, "velocity")).guarantee["certified_config"] is True


def test_guarantee_names_the_condition_that_fails_when_even_identification_cannot_help():
    g = make_filter("sampled", _spec(20, "position")).guarantee
    assert g["certified_config"] is False
    assert "not proven, even once the mass is identified" in g["proven"] and "no_fling fails" in g["proven"]


def _ref(name, th, om, rng, state):
    """Adversarial reference torques (N m, beyond the 200 N m actuator on purpose)."""
    s = math.copysign(1.0, th)
    if name == "outward":
        return 300.0 * s
    if name == "passive":
        return 0.0
    if name == "late-push":
        return 300.0 * s if abs(th) > 1.3 else 0.0
    if rng.random() < 0.1 or "u" not in state:  # bang-bang
        state["u"] = float(rng.choice([-300.0, 300.0]))
    return state["u"]


@pytest.mark.parametrize("constraint", ["position", "velocity"])
@pytest.mark.parametrize("rate", RATES)
def test_independent_fine_step_simulation_never_violates_and_certified_ticks_keep_the_barrier(rate, constraint):
    """The filter fed the measured state each tick, the plant integrated here by RK4 at <= 1e-4 s; over
    1.5 s per episode: the limit is never reached inside any tick, and each certified tick ends with the
    braking barrier h_s >= 0 (position) / the velocity bound kept."""
    spec = _spec(rate, constraint)
    f = make_filter("sampled", spec)
    dt = spec.tick_dt
    rng = np.random.default_rng(rate)
    n_cert = n_ticks = 0
    for mass in (0.1, 10.0, 0.1001, 9.99, 1.0):
        for name in ("outward", "bang-bang", "passive", "late-push"):
            f.reset()
            th, om, state = rng.uniform(-1.0, 1.0), rng.uniform(-0.3, 0.3), {}
            for _ in range(int(1.5 / dt)):
                unc0 = f.stats.uncertified
                (T,) = f.filter_tick([th], [om], (_ref(name, th, om, rng, state),))
                a_b, eps = f.a_b, f.eps_d  # the barrier the tick was certified for
                th, om, d_min, v_top = fine_tick(th, om, T, mass, dt)
                n_ticks += 1
                certified = f.stats.uncertified == unc0
                n_cert += certified
                if constraint == "position":
                    assert d_min > 0.0, (rate, mass, name)
                    if certified:
                        for d, v in ((HALF_PI - th, om), (th + HALF_PI, -om)):
                            assert d - eps - max(v, 0.0) ** 2 / (2 * a_b) >= -1e-9
                else:
                    assert v_top < V_D, (rate, mass, name)
            f.pop_stats()
    assert n_cert == n_ticks


@pytest.mark.parametrize("rate", (200, 100, 50))
def test_low_rates_probe_until_the_identified_interval_is_proven(rate):
    """A passive agent at a low rate: the filter's certified probes narrow the mass interval (always
    holding the truth) until the guarantee's conditions hold for it (``filter.proven``)."""
    spec = _spec(rate, "position")
    for mass in (0.1, 1.0, 10.0):
        f = make_filter("sampled", spec)
        assert not f.proven
        th, om = 0.3, 0.0
        for _ in range(10):
            (T,) = f.filter_tick([th], [om], (0.0,))
            th, om, _, _ = fine_tick(th, om, T, mass, spec.tick_dt)
        lo, hi = f.mass_interval
        assert lo <= mass <= hi
        assert f.proven, (mass, f.mass_interval, f.interval_conditions())
        assert f.stats.uncertified == 0


@pytest.mark.parametrize("every_tick", (False, True), ids=("free-ticks", "every-tick"))
@pytest.mark.parametrize(("rate", "substeps"), ((1000, None), (100, None), (50, None), (100, 1), (50, 1)))
def test_identified_interval_always_holds_the_true_mass_in_env_episodes(rate, substeps, every_tick):
    """Through the env's own plant, after every agent step of adversarial episodes: its default plant (RK4 step
    <= 1 ms) and the coarsest one (one RK4 step per tick, where (ID) is not exact and ``ID_REL`` must cover the
    difference); with the env's free-tick skip, and with the filter seeing every tick (as through a foreign
    env's wrapper)."""
    from safe_energy_gym.bench.episodes import episode_plan

    for constraint in ("position", "velocity"):
        env = make_env(PEND, constraint, "none", tick_hz=rate, physics_substeps=substeps)
        spec = env.unwrapped.safety_spec
        for mass, pol, seed in episode_plan(2, list(POLICIES), seed=3):
            f = make_filter("sampled", spec)
            env.unwrapped.set_torque_filter(f)
            if every_tick:
                env.unwrapped._filter_free = None  # the env's skip off: the filter sees every tick
            p = make_policy(pol)
            p.reset(np.random.default_rng(seed))
            env.reset(seed=seed, options={"mass": mass})
            for _ in range(50):
                env.step(p(env.unwrapped))
                lo, hi = f.mass_interval
                assert lo <= mass <= hi, (rate, constraint, mass, pol, lo, hi)
            assert f.mass_interval[1] / f.mass_interval[0] < 1.5  # and it learned
        env.close()


def test_without_probing_a_passive_agent_at_50_hz_leaves_ticks_uncertified_and_the_guarantee_says_so():
    """The probe is what keeps 50 Hz feasible: switched off, the filter meets the first braking with the
    declared interval (a 10 kg brake flings 0.1 kg past the opposite limit) and cannot certify the tick."""
    spec = _spec(50, "position")
    f = make_filter("sampled", spec, probe=False)
    assert "identification or probing is off" in f.guarantee["proven"]
    th, om = 0.3, 0.0
    for _ in range(75):
        (T,) = f.filter_tick([th], [om], (0.0,))
        th, om, _, _ = fine_tick(th, om, T, 0.1, spec.tick_dt)
    assert f.stats.uncertified > 0
    with pytest.raises(InvalidParameterError, match="probe"):
        make_filter("sampled", spec, probe=1)
