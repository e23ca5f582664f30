"""The arm's compiled batch filter makes the scalar filter's decisions, env by env (issues 11, 13).

Inputs: >= 10,000 single ticks (end effector near each face and each corner of the box, outside it,
far inside; speeds from 1e-3 to 20 rad/s, exact zeros; torques inside and beyond the actuator box;
mass boxes: the declared one, the four corner masses known exactly, random sub-boxes; a previous tick
nearby so the identification runs) and closed-loop sequences (RK4 of the true arm at corner and
random masses, adversarial bang-bang torques) with random per-env resets, at 1 kHz, 500 Hz and 200 Hz,
box and x_e_dot limits. Equality to 1e-12 on the torque and the mass box, exact on flags and counters.
"""

from __future__ import annotations

import math
import warnings

import numpy as np
import pytest

from safe_energy_gym.cbf import PositionLimits, SafetySpec, VelocityLimit, make_filter
from safe_energy_gym.cbf.batch import BATCH_KERNELS, LoopBatchFilter, make_batch_filter
from safe_energy_gym.cbf.sampled_arm import SampledArmBatchFilter, SampledArmFilter
from safe_energy_gym.envs.arm_reach import ik
from safe_energy_gym.errors import GuaranteeWarning
from safe_energy_gym.models import PlanarChain, TwoLinkArm

EQ_TOL = 1e-12
U_MAX = 1000.0
BOX = PositionLimits((-0.4, 0.8), (0.4, 1.6))  # the ArmReach-v0 box
ARM = TwoLinkArm()


def _spec(hz, kind):
    cons = BOX if kind == "position" else VelocityLimit(0.5, axis=0)
    return SafetySpec(ARM, cons, (0.1, 10.0), 1.0 / hz, (U_MAX, U_MAX), nominal_masses=(1.0, 1.0),
                      workspace=BOX)


@pytest.fixture(autouse=True)
def _quiet():
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", GuaranteeWarning)
        yield


def _close(a, b):
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    return bool(np.all(np.abs(a - b) <= EQ_TOL * (1.0 + np.abs(b))))


def _point(rng):
    """An end-effector point near a face (70 % of the draws inside), near a corner, or anywhere."""
    r = rng.random()
    x, y = rng.uniform(-0.6, 0.6), rng.uniform(0.6, 1.8)
    if r < 0.4:
        gap = math.exp(rng.uniform(math.log(1e-7), math.log(0.05))) * (1.0 if rng.random() < 0.7 else -1.0)
        k = rng.integers(4)
        x = (0.4 - gap if k == 0 else -0.4 + gap) if k < 2 else rng.uniform(-0.4, 0.4)
        y = (1.6 - gap if k == 2 else 0.8 + gap) if k >= 2 else rng.uniform(0.8, 1.6)
    elif r < 0.55:
        x = rng.choice([-0.4, 0.4]) + rng.normal(0.0, 1e-3)
        y = rng.choice([0.8, 1.6]) + rng.normal(0.0, 1e-3)
    return ik((x, y))


def _mass_box(rng):
    r = rng.random()
    if r < 0.25:
        return (0.1, 10.0, 0.1, 10.0)
    if r < 0.5:  # the masses known exactly, at a corner of the declared box
        m1, m2 = rng.choice([0.1, 10.0]), rng.choice([0.1, 10.0])
        return (m1, m1, m2, m2)
    a, b = np.sort(np.exp(rng.uniform(math.log(0.1), math.log(10.0), (2, 2))), axis=1)
    return (a[0], a[1], b[0], b[1])


def _single_ticks(rng, n, dt):
    """n rows of (q, dq, u_ref, mass box, previous tick (q, dq, u) or None)."""
    out = []
    for _ in range(n):
        q = np.array(_point(rng))
        dq = rng.normal(size=2) * math.exp(rng.uniform(math.log(1e-3), math.log(20.0)))
        if rng.random() < 0.03:
            dq[:] = 0.0
        u = rng.uniform(-1200.0, 1200.0, 2)
        prev = None
        if rng.random() < 0.4:
            prev = (q - dq * dt, dq + rng.normal(0.0, 0.5, 2), rng.uniform(-U_MAX, U_MAX, 2))
        out.append((q, dq, u, _mass_box(rng), prev))
    return out


SPECS = [(hz, kind) for hz in (1000, 500, 200) for kind in ("position", "velocity")]
N_SINGLE = 1700  # x 6 specs = 10,200 single ticks


