"""The pendulum's compiled batch filter makes the scalar filter's decisions, env by env (issue 13).

Inputs: >= 12,000 single ticks (states near both faces and far from them, infeasible ticks moving fast
toward a face, corner mass intervals 0.1 kg and 10 kg known, the declared interval, random sub-intervals;
1 kHz, 200 Hz and 50 Hz; position and velocity limits) and closed-loop sequences with the identification
on and random per-env resets. Equality to 1e-12 on the torque, exact on the flags and counters.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from pendulum_plant import fine_tick

from safe_energy_gym.cbf import PositionLimits, SafetySpec, VelocityLimit, make_filter
from safe_energy_gym.cbf import kernels_pendulum as K
from safe_energy_gym.cbf.batch import LoopBatchFilter, make_batch_filter
from safe_energy_gym.cbf.sampled_pendulum import BatchSampledPendulumFilter
from safe_energy_gym.models import Pendulum, TwoLinkArm

EQ_TOL = 1e-12
U_MAX = 200.0
W_DECLARED = (0.1, 10.0)  # 1/kg for masses 10 kg .. 0.1 kg


def _spec(hz, kind):
    cons = PositionLimits((-math.pi / 2,), (math.pi / 2,)) if kind == "position" else VelocityLimit(0.65, axis=0)
    return SafetySpec(Pendulum(), cons, (0.1, 10.0), 1.0 / hz, (U_MAX,))


SPECS = [(hz, kind) for hz in (1000, 200, 50) for kind in ("position", "velocity")]


def _single_ticks(rng, n):
    """(theta, theta_dot, u_ref, w_lo, w_hi) rows: faces, infeasible ticks, corner and random intervals."""
    d = np.where(rng.random(n) < 0.75, rng.uniform(1e-5, 0.3, n), rng.uniform(0.0, 1.5, n))
    th = (math.pi / 2 - d) * rng.choice([-1.0, 1.0], n)
    om = rng.normal(size=n) * 10 ** rng.uniform(-3, 1.3, n)
    fast = rng.random(n) < 0.25  # toward the face too fast for any torque: infeasible ticks
    om[fast] = np.copysign(rng.uniform(2.0, 40.0, fast.sum()), th[fast])
    u = rng.uniform(-400.0, 400.0, n)
    special = rng.random(n)
    u[special < 0.05] = 0.0
    u[(special >= 0.05) & (special < 0.1)] = U_MAX
    u[(special >= 0.1) & (special < 0.15)] = -U_MAX
    w = np.sort(np.exp(rng.uniform(math.log(0.1), math.log(10.0), (n, 2))), axis=1)
    kind = rng.integers(4, size=n)
    w[kind == 0] = W_DECLARED
    w[kind == 1] = (0.1, 0.1)  # 10 kg known
    w[kind == 2] = (10.0, 10.0)  # 0.1 kg known
    return th, om, u, w


def _stats_row(s):
    return (s.ticks, s.intervened, s.uncertified, s.peak_torque, s.peak_command)


@pytest.mark.parametrize("hz,kind", SPECS)
def test_batched_single_ticks_equal_the_scalar_filter(hz, kind):
    spec = _spec(hz, kind)
    rng = np.random.default_rng(hz + len(kind))
    n = 2000
    th, om, u, w = _single_ticks(rng, n)
    bf = make_batch_filter("sampled", spec, n)
    assert isinstance(bf, BatchSampledPendulumFilter)
    for i in range(n):
        K.set_interval(bf._P, bf.S, i, w[i, 0], w[i, 1])
    out = bf.filter_batch(th[:, None], om[:, None], u[:, None])
    bst = bf.pop_stats()
    f = make_filter("sampled", spec)
    n_unc = n_int = 0
    for i in range(n):
        f.reset()
        f._set_interval(w[i, 0], w[i, 1])
        (t,) = f.filter_tick([th[i]], [om[i]], (u[i],))
        s = f.pop_stats()
        assert abs(out[i, 0] - t) <= EQ_TOL * (1.0 + abs(t)), (i, th[i], om[i], u[i], w[i])
        assert bool(bf.certified[i]) == (s.uncertified == 0)
        assert bool(bf.intervened[i]) == (s.intervened == 1)
        assert (bst.ticks[i], bst.intervened[i], bst.uncertified[i]) == (s.ticks, s.intervened, s.uncertified)
        assert bst.peak_torque[i] == pytest.approx(s.peak_torque, abs=EQ_TOL)
        assert bst.peak_command[i] == pytest.approx(s.peak_command, abs=EQ_TOL)
        assert bst.last_u[i, 0] == pytest.approx(s.last_u[0], abs=EQ_TOL)
        n_unc += s.uncertified
        n_int += s.intervened
    # the inputs exercise every branch: certified, uncertified (infeasible) and untouched ticks
    assert 0.05 * n < n_unc < 0.9 * n
    assert 0.05 * n < n_int < n


def _advance(th, om, T, masses, dt):
    """Every env's plant over one tick (RK4 at dt / 10, :func:`pendulum_plant.fine_tick`)."""
    ends = [fine_tick(a, b, t, m, dt, dt / 10)[:2] for a, b, t, m in zip(th, om, T, masses, strict=True)]
    return np.array([e[0] for e in ends]), np.array([e[1] for e in ends])


