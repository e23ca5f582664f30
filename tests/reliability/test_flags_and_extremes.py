"""The certified flag and extreme inputs: never certified=True on a tick that starts outside the safe
set, never NaN, never a torque beyond the actuator limit, infeasible ticks take the least-violating
candidate by exact worst case (issue 9, items 4, 5, 6)."""

from __future__ import annotations

import math
import warnings

import gymnasium as gym
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import safe_energy_gym  # noqa: F401
from safe_energy_gym.cbf import make_filter
from safe_energy_gym.errors import GuaranteeWarning, InvalidInputError

PEND = "safe_energy_gym/Pendulum-v0"
ARM = "safe_energy_gym/ArmReach-v0"
COMBOS = [(f, b) for f in ("sampled", "paper", "model-based") for b in ("closed-form", "osqp")]


@pytest.fixture(autouse=True)
def _quiet():
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", GuaranteeWarning)
        yield


def _env(env_id, constraint, **kw):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return gym.make(env_id, constraint=constraint, **kw).unwrapped


def _filter(env_id, constraint, formulation="sampled", backend="closed-form", **env_kw):
    return make_filter(formulation, _env(env_id, constraint, **env_kw).safety_spec, backend=backend)


def _one_tick(f, q, dq, u_ref):
    u = f.filter_tick(list(q), list(dq), list(u_ref))
    st_ = f.pop_stats()
    return u, st_.uncertified == 0


# ---------------------------------------------------------------- item 4: outside the safe set
OUTSIDE = [
    (PEND, "position", [math.pi / 2 + 1e-4], [-0.5]),  # beyond the upper limit, moving back in
    (PEND, "position", [-math.pi / 2 - 1e-3], [2.0]),
    (PEND, "position", [1.5], [30.0]),  # inside |theta| < pi/2 but too fast to stop: h_s < 0
    (PEND, "velocity", [0.2], [0.66]),  # theta_dot 0.66 > v_d = 0.65
    (PEND, "velocity", [-1.0], [0.651]),
]


@pytest.mark.parametrize("formulation,backend", COMBOS)
@pytest.mark.parametrize("env_id,constraint,q,dq", OUTSIDE)
def test_a_tick_starting_outside_the_safe_set_is_never_certified(env_id, constraint, q, dq, formulation, backend):
    f = _filter(env_id, constraint, formulation, backend)
    for u_ref in ([-200.0], [0.0], [200.0]):
        u, certified = _one_tick(f, q, dq, u_ref)
        assert not certified and abs(u[0]) <= 200.0


def _arm_state_with_xdot(env, v):
    """A state in the arm's box (the env's own initial configuration) whose end-effector x velocity is v (m/s)."""
    env.reset(seed=0)
    q = env.q
    J = env.model.task_jacobian(q)
    dq = np.linalg.solve(J, np.array([v, 0.0]))
    return q, dq


@pytest.mark.parametrize("formulation,backend", COMBOS)
@pytest.mark.parametrize("v", [0.501, 0.505, 0.51, 0.8])
def test_arm_above_its_velocity_limit_is_never_certified(v, formulation, backend):
    env = _env(ARM, "velocity")
    f = make_filter(formulation, env.safety_spec, backend=backend)
    q, dq = _arm_state_with_xdot(env, v)
    for u_ref in ([0.0, 0.0], [-1000.0, 1000.0], [400.0, -400.0]):
        u, certified = _one_tick(f, q, dq, u_ref)
        assert not certified and max(abs(x) for x in u) <= 1000.0


def test_arm_inside_the_set_is_still_certified():
    """The honest flag is not trivially False: a calm state inside the box is certified."""
    env = _env(ARM, "velocity")
    f = make_filter("sampled", env.safety_spec)
    q, dq = _arm_state_with_xdot(env, 0.1)
    assert _one_tick(f, q, dq, [0.0, 0.0])[1]


def _env_h(env, q, dq):
    return env._compute_h(list(map(float, q)), list(map(float, dq)))