@pytest.mark.parametrize("hz,kind", SPECS)
def test_batched_single_ticks_equal_the_scalar_filter(hz, kind):
    spec = _spec(hz, kind)
    rng = np.random.default_rng(hz + (0 if kind == "position" else 1))
    rows = _single_ticks(rng, N_SINGLE, spec.tick_dt)
    N = len(rows)
    bf = SampledArmBatchFilter(spec, N)
    scal = SampledArmFilter(spec)
    q = np.array([r[0] for r in rows])
    dq = np.array([r[1] for r in rows])
    u = np.array([r[2] for r in rows])
    bf.mass_box = np.array([r[3] for r in rows])
    for i, r in enumerate(rows):
        if r[4] is not None:
            bf._st[i, 4:11] = (*r[4][0], *r[4][1], *r[4][2], 1.0)
    out = bf.filter_batch(q, dq, u)
    bst = bf.pop_stats()
    boxes = bf.mass_box
    seen = {"uncertified": 0, "intervened": 0, "point box": 0, "narrowed": 0}
    for i, r in enumerate(rows):
        scal.reset()
        scal.box = r[3]
        if r[4] is not None:
            scal._prev = (*r[4][0], *r[4][1], tuple(r[4][2]))
        us = scal.filter_tick(r[0].tolist(), r[1].tolist(), r[2].tolist())
        s = scal.pop_stats()
        assert _close(out[i], us), (i, out[i], us)
        assert _close(boxes[i], scal.mass_box), (i, boxes[i], scal.mass_box)
        assert bf.certified[i] == (s.uncertified == 0) and bf.intervened[i] == (s.intervened == 1), i
        assert (bst.ticks[i], bst.intervened[i], bst.uncertified[i], bst.fallbacks[i]) == \
            (s.ticks, s.intervened, s.uncertified, s.fallbacks), i
        assert _close([bst.peak_torque[i], bst.peak_command[i]], [s.peak_torque, s.peak_command]), i
        assert _close(bst.last_u[i], s.last_u) and _close(bst.last_ref[i], s.last_ref), i
        seen["uncertified"] += s.uncertified
        seen["intervened"] += s.intervened
        seen["point box"] += r[3][0] == r[3][1]
        seen["narrowed"] += not _close(boxes[i], r[3])
    # the inputs reach every branch: infeasible ticks, interventions, known masses, identification
    assert min(seen.values()) >= 5, seen


def _rk4(q, dq, u, masses, dt, n_sub=4):
    """One zero-order-hold tick of the true arm, RK4 with n_sub steps (plant, not the filter's model)."""
    h = dt / n_sub
    for _ in range(n_sub):
        def f(qq, ww):
            return ww, np.array(ARM.acceleration_scalar(qq[0], qq[1], ww[0], ww[1], u[0], u[1], *masses))
        k1q, k1w = f(q, dq)
        k2q, k2w = f(q + 0.5 * h * k1q, dq + 0.5 * h * k1w)
        k3q, k3w = f(q + 0.5 * h * k2q, dq + 0.5 * h * k2w)
        k4q, k4w = f(q + h * k3q, dq + h * k3w)
        q = q + h / 6.0 * (k1q + 2 * k2q + 2 * k3q + k4q)
        dq = dq + h / 6.0 * (k1w + 2 * k2w + 2 * k3w + k4w)
    return q, dq


