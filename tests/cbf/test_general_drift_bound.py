"""The acceleration-relative within-tick drift bound (M4)-(M5) of cbf/sampled/margins.py, tried against
fine-step simulation: for random states, torques and scales (corner and random, light and heavy), the
true max over the tick of |L(t) - L(0)| of every face and of |qdd(t)|_2 stay below the bounds that the
filter uses for that torque's own acceleration caps; and the bound is far below the whole-torque-box
bound (M3) at the light corner, which is what lets the rigorous margins certify ticks there."""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest

from safe_energy_gym.cbf import PositionLimits, SafetySpec
from safe_energy_gym.cbf.constraints import JointLimits
from safe_energy_gym.cbf.sampled import GeneralSampledFilter
from safe_energy_gym.cbf.sampled.margins import capped_tick_margins, tick_margins
from safe_energy_gym.models import PlanarChain, TwoLinkArm
from safe_energy_gym.models.protocol import forward_dynamics

DT = 1e-3


def _arm():
    spec = SafetySpec(TwoLinkArm(), PositionLimits((-0.4, 0.8), (0.4, 1.6)), (0.1, 10.0), DT, (1e3, 1e3))
    return GeneralSampledFilter(spec, a_b=3.0, margins="rigorous", identify=False)


def _chain():
    model = PlanarChain((0.5, 0.4, 0.3), link="rod", armature=0.01)
    spec = SafetySpec(model, (JointLimits((0.2, -2.6, -2.6), (2.9, -0.2, -0.2)),
                              PositionLimits((-0.36, 0.3), (0.36, 0.9))), (0.1, 10.0), DT, (400.0, 200.0, 80.0))
    return GeneralSampledFilter(spec, a_b=3.0, margins="rigorous", identify=False)


def _face_L(f, q, dq, qdd):
    """Every face functional L = c^T qdd + c0 at (q, dq, qdd), shape (F,)."""
    m = f.model
    p, J, jd = m.task_point(q), m.task_jacobian(q), m.task_jdot_qdot(q, dq)
    return np.array([float(c @ qdd) + c0 for c, c0, *_ in f._face_data(q, dq, p, J, jd, f.a_b)])


def _tick_extremes(f, q, dq, u, s, steps=200):
    """RK4 at dt/steps under the held torque: max over the tick of |L(t) - L(0)| per face and of |qdd(t)|_2."""
    m = f.model
    n = m.n
    x = np.concatenate([q, dq])

    def rhs(x):
        return np.concatenate([x[n:], forward_dynamics(m, x[:n], x[n:], u, s)])

    L0 = _face_L(f, q, dq, forward_dynamics(m, q, dq, u, s))
    dL = np.zeros_like(L0)
    amax = float(np.linalg.norm(forward_dynamics(m, q, dq, u, s)))
    h = DT / steps
    for _ in range(steps):
        k1 = rhs(x)
        k2 = rhs(x + h / 2 * k1)
        k3 = rhs(x + h / 2 * k2)
        k4 = rhs(x + h * k3)
        x = x + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        a = forward_dynamics(m, x[:n], x[n:], u, s)
        amax = max(amax, float(np.linalg.norm(a)))
        dL = np.maximum(dL, np.abs(_face_L(f, x[:n], x[n:], a) - L0))
    return dL, amax


def _bounds_for(f, q, dq, u):
    """The filter's caps for u (2x its own rigorous |qdd_j| bound per sub-box + floor, as in _solve), the
    capped margins and per face the drift bound e_B (F, K)."""
    D0, Ds, b0, bs, p, J, jd = f._terms(q, dq)
    terms = (D0, Ds, b0, bs, J, jd)
    data = f._face_data(q, dq, p, J, jd, f.a_b)
    coeffs = f._coefficients(terms[:4], data, f.part)
    K = f.part.lo.shape[0]
    base = f._accel_caps(coeffs, u, K)
    caps = f.cap_growth * base + f.cap_floor * base.max(axis=1, keepdims=True) + 1e-3
    mu0 = f.part.mu0(D0, Ds)
    marg = capped_tick_margins(q, dq, terms, f.part.lo, f.part.hi, caps, f.dt, f._enclose)
    drift = np.array([marg.face_drift(float(np.linalg.norm(c)), k, c) for c, _c0, _a, _h, k in data])
    box = tick_margins(q, dq, terms, f.part.lo, f.part.hi, mu0, f.u_norm, f.dt, f._enclose)
    box_drift = np.array([box.face_drift(float(np.linalg.norm(c)), k) for c, _c0, _a, _h, k in data])
    return marg, drift, box_drift, base


def _sub_box(f, s):
    inside = np.all((f.part.lo <= s * (1 + 1e-12)) & (s <= f.part.hi * (1 + 1e-12)), axis=1)
    return int(np.flatnonzero(inside)[0])


def _scales(rng, p, n_random):
    out = [np.array(c) for c in itertools.product((0.1, 10.0), repeat=p)]
    out += [np.exp(rng.uniform(math.log(0.1), math.log(10.0), p)) for _ in range(n_random)]
    return out


@pytest.mark.parametrize("which", ["arm", "chain"])
def test_drift_bound_relative_to_the_acceleration_holds_by_fine_step_simulation(which):
    f = _arm() if which == "arm" else _chain()
    rng = np.random.default_rng(31 if which == "arm" else 32)
    n = f.n
    checked = 0
    for trial in range(9):
        q = np.array([rng.uniform(0.4, 2.7), rng.uniform(-0.6, 0.6)]) if which == "arm" else \
            np.array([rng.uniform(0.3, 2.8), rng.uniform(-2.5, -0.3), rng.uniform(-2.5, -0.3)])
        dq = rng.normal(0.0, 1.5, n)
        # small, moderate and full-authority torques: the bound must hold for each one's own caps
        u = rng.uniform(-1.0, 1.0, n) * f.U * (0.003, 0.03, 0.3)[trial % 3]
        marg, drift, _box, _base = _bounds_for(f, q, dq, u)
        # large torques may get no bound (Weyl's lambda bound fails; such a torque is never certified)
        assert marg.ok.any() or trial % 3 != 0, trial
        for s in _scales(rng, f.p, 2):
            B = _sub_box(f, s)
            if not marg.ok[B]:  # full torque at the light corner: no bound (such a torque is never certified)
                continue
            dL, amax = _tick_extremes(f, q, dq, u, s)
            assert amax <= marg.abar[B], (s, amax, marg.abar[B])
            assert np.all(dL <= drift[:, B]), (s, dL, drift[:, B])
            checked += 1
    assert checked >= 2 * (2 ** f.p + 2)


def test_drift_bound_is_far_below_the_torque_box_bound_at_the_light_corner():
    """At 0.1 kg and a torque of moderate acceleration the relative bound (M5) is a small fraction of the
    whole-torque-box bound (M3) and below a braking deceleration of a few m/s^2."""
    f = _arm()
    q, dq = np.array([1.6, 0.2]), np.array([0.5, -0.4])
    _D0, _Ds, b0, bs, *_ = f._terms(q, dq)
    u = b0 + 0.1 * bs[0] + 0.1 * bs[1] + np.array([0.5, -0.3])  # near gravity compensation at 0.1 kg
    _marg, drift, box_drift, _ = _bounds_for(f, q, dq, u)
    B = _sub_box(f, np.array([0.1, 0.1]))
    task = [i for i, fc in enumerate(f.faces) if fc[1] is not None]
    assert np.all(drift[task, B] < 0.05 * box_drift[task, B])
    assert np.all(drift[task, B] < 3.0)