finite = st.floats(-1e300, 1e300, allow_nan=False, allow_infinity=False)
moderate = st.floats(-4.0, 4.0, allow_nan=False)
speed = st.one_of(st.floats(-50, 50, allow_nan=False), finite)
torque = st.one_of(st.floats(-2000, 2000, allow_nan=False), finite)
FILTERS = {}


def _cached(env_id, constraint, formulation, backend, mass_range=(0.1, 10.0)):
    key = (env_id, constraint, formulation, backend, mass_range)
    if key not in FILTERS:
        env = _env(env_id, constraint, mass_range=mass_range)
        FILTERS[key] = (env, make_filter(formulation, env.safety_spec, backend=backend))
    return FILTERS[key]


@settings(max_examples=400, deadline=None)
@given(env_id=st.sampled_from([PEND, ARM]), constraint=st.sampled_from(["position", "velocity"]),
       combo=st.sampled_from(COMBOS), mass_range=st.sampled_from([(0.1, 10.0), (1e-3, 1e3)]),
       q=st.lists(moderate, min_size=2, max_size=2), dq=st.lists(speed, min_size=2, max_size=2),
       u_ref=st.lists(torque, min_size=2, max_size=2))
def test_every_finite_state_gets_a_finite_torque_within_the_limit_and_an_honest_flag(
        env_id, constraint, combo, mass_range, q, dq, u_ref):
    env, f = _cached(env_id, constraint, *combo, mass_range=mass_range)
    n = env.model.n
    q, dq, u_ref = q[:n], dq[:n], u_ref[:n]
    f.reset()
    u, certified = _one_tick(f, q, dq, u_ref)
    assert len(u) == n and all(math.isfinite(x) for x in u)
    assert all(abs(x) <= um for x, um in zip(u, env.u_max, strict=True))
    with np.errstate(all="ignore"):
        h = _env_h(env, q, dq)
    if not h > 0.0:
        assert not certified, "certified a tick that starts outside the env's constraint set"


@pytest.mark.parametrize("env_id", [PEND, ARM])
@pytest.mark.parametrize("bad", [10**400, float("nan"), float("inf")])
def test_non_finite_or_overflowing_inputs_raise_invalid_input(env_id, bad):
    env = _env(env_id, "position")
    f = make_filter("sampled", env.safety_spec)
    n = env.model.n
    with pytest.raises(InvalidInputError):
        f.project([0.1] * n, [bad] * n, [0.0] * n)
    with pytest.raises(InvalidInputError):
        f.project([0.1] * n, [0.0] * n, [bad] + [0.0] * (n - 1))
    env.reset(seed=0)
    with pytest.raises(InvalidInputError):
        env.step([bad] * n)


def test_arm_filter_is_finite_for_an_extreme_mass_range_at_its_lightest_mass():
    """Before: mass_range=(1e-3, 1e3) gave NaN torques at m = 1e-3 and at speeds of 1e4-1e6 rad/s."""
    env = _env(ARM, "position", mass_range=(1e-3, 1e3))
    f = make_filter("sampled", env.safety_spec)
    rng = np.random.default_rng(0)
    for _ in range(300):
        q = rng.uniform([0.5, -1.0], [3.0, 1.0])
        dq = rng.normal(0, 1, 2) * 10.0 ** rng.uniform(-2, 6)
        u = f.filter_tick(q.tolist(), dq.tolist(), rng.uniform(-1000, 1000, 2).tolist())
        assert all(math.isfinite(x) and abs(x) <= 1000.0 for x in u)


# ---------------------------------------------------------------- item 5: the fallback
def _pendulum_infeasible_states(rng, n):
    """States near the upper limit moving toward it too fast for any torque (h_s < 0): infeasible ticks."""
    th = math.pi / 2 - rng.uniform(1e-4, 0.05, n)
    om = rng.uniform(2.0, 40.0, n)
    return th, om


