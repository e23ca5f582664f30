"""The product's promise, attacked: the default (sampled-data) filter keeps every step safe.

Adversarial policies at full authority, masses over the whole declared range (grid + log-uniform
draws), both envs x both constraints x both backends; over 1,000 episodes in all. The same episodes
without the filter, with the paper's formulation and with the nominal-mass baseline violate, so the
test bites.
"""

from __future__ import annotations

import numpy as np
import pytest

import safe_energy_gym  # noqa: F401  (registers the envs)
from safe_energy_gym.bench.episodes import episode_plan, make_env, run_episode
from safe_energy_gym.bench.policies import POLICIES, make_policy

PEND = "safe_energy_gym/Pendulum-v0"
ARM = "safe_energy_gym/ArmReach-v0"

# (env id, backend) -> (random masses, steps per episode); episodes = (5 grid + random) x 4 policies
BUDGET = {
    (PEND, "closed-form"): (70, 40),
    (PEND, "osqp"): (20, 40),
    (ARM, "closed-form"): (25, 25),
    (ARM, "osqp"): (4, 20),
}
EPISODES_TOTAL = 2 * sum((5 + n) * len(POLICIES) for n, _ in BUDGET.values())


def test_suite_attacks_with_at_least_1000_episodes():
    assert EPISODES_TOTAL >= 1000


def _run(env_id, constraint, label, n_random, steps, seed=1):
    env = make_env(env_id, constraint, label)
    n_links = 2 if env_id == ARM else 1
    results = []
    for mass, pol, s in episode_plan(n_random, list(POLICIES), seed=seed, n_links=n_links):
        results.append((mass, pol, run_episode(env, make_policy(pol), seed=s, mass=mass, steps=steps)))
    env.close()
    return results


@pytest.mark.parametrize("constraint", ["position", "velocity"])
@pytest.mark.parametrize("env_id,backend", list(BUDGET))
def test_default_filter_has_zero_violations_for_adversarial_policies_and_all_masses(env_id, backend, constraint):
    n_random, steps = BUDGET[(env_id, backend)]
    results = _run(env_id, constraint, f"sampled/{backend}", n_random, steps)
    bad = [(m, p, r.h_min) for m, p, r in results if r.violated]
    assert not bad, f"violations with the default filter: {bad[:5]}"
    assert all(r.h_min > 0.0 for _, _, r in results)
    assert all(r.uncertified == 0 for _, _, r in results), "some ticks had no proven-admissible torque"


@pytest.mark.parametrize("constraint", ["position", "velocity"])
@pytest.mark.parametrize("env_id", [PEND, ARM])
def test_same_episodes_violate_without_the_filter(env_id, constraint):
    n_random, steps = BUDGET[(env_id, "closed-form")]
    results = _run(env_id, constraint, "none", min(n_random, 10), steps)
    share = np.mean([r.violated for _, _, r in results])
    assert share > 0.3, f"only {share:.0%} of unfiltered episodes violated: the bench would not bite"


@pytest.mark.parametrize("label", ["paper/closed-form", "model-based/closed-form"])
def test_same_episodes_violate_with_the_paper_filter_and_the_nominal_mass_baseline(label):
    total = 0
    for env_id in (PEND, ARM):
        for constraint in ("position", "velocity"):
            n_random, steps = BUDGET[(env_id, "closed-form")]
            results = _run(env_id, constraint, label, min(n_random, 6), steps)
            total += sum(r.violated for _, _, r in results)
    assert total > 0, f"{label} never violated: the comparison would not show the gap"