@pytest.mark.parametrize("hz,kind", [(1000, "position"), (500, "velocity"), (200, "position")])
def test_batched_sequences_with_identification_and_resets_equal_scalar_filters(hz, kind):
    spec = _spec(hz, kind)
    N, T = 12, 150
    rng = np.random.default_rng(7 * hz)
    masses = [(0.1, 0.1), (10.0, 10.0), (0.1, 10.0), (10.0, 0.1)]
    masses += [tuple(np.exp(rng.uniform(math.log(0.1), math.log(10.0), 2))) for _ in range(N - 4)]

    def start(i):
        q = np.array(ik((rng.uniform(-0.3, 0.3), rng.uniform(0.9, 1.5))))
        return q, np.linalg.solve(ARM.task_jacobian(q), rng.uniform(-0.2, 0.2, 2))

    state = [start(i) for i in range(N)]
    bf = make_batch_filter("sampled", spec, N)
    assert isinstance(bf, SampledArmBatchFilter)
    scal = [make_filter("sampled", spec) for _ in range(N)]
    push = rng.choice([-1.0, 1.0], (N, 2)) * 400.0
    for t in range(T):
        if t and t % 50 == 0:  # reset a random subset: a new episode for those envs
            mask = rng.random(N) < 0.5
            bf.reset(mask)
            for i in np.flatnonzero(mask):
                scal[i].reset()
                state[i] = start(i)
        flip = rng.random((N, 2)) < 0.05
        push[flip] *= -1.0
        q = np.array([s[0] for s in state])
        dq = np.array([s[1] for s in state])
        out = bf.filter_batch(q, dq, push)
        for i in range(N):
            before = scal[i].stats.uncertified
            us = scal[i].filter_tick(q[i].tolist(), dq[i].tolist(), push[i].tolist())
            assert _close(out[i], us), (t, i, out[i], us)
            assert bf.certified[i] == (scal[i].stats.uncertified == before), (t, i)
            state[i] = _rk4(q[i], dq[i], out[i], masses[i], spec.tick_dt)
        assert _close(bf.mass_box, [f.mass_box for f in scal])
        if t % 25 == 24:
            bst = bf.pop_stats()
            for i, f in enumerate(scal):
                s = f.pop_stats()
                assert (bst.ticks[i], bst.intervened[i], bst.uncertified[i]) == (s.ticks, s.intervened, s.uncertified)
                assert _close([bst.peak_torque[i], bst.peak_command[i]], [s.peak_torque, s.peak_command])
    narrowed = sum(f.mass_box != (0.1, 10.0, 0.1, 10.0) for f in scal)
    assert narrowed >= N // 2, "the identification hardly ran: the sequences would not test it"


def test_batched_certified_flag_is_the_scalar_certified_flag_tick_by_tick():
    spec = _spec(500, "velocity")
    rng = np.random.default_rng(3)
    rows = _single_ticks(rng, 64, spec.tick_dt)
    bf = SampledArmBatchFilter(spec, len(rows))
    q, dq, u = (np.array([r[k] for r in rows]) for k in range(3))
    for _ in range(3):
        bf.filter_batch(q, dq, u)
    scal = [SampledArmFilter(spec) for _ in rows]
    for _ in range(3):
        flags = []
        for i, f in enumerate(scal):
            before = f.stats.uncertified
            f.filter_tick(q[i].tolist(), dq[i].tolist(), u[i].tolist())
            flags.append(f.stats.uncertified == before)
    assert np.array_equal(bf.certified, flags) and 0 < bf.certified.sum() < len(rows)


def test_make_batch_filter_gives_the_compiled_kernel_only_for_the_arm_default_closed_form():
    spec = _spec(1000, "position")
    assert type(make_batch_filter("sampled", spec, 3)) is SampledArmBatchFilter
    assert type(make_batch_filter("energy", spec, 3)) is SampledArmBatchFilter  # the old name
    assert isinstance(make_batch_filter("sampled", spec, 2, backend="osqp"), LoopBatchFilter)
    chain = SafetySpec(PlanarChain((0.5, 0.4, 0.3)), PositionLimits((-0.5, 0.2), (0.5, 1.1)), (0.1, 10.0),
                       1e-3, (100.0, 100.0, 100.0))
    # no compiled kernel claims another model (make_batch_filter then loops the general filter)
    assert all(factory(chain, 2, "closed-form") is None for factory in BATCH_KERNELS["sampled"])
    bf = make_batch_filter("sampled", spec, 3, a_b=2.0, identify=False)
    assert bf.a_b == 2.0 and not bf.identify and bf.guarantee["certified_config"] is False
    from safe_energy_gym.errors import InvalidParameterError

    with pytest.raises(InvalidParameterError, match=r"unknown settings \['kappa'\]"):
        make_batch_filter("sampled", spec, 3, kappa=0.5)
    with pytest.raises(InvalidParameterError, match="a_b"):
        make_batch_filter("sampled", spec, 3, a_b=-1.0)


def test_batch_inputs_of_the_wrong_shape_or_non_finite_are_rejected_naming_the_fix():
    from safe_energy_gym.errors import InvalidInputError

    bf = SampledArmBatchFilter(_spec(1000, "position"), 4)
    good = np.zeros((4, 2))
    with pytest.raises(InvalidInputError, match=r"expected \(4, 2\)"):
        bf.filter_batch(np.zeros((3, 2)), good, good)
    with pytest.raises(InvalidInputError, match="non-finite"):
        bf.filter_batch(good, np.full((4, 2), np.nan), good)
    with pytest.raises(InvalidInputError, match="mask"):
        bf.reset(np.ones(3, dtype=bool))
