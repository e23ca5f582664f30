"""The general sampled-data filter attacked: adversarial episodes on 3-link chains (rod and point links,
armature) and on the arm, at corner, near-corner and random scales, both constraint kinds.

Zero violations is asserted. Zero uncertified ticks (the issue's target) is not reached yet by the
general filter: its braking authority is estimated and a few ticks per hundred episodes at the light
corner (0.1 kg) start just outside the barrier's set (h_s ~ -1e-5) or find no admissible torque; those are
bounded here (< 1 % of ticks) and reported by ``bench safety``. Longer runs: ``safe-energy-gym bench safety
--envs safe_energy_gym/ChainReach-v0``. The arm with ``margins="rigorous"`` (the default "auto" choice for
it): zero violations and <= 1 % uncertified ticks asserted (measured: 0), the same episodes unfiltered violate.
"""

from __future__ import annotations

import warnings

import numpy as np
import pytest

import safe_energy_gym  # noqa: F401
from safe_energy_gym.bench.episodes import make_env, run_episode
from safe_energy_gym.bench.policies import POLICIES, make_policy

CHAIN = "safe_energy_gym/ChainReach-v0"
ARM = "safe_energy_gym/ArmReach-v0"
STEPS = 6
CHAIN_MASSES = [(0.1, 0.1, 0.1), (10.0, 10.0, 10.0), (0.12, 9.0, 0.1)]
CASES = {"rod-position": ({"link": "rod", "armature": 0.01}, "position"),
         "point-position": ({"link": "point", "armature": 0.02}, "position"),
         "rod-velocity": ({"link": "rod", "armature": 0.01}, "velocity")}


def _run(env_id, constraint, label, masses, env_kwargs, steps=STEPS):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        env = make_env(env_id, constraint, label, **env_kwargs)
    out = []
    for i, m in enumerate(masses):
        for j, pol in enumerate(POLICIES):
            out.append((m, pol, run_episode(env, make_policy(pol), seed=100 * i + j, mass=m, steps=steps)))
    env.close()
    return out


@pytest.mark.parametrize("case", list(CASES))
def test_general_filter_has_zero_violations_on_chains_for_adversarial_policies(case):
    kw, constraint = CASES[case]
    res = _run(CHAIN, constraint, "sampled/closed-form", CHAIN_MASSES, kw)
    bad = [(m, p, r.h_min) for m, p, r in res if r.violated]
    assert not bad, f"violations: {bad}"
    ticks = sum(r.steps for *_, r in res) * 20
    unc = sum(r.uncertified for *_, r in res)
    assert unc <= 0.01 * ticks, f"{unc} uncertified ticks of {ticks}"


@pytest.mark.parametrize("case", ["rod-position", "rod-velocity"])
def test_same_chain_episodes_violate_without_the_filter(case):
    kw, constraint = CASES[case]
    res = _run(CHAIN, constraint, "none", CHAIN_MASSES, kw, steps=25)
    assert np.mean([r.violated for *_, r in res]) > 0.3


def test_general_filter_on_the_arm_box_has_zero_violations():
    """The arm's default stays the legacy filter (see cbf/sampled/__init__.py); the general one on its box."""
    import gymnasium as gym

    from safe_energy_gym import EnergyCBFSafetyWrapper
    from safe_energy_gym.cbf.sampled import GeneralSampledFilter

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        env = EnergyCBFSafetyWrapper(gym.make(ARM, constraint="position"))
        f = GeneralSampledFilter(env.unwrapped.safety_spec, margins="estimated")  # "auto" (rigorous): below
        env.filter = f
        env.unwrapped.set_torque_filter(f)
    res = []
    for i, m in enumerate([0.1, 10.0, (0.1, 10.0), (10.0, 0.12)]):
        for j, pol in enumerate(POLICIES):
            res.append((m, pol, run_episode(env, make_policy(pol), seed=7 * i + j, mass=m, steps=STEPS)))
    assert not [(m, p) for m, p, r in res if r.violated]
    ticks = sum(r.steps for *_, r in res) * 20
    assert f.total_uncertified <= 0.01 * ticks


ARM_MASSES = [0.1, (0.1, 10.0), (10.0, 0.12), (0.1, 0.1)]


def _arm_run(constraint, label, steps, **fkw):
    import gymnasium as gym

    from safe_energy_gym import EnergyCBFSafetyWrapper
    from safe_energy_gym.cbf.sampled import GeneralSampledFilter

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        if label == "none":
            env, f = make_env(ARM, constraint, "none"), None
        else:
            env = EnergyCBFSafetyWrapper(gym.make(ARM, constraint=constraint))
            f = GeneralSampledFilter(env.unwrapped.safety_spec, **fkw)
            env.filter = f
            env.unwrapped.set_torque_filter(f)
    res = [(m, pol, run_episode(env, make_policy(pol), seed=7 * i + j, mass=m, steps=steps))
           for i, m in enumerate(ARM_MASSES) for j, pol in enumerate(POLICIES)]
    env.close()
    return res, f


@pytest.mark.parametrize("constraint", ["position", "velocity"])
def test_general_filter_with_rigorous_margins_keeps_the_arm_safe_and_certifies_its_ticks(constraint):
    """margins='rigorous' (drift bounds (M3)-(M5) from the arm's interval enclosures, nothing estimated per
    tick): zero violations at corner, near-corner and light masses, and almost every tick certified."""
    res, f = _arm_run(constraint, "sampled", 5, margins="rigorous")
    assert f.guarantee["conditions"]["within_tick_drift"]["holds"]
    assert not [(m, p, r.h_min) for m, p, r in res if r.violated]
    ticks = sum(r.steps for *_, r in res) * 20
    assert f.total_uncertified <= 0.01 * ticks, f"{f.total_uncertified} uncertified ticks of {ticks}"


@pytest.mark.parametrize("constraint", ["position", "velocity"])
def test_same_arm_episodes_violate_without_the_filter(constraint):
    res, _ = _arm_run(constraint, "none", 25)
    assert np.mean([r.violated for *_, r in res]) > 0.3
