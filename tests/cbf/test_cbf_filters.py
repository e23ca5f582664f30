"""PaperFilter / ModelBasedFilter API: registry, backends agree, fallbacks counted, stats, no true masses."""

from __future__ import annotations

import math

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
    rk4_step,
    sample_arm_inside,
    sample_pendulum_inside,
    sample_speeds,
)
from tolerances import AGREE_TOL

from safe_energy_gym.cbf import (
    FORMULATIONS,
    ModelBasedFilter,
    PaperFilter,
    SafetyFilter,
    SafetySpec,
    filter_position,
    make_filter,
)
from safe_energy_gym.models import arm_bounds, pendulum_bounds

SPECS = {
    "pend-pos": pend_spec(PEND_LIMITS),
    "arm-pos": arm_spec(ARM_BOX),
    "pend-vel": pend_spec(PEND_VEL),
    "arm-vel": arm_spec(ARM_VEL),
}


def _states(rng, spec, N):
    model = spec.model
    if spec.constraint.kind == "position":
        qs = sample_pendulum_inside(rng, N) if model.n == 1 else sample_arm_inside(rng, N)
        return qs, sample_speeds(rng, N, model.n, hi=5.0)
    if model.n == 1:
        return rng.uniform(-3, 3, (N, 1)), (0.65 - np.exp(rng.uniform(-6, 1.5, N)))[:, None]
    qs = sample_arm_inside(rng, N)
    dqs = np.array([np.linalg.solve(ARM.task_jacobian(q), [0.5 - np.exp(rng.uniform(-6, 0.5)), rng.uniform(-1, 1)])
                    for q in qs])
    return qs, dqs


def test_make_filter_builds_every_registered_formulation():
    assert {"paper", "model-based"} <= set(FORMULATIONS)
    for name in ("paper", "model-based"):
        f = make_filter(name, SPECS["pend-pos"], backend="closed-form")
        assert isinstance(f, SafetyFilter) and f.formulation == name
    f = make_filter("paper", SPECS["arm-vel"], gamma=0.5, c=1e6)
    assert f.gamma == 0.5 and f.c == 1e6


def test_default_alpha_gains_and_bounds_follow_tables_ii_iii_and_the_mass_range():
    assert PaperFilter(SPECS["pend-pos"]).c == 100.0 and PaperFilter(SPECS["pend-vel"]).c == 100.0
    assert PaperFilter(SPECS["arm-pos"]).c == 1e4 and PaperFilter(SPECS["arm-vel"]).c == 1e8
    assert PaperFilter(SPECS["pend-pos"]).bounds == pendulum_bounds((0.1, 10.0), PEND)
    assert PaperFilter(SPECS["arm-pos"]).bounds == arm_bounds((0.1, 10.0), ARM)
    narrow = SafetySpec(PEND, PEND_LIMITS, (1.0, 2.0), u_max=(200.0,))
    assert PaperFilter(narrow).bounds.g_max == pytest.approx(2.0 * PEND.g)


@pytest.mark.parametrize("key", list(SPECS))
@pytest.mark.parametrize("cls", [PaperFilter, ModelBasedFilter], ids=["paper", "model-based"])
def test_osqp_backend_filter_equals_closed_form_filter(key, cls):
    spec = SPECS[key]
    rng = np.random.default_rng(70)
    fc, fo = cls(spec), cls(spec, backend="osqp")
    qs, dqs = _states(rng, spec, 1500)
    for q, dq in zip(qs, dqs, strict=False):
        ur = rng.uniform(-300, 300, spec.n).tolist()
        uc = fc.filter_tick(q.tolist(), dq.tolist(), ur)
        uo = fo.filter_tick(q.tolist(), dq.tolist(), ur)
        assert np.abs(np.subtract(uc, uo)).max() <= AGREE_TOL * max(1.0, np.abs(uc).max()), (q, dq, uc, uo)
    assert fo.total_fallbacks <= 0.01 * 1500
    assert fc.total_fallbacks == 0


def test_failed_osqp_solve_falls_back_to_the_closed_form_and_is_counted():
    f = PaperFilter(SPECS["pend-pos"], backend="osqp")
    ref = PaperFilter(SPECS["pend-pos"])
    state = ([1.4], [2.0], [100.0])
    f._proj._core = None  # use the public osqp.OSQP API, whose solve() we can replace
    solver = f._proj.solver
    real_solve = solver.solve

    class Bad:
        def __init__(self, r):
            self.x = np.array([1e9])  # violates the rows
            self.info = r.info

    solver.solve = lambda raise_error=False: Bad(real_solve(raise_error=raise_error))
    u = f.filter_tick(*state)
    assert u == pytest.approx(ref.filter_tick(*state))
    assert f.stats.fallbacks == 1 and f.total_fallbacks == 1 and f._proj.fallbacks == 1
    solver.solve = real_solve
    f.filter_tick(*state)
    assert f.pop_stats().fallbacks == 1 and f.stats.fallbacks == 0