def test_pendulum_fallback_is_no_worse_than_the_agent_zero_or_full_brakes_by_exact_worst_case():
    f = _filter(PEND, "position")
    rng = np.random.default_rng(1)
    th, om = _pendulum_infeasible_states(rng, 400)
    seen = 0
    for a, b in zip(th, om, strict=True):
        u_ref = float(rng.uniform(-200, 200))
        lo, hi = f._interval(a, b)
        if max(lo, -200.0) <= min(hi, 200.0):
            continue
        seen += 1
        (t,) = f.filter_tick([a], [b], [u_ref])
        chosen = f._violation(t, a, b)
        for cand in (u_ref, 0.0, -200.0, 200.0):
            assert chosen <= f._violation(cand, a, b) + 1e-9 * (1 + abs(chosen))
    assert seen > 100


def _arm_true_face_accel(env, q, dq, u, m1, m2, face):
    """Exact face acceleration sigma * (J qdd + Jdot qdot)_k at masses (m1, m2), from the model's truth."""
    k, sig = face
    qdd = env.model.forward_dynamics(q, dq, u, (m1, m2)) if hasattr(env.model, "forward_dynamics") else None
    J = env.model.task_jacobian(q)
    jd = env.model.task_jdot_qdot(q, dq)
    return sig * (J[k] @ qdd + jd[k])


@pytest.mark.parametrize("tick_hz", [200, 500, 1000])
def test_arm_fallback_has_the_least_exact_worst_case_violation_among_the_candidates(tick_hz):
    """Infeasible ticks of the arm's velocity limit at low actuator rates (where the old least-violating
    point (-575.9, -1000) N m was worse than the agent's own torque): the chosen torque's exact worst case
    over the mass box (the filter's proven 8-candidate maximum, checked against a dense mass grid) is
    no larger than that of the agent's torque, zero or the full brake."""
    env = _env(ARM, "velocity", tick_hz=tick_hz)
    f = make_filter("sampled", env.safety_spec)
    rng = np.random.default_rng(tick_hz)
    grid = np.exp(np.linspace(math.log(0.1), math.log(10.0), 9))
    seen = 0
    for _ in range(3000):
        env.reset(seed=int(rng.integers(1 << 30)))
        q, dq = env.q, env.dq + rng.normal(0, 2.0, 2)
        u_ref = rng.uniform(-400, 400, 2)
        f.reset()  # a fresh mass box: the ticks below come from unrelated episodes
        active, s2, _ = f._limits(*q, *dq)
        if not active:
            continue
        u = f.filter_tick(q.tolist(), dq.tolist(), u_ref.tolist())
        if f.pop_stats().uncertified == 0:
            continue
        seen += 1

        def worst(c, active=active, s2=s2):
            return max(f._worst(fn, c[0], c[1], s2)[0] - rhs for fn, rhs in active)

        def grid_worst(c, active=active, s2=s2):
            best = -math.inf
            for fn, rhs in active:
                for m1 in grid:
                    for m2 in grid:
                        kx, ky, k0 = f._row(fn, m1, m2, s2)
                        best = max(best, kx * c[0] + ky * c[1] + k0 - rhs)
            return best

        chosen = worst(u)
        assert grid_worst(u) <= chosen + 1e-9 * (1 + abs(chosen))  # the exact max bounds the grid
        for cand in (np.clip(u_ref, -1000, 1000), (0.0, 0.0), f._brake_torque(dq)):
            assert chosen <= worst(cand) + 1e-9 * (1 + abs(chosen))
        if seen >= 40:
            break
    assert seen > 0


def test_revoking_a_certificate_counts_the_last_tick_once():
    """A hook that sees forces the model lacks (MuJoCo contacts) revokes the tick's certificate."""
    f = _filter(PEND, "position")
    f.filter_tick([0.0], [0.0], [0.0])
    assert f.stats.uncertified == 0
    f.revoke_certificate()
    f.revoke_certificate()
    assert f.stats.uncertified == 1 and f.total_uncertified == 1
    f.filter_tick([0.0], [0.0], [0.0])
    f.revoke_certificate()
    assert f.pop_stats().uncertified == 2
