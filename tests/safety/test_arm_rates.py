"""The arm's default filter at lower actuator rates (issue 11 item 1), checked in a fine-step simulation.

Each rate R runs ``ArmReach-v0`` with ``tick_hz=R`` and ``physics_substeps`` so the plant's RK4 step is
1e-4 s (the filter sees the measured state once per tick and its torque is held). Adversarial policies
(outward, along-velocity, bang-bang, uniform) at the four corners of the 0.1-10 kg mass box and random
masses, box and x_e_dot limits. At 1 kHz, 500 Hz and 200 Hz: zero violations, zero uncertified ticks
at 1 kHz and 500 Hz (200 Hz: the rare ones its guarantee states), and the identified mass box holds
the true masses at every step; at 100 Hz the known failures
(``guarantee["rate"]``) must come with honest flags: every violating episode reported uncertified
ticks. The same episodes unfiltered violate.
"""

from __future__ import annotations

import math
import warnings

import gymnasium as gym
import numpy as np
import pytest

import safe_energy_gym  # noqa: F401  (registers the envs)
from safe_energy_gym.bench.episodes import run_episode
from safe_energy_gym.bench.policies import POLICIES, make_policy
from safe_energy_gym.errors import GuaranteeWarning
from safe_energy_gym.wrappers import EnergyCBFSafetyWrapper

ARM = "safe_energy_gym/ArmReach-v0"
CORNERS = [(0.1, 0.1), (0.1, 10.0), (10.0, 0.1), (10.0, 10.0)]
N_RANDOM, STEPS = 6, 60  # (4 corners + 6 random) x 4 policies = 40 episodes per rate and limit


@pytest.fixture(autouse=True)
def _quiet():
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", GuaranteeWarning)
        yield


def _plan(seed):
    rng = np.random.default_rng(seed)
    masses = CORNERS + [tuple(float(x) for x in np.exp(rng.uniform(math.log(0.1), math.log(10.0), 2)))
                        for _ in range(N_RANDOM)]
    return [(m, p, seed * 1009 + 31 * i + j) for i, m in enumerate(masses) for j, p in enumerate(POLICIES)]


def _run(tick_hz, constraint, filtered, seed=11):
    substeps = max(1, round(1.0 / tick_hz / 1e-4))  # the plant's RK4 step: 1e-4 s
    env = gym.make(ARM, constraint=constraint, tick_hz=tick_hz, physics_substeps=substeps)
    if filtered:
        env = EnergyCBFSafetyWrapper(env)
    out = [(m, p, run_episode(env, make_policy(p), seed=s, mass=m, steps=STEPS)) for m, p, s in _plan(seed + tick_hz)]
    guarantee = env.filter.guarantee if filtered else None
    env.close()
    return out, guarantee


@pytest.mark.parametrize("constraint", ["position", "velocity"])
@pytest.mark.parametrize("tick_hz", [1000, 500, 200])
def test_arm_filter_has_zero_violations_and_certifies_its_ticks_at_supported_rates(tick_hz, constraint):
    results, g = _run(tick_hz, constraint, filtered=True)
    assert g["rate"]["failing_condition"] is None and "0 violations" in g["rate"]["status"]
    bad = [(m, p, r.h_min, r.uncertified) for m, p, r in results if r.violated]
    assert not bad, f"violations at {tick_hz} Hz: {bad[:5]}"
    unc = [(m, p, r.uncertified) for m, p, r in results if r.uncertified]
    # 1 kHz, 500 Hz: none in 560 bench episodes; 200 Hz: 3 ticks in 2 of 560 (its guarantee says so)
    allowed = 0 if tick_hz >= 500 else 2
    assert len(unc) <= allowed, f"uncertified ticks at {tick_hz} Hz: {unc[:5]}"


@pytest.mark.parametrize("tick_hz,substeps", [(200, 1), (200, 50), (100, 1)])
def test_identified_mass_box_holds_the_true_masses_at_every_step_at_lower_rates(tick_hz, substeps):
    """The identification's error model at coarse ticks, with the plant integrated at the tick (a coarse
    RK4, the case its skip rule guards) and finely: the true masses never leave the box."""
    env = EnergyCBFSafetyWrapper(gym.make(ARM, constraint="position", tick_hz=tick_hz, physics_substeps=substeps))
    f, checked, narrowed = env.filter, 0, 0
    for m, p, s in _plan(5 + tick_hz)[::2]:
        pol = make_policy(p)
        pol.reset(np.random.default_rng(s))
        env.reset(seed=s, options={"mass": m})
        truth = env.unwrapped._masses
        for _ in range(30):
            env.step(pol(env.unwrapped))
            b = f.mass_box
            assert b[0] - 1e-12 <= truth[0] <= b[1] + 1e-12 and b[2] - 1e-12 <= truth[1] <= b[3] + 1e-12, (m, p, b)
            checked += 1
        narrowed += b[1] / b[0] < 1.5 and b[3] / b[2] < 1.5
    env.close()
    assert checked == 600 and narrowed >= 10, narrowed


@pytest.mark.parametrize("constraint", ["position", "velocity"])
def test_arm_filter_at_100_hz_reports_every_violation_as_uncertified_and_names_the_failing_condition(constraint):
    results, g = _run(100, constraint, filtered=True)
    assert g["rate"]["failing_condition"] and "feasibility" in g["rate"]["failing_condition"]
    assert g["certified_config"] is False
    bad = [(m, p, r.h_min, r.uncertified) for m, p, r in results if r.violated]
    assert all(unc > 0 for *_, unc in bad), f"a violating episode claimed every tick certified: {bad}"
    # the known failures stay rare (1 of 280 in the bench): far below the unfiltered share
    assert len(bad) <= len(results) // 10, f"{len(bad)} of {len(results)} episodes violate at 100 Hz: {bad[:5]}"


@pytest.mark.parametrize("constraint", ["position", "velocity"])
@pytest.mark.parametrize("tick_hz", [500, 200, 100])
def test_same_episodes_violate_without_the_filter_at_each_rate(tick_hz, constraint):
    results, _ = _run(tick_hz, constraint, filtered=False)
    share = np.mean([r.violated for *_, r in results])
    assert share > 0.3, f"only {share:.0%} of unfiltered episodes violated at {tick_hz} Hz: the test would not bite"


def test_guarantee_names_what_holds_per_rate():
    from safe_energy_gym.cbf import make_filter

    rates = {}
    for hz in (1000, 500, 200, 100):
        env = gym.make(ARM, tick_hz=hz).unwrapped
        rates[hz] = make_filter("sampled", env.safety_spec).guarantee["rate"]
    assert [rates[hz]["tick_hz"] for hz in rates] == [1000.0, 500.0, 200.0, 100.0]
    assert all(rates[hz]["failing_condition"] is None for hz in (1000, 500, 200))
    assert rates[100]["failing_condition"] is not None and "feasibility" in rates[100]["failing_condition"]
    assert "known failures" in rates[100]["status"] and not any(r["proven"] for r in rates.values())
    env = gym.make(ARM, tick_hz=25, agent_hz=25).unwrapped
    assert "not measured" in make_filter("sampled", env.safety_spec).guarantee["rate"]["status"]