def test_output_beyond_the_actuator_limit_is_clipped_and_not_certified():
    f = PaperFilter(SPECS["pend-pos"])
    (u,) = f.filter_tick([1.55], [3.0], [0.0])  # fast toward the limit: the paper's law brakes hard
    assert u == -200.0 and f.stats.uncertified == 1 and f.stats.intervened == 1
    assert f.stats.peak_torque == 200.0 and f.stats.peak_command > 200.0
    (u2,) = f.filter_tick([0.0], [0.0], [10.0])
    assert u2 == 10.0 and f.stats.uncertified == 2 and f.stats.ticks == 2  # the paper proves nothing per tick


def test_filter_output_depends_only_on_measured_history_not_on_the_true_mass():
    """Two closed loops with different true masses; replaying loop 1's measured states through a fresh filter
    reproduces its torques exactly, and the same measured state gives the same torque in both loops."""
    spec = SPECS["arm-pos"]
    q0 = np.array(sample_arm_inside(np.random.default_rng(71), 1)[0])
    logs = []
    for mass in (0.2, 8.0):
        f = PaperFilter(spec)
        q, dq = q0.copy(), np.zeros(2)
        log = []
        for k in range(200):
            ur = [50.0 * math.sin(0.05 * k), 30.0]
            u = f.filter_tick(q.tolist(), dq.tolist(), ur)
            log.append((q.copy(), dq.copy(), ur, u))
            q, dq = rk4_step(ARM, q, dq, np.clip(u, -1000, 1000), [mass, mass], 1e-3)
        logs.append(log)
    fresh = PaperFilter(spec)
    for q, dq, ur, u in logs[0]:
        assert fresh.filter_tick(q.tolist(), dq.tolist(), ur) == u
    assert logs[0][0][3] == logs[1][0][3]  # same first measured state, different masses: same torque
    assert not any("mass" in k and k != "nominal" for k in vars(fresh))


class _DuckPendulum:
    """Same methods as Pendulum but not an instance: exercises the generic (model-method) path."""

    def __init__(self, inner):
        self._m = inner
        self.n, self.n_masses, self.length, self.g = inner.n, inner.n_masses, inner.length, inner.g

    def __getattr__(self, name):
        return getattr(self._m, name)


@pytest.mark.parametrize("model,limits,sampler", [(PEND, PEND_LIMITS, sample_pendulum_inside),
                                                  (ARM, ARM_BOX, sample_arm_inside)], ids=["pendulum", "arm"])
def test_fast_float_path_equals_generic_model_path(model, limits, sampler):
    rng = np.random.default_rng(72)
    b = pendulum_bounds() if model.n == 1 else arm_bounds()
    duck = _DuckPendulum(model)
    # an actuator limit no law reaches: this compares the paper's math, not the clip
    spec_fast = SafetySpec(model, limits, u_max=(1e300,) * model.n, nominal_masses=(1.0,) * model.n_masses)
    spec_gen = SafetySpec(duck, limits, u_max=(1e300,) * model.n, nominal_masses=(1.0,) * model.n_masses)
    f_fast, f_gen = PaperFilter(spec_fast), PaperFilter(spec_gen, bounds=b, c=f_fast_c(model))
    for q, dq in zip(sampler(rng, 500), sample_speeds(rng, 500, model.n), strict=False):
        ur = rng.uniform(-300, 300, model.n).tolist()
        a = f_fast.filter_tick(q.tolist(), dq.tolist(), ur)
        g = f_gen.filter_tick(q.tolist(), dq.tolist(), ur)
        v = filter_position(model, limits, b, q, dq, ur, f_fast.c)
        assert np.allclose(a, g, rtol=1e-10, atol=1e-9) and np.allclose(a, v, rtol=1e-10, atol=1e-9)


def f_fast_c(model):
    return 100.0 if model.n == 1 else 1e4


def test_baseline_reports_infeasible_torque_box_as_uncertified_and_stays_in_the_box():
    spec = pend_spec(PEND_LIMITS, u_max=5.0)
    f = ModelBasedFilter(spec)
    (u,) = f.filter_tick([1.5], [3.0], [0.0])  # needs far more than 5 N m to stop in time
    assert abs(u) <= 5.0 + 1e-9 and f.stats.uncertified == 1
    assert math.isfinite(u)


@pytest.mark.parametrize("key", list(SPECS))
def test_baseline_inlined_rows_equal_the_generic_model_method_rows(key):
    spec = SPECS[key]
    model = spec.model
    duck = SafetySpec(_DuckPendulum(model), spec.constraint, u_max=spec.u_max, nominal_masses=(1.3,) * model.n_masses)
    fast = ModelBasedFilter(SafetySpec(model, spec.constraint, u_max=spec.u_max, nominal_masses=(1.3,) * model.n_masses))
    gen = ModelBasedFilter(duck)
    rng = np.random.default_rng(73)
    for _ in range(300):
        q, dq = rng.uniform(-3, 3, model.n).tolist(), rng.normal(0, 2, model.n).tolist()
        A1, b1, h1 = fast.compute_rows(q, dq)
        A2, b2, h2 = gen.compute_rows(q, dq)
        assert np.allclose(A1, A2, rtol=1e-10, atol=1e-10) and np.allclose(b1, b2, rtol=1e-10, atol=1e-9)
        assert np.allclose(h1, h2, rtol=1e-12, atol=1e-12)
