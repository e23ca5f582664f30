"""The nominal-mass HOCBF baseline: exact at the nominal mass, violated along the true dynamics far from it."""

from __future__ import annotations

import numpy as np
import pytest
from cbf_helpers import (
    ARM,
    ARM_BOX,
    ARM_VEL,
    PEND,
    PEND_LIMITS,
    PEND_VEL,
    arm_spec,
    pend_spec,
    sample_arm_inside,
    sample_pendulum_inside,
    sample_speeds,
)

from safe_energy_gym.cbf import ModelBasedFilter


def _hocbf_margins(f, model, limits, q, dq, u, masses):
    """psi1_dot + k2 psi1 per face along the TRUE dynamics (>= 0 is the baseline's condition)."""
    qdd = model.forward_dynamics(q, dq, np.asarray(u), masses)
    J = model.task_jacobian(q)
    p = model.task_point(q)
    pd = J @ dq
    pdd = J @ qdd + model.task_jdot_qdot(q, dq)
    out = []
    for k in range(limits.dim):
        for s, h in ((-1.0, limits.upper[k] - p[k]), (1.0, p[k] - limits.lower[k])):
            hd, hdd = s * pd[k], s * pdd[k]
            out.append((hdd + (f.k1 + f.k2) * hd + f.k1 * f.k2 * h, abs(hdd) + (f.k1 + f.k2) * abs(hd) + f.k1 * f.k2 * abs(h)))
    return out


CASES = [
    (PEND, PEND_LIMITS, sample_pendulum_inside, pend_spec(PEND_LIMITS, u_max=5000.0)),
    (ARM, ARM_BOX, sample_arm_inside, arm_spec(ARM_BOX, u_max=1e5)),
]


@pytest.mark.parametrize("model,limits,sampler,spec", CASES, ids=["pendulum", "arm"])
def test_baseline_satisfies_its_hocbf_condition_along_true_dynamics_at_the_nominal_mass(model, limits, sampler, spec):
    rng = np.random.default_rng(60)
    f = ModelBasedFilter(spec)
    nominal = np.array(spec.nominal_masses)
    for q, dq in zip(sampler(rng, 800), sample_speeds(rng, 800, model.n, hi=3.0), strict=False):
        u = f.filter_tick(q.tolist(), dq.tolist(), rng.uniform(-300, 300, model.n).tolist())
        assert f.stats.uncertified == f.stats.ticks  # the baseline proves nothing: never certified
        assert max(abs(v) for v in u) < max(spec.u_max), "baseline QP unexpectedly at the torque box"
        for margin, scale in _hocbf_margins(f, model, limits, q, dq, u, nominal):
            assert margin >= -1e-8 * (1 + scale)


@pytest.mark.parametrize("model,limits,sampler,spec", CASES, ids=["pendulum", "arm"])
@pytest.mark.parametrize("true_mass", [0.1, 10.0])
def test_model_based_baseline_violates_its_condition_for_masses_far_from_nominal(model, limits, sampler, spec,
                                                                                 true_mass):
    """Nominal 1 kg, true 0.1 or 10 kg (every link): the HOCBF condition fails along the true dynamics on a
    sizeable fraction of sampled states (measured, seed 61: pendulum 60 % at 0.1 kg / 26 % at 10 kg, arm 99 % /
    7 %), while the paper's position rows never fail with the derived bounds."""
    rng = np.random.default_rng(61)
    f = ModelBasedFilter(spec)
    masses = np.full(model.n_masses, true_mass)
    N = 800
    bad = 0
    for q, dq in zip(sampler(rng, N), sample_speeds(rng, N, model.n, hi=3.0), strict=False):
        u = f.filter_tick(q.tolist(), dq.tolist(), rng.uniform(-300, 300, model.n).tolist())
        bad += any(m < -1e-6 * (1 + s) for m, s in _hocbf_margins(f, model, limits, q, dq, u, masses))
    assert bad / N > 0.05, bad / N


@pytest.mark.parametrize("model,limit,spec", [(PEND, PEND_VEL, pend_spec(PEND_VEL)), (ARM, ARM_VEL, arm_spec(ARM_VEL))],
                         ids=["pendulum", "arm"])
def test_velocity_baseline_holds_at_nominal_and_fails_at_10kg(model, limit, spec):
    rng = np.random.default_rng(62)
    f = ModelBasedFilter(spec)
    counts = {}
    for masses in (np.array(spec.nominal_masses), np.full(model.n_masses, 10.0)):
        bad = 0
        for _ in range(500):
            q = rng.uniform(0.3, 2.8, model.n) if model.n == 2 else rng.uniform(-3, 3, 1)
            J = model.task_jacobian(q)
            if abs(np.linalg.det(J)) < 0.05:
                continue
            v = np.array([limit.v_max - rng.uniform(0.01, 1.0)] + ([rng.uniform(-1, 1)] if model.n == 2 else []))
            dq = np.linalg.solve(J, v)
            u = np.array(f.filter_tick(q.tolist(), dq.tolist(), rng.uniform(-100, 100, model.n).tolist()))
            qdd = model.forward_dynamics(q, dq, u, masses)
            hdot = -(J[limit.axis] @ qdd + model.task_jdot_qdot(q, dq)[limit.axis])
            h = limit.v_max - J[limit.axis] @ dq
            bad += hdot + f.k_v * h < -1e-8 * (1 + abs(hdot) + f.k_v * h)
        counts[float(masses[0])] = bad
    assert counts[1.0] == 0 and counts[10.0] > 0, counts