@pytest.mark.parametrize("hz,kind", SPECS)
def test_batched_sequences_with_identification_and_resets_equal_scalar_filters(hz, kind):
    """Closed loop over 150 ticks, 48 envs (corner, near-corner and random masses; adversarial and random
    references), identification on, random per-env resets: every tick's torque, flags and the counters
    popped every 25 ticks equal 48 scalar filters fed the same states."""
    spec = _spec(hz, kind)
    rng = np.random.default_rng(7 * hz + len(kind))
    N = 48
    masses = np.concatenate([[0.1, 10.0, 0.1001, 9.99], np.exp(rng.uniform(math.log(0.1), math.log(10.0), N - 4))])
    bf = make_batch_filter("sampled", spec, N)
    scalars = [make_filter("sampled", spec) for _ in range(N)]
    th = rng.uniform(-1.2, 1.2, N)
    om = rng.uniform(-1.0, 1.0, N)
    mode = np.arange(N) % 3
    n_unc = 0
    narrowed = np.zeros(N, dtype=bool)
    for k in range(150):
        u = np.where(mode == 0, rng.uniform(-250, 250, N), np.where(mode == 1, U_MAX * np.sign(th), 120.0 * (-1) ** (k // 7)))
        mask = rng.random(N) < 0.02
        bf.reset(mask)
        for i in np.flatnonzero(mask):
            scalars[i].reset()
        out = bf.filter_batch(th[:, None], om[:, None], u[:, None])
        for i, f in enumerate(scalars):
            unc0, int0 = f.stats.uncertified, f.stats.intervened
            (t,) = f.filter_tick([th[i]], [om[i]], (u[i],))
            assert abs(out[i, 0] - t) <= EQ_TOL * (1.0 + abs(t)), (k, i)
            assert bool(bf.certified[i]) == (f.stats.uncertified == unc0)
            assert bool(bf.intervened[i]) == (f.stats.intervened != int0)
            assert bf.S[i, K.W_LO] == pytest.approx(f.w_lo, rel=EQ_TOL)
            assert bf.S[i, K.W_HI] == pytest.approx(f.w_hi, rel=EQ_TOL)
        if k % 25 == 24:
            bst = bf.pop_stats()
            for i, f in enumerate(scalars):
                s = f.pop_stats()
                assert (bst.ticks[i], bst.intervened[i], bst.uncertified[i]) == (s.ticks, s.intervened, s.uncertified)
                assert bst.peak_command[i] == pytest.approx(s.peak_command, abs=EQ_TOL)
                n_unc += s.uncertified
        th, om = _advance(th, om, out[:, 0], masses, spec.tick_dt)
        narrowed |= [f.w_hi < 0.99 * W_DECLARED[1] or f.w_lo > 1.01 * W_DECLARED[0] for f in scalars]
    assert narrowed.sum() > N // 2  # the identification ran in most envs
    # a reset mid-motion (back to the declared interval) leaves some envs outside the initial set
    assert n_unc < 150 * N // 2


def test_make_batch_filter_picks_the_kernel_only_for_the_closed_form_pendulum():
    spec = _spec(1000, "position")
    assert isinstance(make_batch_filter("sampled", spec, 4), BatchSampledPendulumFilter)
    assert isinstance(make_batch_filter("energy", spec, 4), BatchSampledPendulumFilter)  # the old name
    assert isinstance(make_batch_filter("sampled", spec, 4, backend="osqp"), LoopBatchFilter)
    arm = SafetySpec(TwoLinkArm(), PositionLimits((-0.4, 0.8), (0.4, 1.6)), (0.1, 10.0), 1e-3, (1000.0, 1000.0))
    assert not isinstance(make_batch_filter("sampled", arm, 2), BatchSampledPendulumFilter)


def test_batch_filter_rejects_bad_shapes_and_settings_with_the_fix():
    spec = _spec(1000, "position")
    bf = make_batch_filter("sampled", spec, 3)
    with pytest.raises(Exception, match=r"expected \(3, 1\)"):
        bf.filter_batch(np.zeros((2, 1)), np.zeros((3, 1)), np.zeros((3, 1)))
    with pytest.raises(Exception, match="non-finite value at env 1"):
        bf.filter_batch(np.zeros((3, 1)), [[0.0], [math.nan], [0.0]], np.zeros((3, 1)))
    with pytest.raises(Exception, match="kappa"):
        make_batch_filter("sampled", spec, 3, kappa=1.5)
    with pytest.raises(Exception, match="closed-form"):
        BatchSampledPendulumFilter(spec, 3, backend="osqp")


def test_reset_mask_forgets_only_the_masked_envs():
    spec = _spec(1000, "position")
    bf = make_batch_filter("sampled", spec, 2)
    th, om = np.zeros(2), np.full(2, 0.1)
    for _ in range(3):  # informative ticks on a 1 kg pendulum: the interval narrows in both envs
        u = bf.filter_batch(th[:, None], om[:, None], [[50.0], [50.0]])[:, 0]
        th, om = _advance(th, om, u, np.ones(2), spec.tick_dt)
    assert np.all(bf.mass_intervals[:, 1] - bf.mass_intervals[:, 0] < 1.0)
    before = bf.mass_intervals.copy()
    bf.reset(np.array([True, False]))
    after = bf.mass_intervals
    assert tuple(after[0]) == pytest.approx((0.1, 10.0))
    assert tuple(after[1]) == tuple(before[1])


@pytest.mark.parametrize("hz", [1000, 200])
def test_free_ticks_and_the_active_mask_reproduce_the_scalar_env_loop(hz):
    """The scalar env asks free_ticks once per agent step and skips filter_tick for the granted ticks; the
    batch filter's free_ticks + filter_batch(active=tick >= granted) make the same torques, counters and
    identification, env by env."""
    spec = _spec(hz, "position")
    rng = np.random.default_rng(hz)
    N = 16
    tps = hz // 50
    masses = np.exp(rng.uniform(math.log(0.1), math.log(10.0), N))
    bf = make_batch_filter("sampled", spec, N)
    scalars = [make_filter("sampled", spec) for _ in range(N)]
    th, om = rng.uniform(-1.0, 1.0, N), rng.uniform(-0.3, 0.3, N)
    n_granted = n_filtered = 0
    for _ in range(40):
        u = rng.uniform(-150.0, 150.0, N) * (rng.random(N) < 0.7)
        granted = bf.free_ticks(th[:, None], om[:, None], u[:, None], tps)
        g = [f.free_ticks([th[i]], [om[i]], (u[i],), tps) for i, f in enumerate(scalars)]
        assert granted.tolist() == g
        n_granted += int(np.sum(granted > 0))
        for k in range(tps):
            out = bf.filter_batch(th[:, None], om[:, None], u[:, None], active=k >= granted)
            T = np.empty(N)
            for i, f in enumerate(scalars):
                T[i] = f.filter_tick([th[i]], [om[i]], (u[i],))[0] if k >= g[i] else min(max(u[i], -U_MAX), U_MAX)
                n_filtered += k >= g[i]
            np.testing.assert_allclose(out[:, 0], T, rtol=EQ_TOL, atol=EQ_TOL)
            th, om = _advance(th, om, T, masses, spec.tick_dt)
        bst = bf.pop_stats()
        for i, f in enumerate(scalars):
            s = f.pop_stats()
            assert (bst.ticks[i], bst.intervened[i], bst.uncertified[i]) == (s.ticks, s.intervened, s.uncertified)
            assert bst.peak_torque[i] == pytest.approx(s.peak_torque, abs=EQ_TOL)
    np.testing.assert_allclose(bf.S[:, K.W_LO], [f.w_lo for f in scalars], rtol=EQ_TOL)
    np.testing.assert_allclose(bf.S[:, K.W_HI], [f.w_hi for f in scalars], rtol=EQ_TOL)
    assert n_granted > 0 and n_filtered > 0  # both branches ran
