"""Bad input raises the specific SafeEnergyGymError subclass with a got/expected/fix message."""

from __future__ import annotations

import math

import numpy as np
import pytest
from cbf_helpers import ARM, ARM_BOX, ARM_VEL, PEND, PEND_LIMITS, PEND_VEL, arm_spec, pend_spec

from safe_energy_gym.cbf import (
    ModelBasedFilter,
    OSQPProjector,
    PaperFilter,
    SafetySpec,
    compute_arm_velocity_halfspace,
    compute_position_rows,
    filter_position,
    make_filter,
    solve_mfqp,
    solve_qp,
)
from safe_energy_gym.errors import (
    InvalidInputError,
    InvalidParameterError,
    OutsideSafeSetError,
    SafeEnergyGymError,
)
from safe_energy_gym.models import InertiaBounds, arm_bounds, pendulum_bounds

BAD_VALUES = [math.nan, math.inf, -math.inf]
Q_IN = [1.2870022175865687, -0.9272952180016123]  # ik((0.0, 1.2)): the box centre


@pytest.mark.parametrize("bad", BAD_VALUES)
@pytest.mark.parametrize("which", ["q", "dq", "u_ref"])
@pytest.mark.parametrize("spec", [pend_spec(PEND_LIMITS), arm_spec(ARM_BOX), pend_spec(PEND_VEL), arm_spec(ARM_VEL)],
                         ids=["pend-pos", "arm-pos", "pend-vel", "arm-vel"])
def test_filters_reject_nan_or_inf_in_state_or_reference_torque(spec, which, bad):
    n = spec.n
    args = {"q": [0.1] * n if n == 1 else [1.5, 0.1], "dq": [0.01] * n, "u_ref": [1.0] * n}
    args[which] = list(args[which])
    args[which][0] = bad
    for f in (PaperFilter(spec), ModelBasedFilter(spec)):
        with pytest.raises(InvalidInputError, match=rf"{which}: got .*NaN or inf.*expected finite"):
            f.project(args["q"], args["dq"], args["u_ref"])


@pytest.mark.parametrize("shape", [(3,), (1, 2), ()])
def test_filters_reject_wrong_shapes_with_the_expected_shape_in_the_message(shape):
    f = PaperFilter(arm_spec(ARM_BOX))
    with pytest.raises(InvalidInputError, match=r"expected \(2,\)"):
        f.project(np.zeros(shape) + 1.0, [0.0, 0.0], [0.0, 0.0])
    with pytest.raises(InvalidInputError, match=r"u_ref: got shape"):
        filter_position(ARM, ARM_BOX, arm_bounds(), Q_IN, [0.0, 0.0], [1.0, 2.0, 3.0], 1.0)


def test_state_outside_the_safe_set_raises_in_validated_functions_and_brakes_in_the_hot_path():
    f = PaperFilter(pend_spec(PEND_LIMITS))
    for th in (math.pi / 2, 2.0, -1.7):
        with pytest.raises(OutsideSafeSetError, match=r"expected all > 0.*filter_tick"):
            f.project([th], [0.3], [0.0])
        with pytest.raises(OutsideSafeSetError):
            compute_position_rows(PEND, PEND_LIMITS, pendulum_bounds(), [th], [0.3], 100.0)
    (u,) = f.filter_tick([2.0], [0.3], [50.0])
    assert u == -200.0 and f.stats.uncertified == 1  # braking at the actuator limit, not certified
    (u,) = f.filter_tick([2.0], [0.0], [50.0])
    assert u == -200.0  # at rest outside: push back inward
    fv = PaperFilter(pend_spec(PEND_VEL))
    with pytest.raises(OutsideSafeSetError, match=r"h = v_d - p_dot"):
        fv.project([0.0], [0.65], [0.0])
    assert fv.filter_tick([0.0], [0.7], [10.0]) == (-200.0,)
    with pytest.raises(OutsideSafeSetError):
        compute_arm_velocity_halfspace(ARM, ARM_VEL, arm_bounds(), Q_IN,
                                       np.linalg.solve(ARM.task_jacobian(Q_IN), [0.6, 0.0]), (1, 1), 1e8, 0.9)


def test_box_corner_regions_where_the_product_h1_h2_is_positive_count_as_outside():
    """h = h1 h2 (67) > 0 also when BOTH factors are negative (outside two faces at once)."""
    from safe_energy_gym.envs import ik

    q = np.array(ik((0.6, 1.75)))  # beyond x_max and y_max
    assert all(v < 0 for v in ARM_BOX.axis_values(ARM.task_point(q)))
    with pytest.raises(OutsideSafeSetError):
        PaperFilter(arm_spec(ARM_BOX)).project(q, [0.1, 0.0], [0.0, 0.0])


@pytest.mark.parametrize("field", ["e_lo", "e_hi", "g_max", "c_l", "c_u", "s_lo", "s_hi"])
@pytest.mark.parametrize("value", [0.0, -1.0, math.nan])
def test_non_positive_bounds_are_rejected(field, value):
    kw = {"e_lo": 0.1, "e_hi": 1.0, "g_max": 1.0, "c_l": 0.1, "c_u": 1.0, "s_lo": 0.1, "s_hi": 1.0, field: value}
    with pytest.raises(InvalidParameterError, match=rf"InertiaBounds.{field}: got .*expected a finite number > 0"):
        InertiaBounds(**kw)


@pytest.mark.parametrize("mass_range", [(0.0, 1.0), (-1.0, 1.0), (1.0, 0.5), (math.nan, 1.0)])
def test_non_positive_or_reversed_mass_ranges_are_rejected(mass_range):
    with pytest.raises(InvalidParameterError, match="mass_range"):
        SafetySpec(PEND, PEND_LIMITS, mass_range)
    with pytest.raises(InvalidParameterError):
        pendulum_bounds(mass_range)


def test_non_positive_nominal_masses_gains_and_bad_choices_are_rejected():
    with pytest.raises(InvalidParameterError, match="nominal_masses"):
        SafetySpec(ARM, ARM_BOX, u_max=(1.0, 1.0), nominal_masses=(1.0, 0.0))
    with pytest.raises(InvalidParameterError, match=r"PaperFilter\.c"):
        PaperFilter(pend_spec(PEND_LIMITS), c=-1.0)
    with pytest.raises(InvalidParameterError, match="gamma"):
        PaperFilter(arm_spec(ARM_VEL), gamma=0.0)
    with pytest.raises(InvalidParameterError, match="expected InertiaBounds"):
        PaperFilter(pend_spec(PEND_LIMITS), bounds=(0.1, 90.0))
    with pytest.raises(InvalidParameterError, match="k1"):
        ModelBasedFilter(pend_spec(PEND_LIMITS), k1=0.0)
    with pytest.raises(InvalidParameterError, match=r"'closed-form' or 'osqp'"):
        PaperFilter(pend_spec(PEND_LIMITS), backend="cvxpy")
    with pytest.raises(InvalidParameterError, match=r"expected one of \['model-based', 'paper'"):
        make_filter("robust", pend_spec(PEND_LIMITS))
    with pytest.raises(InvalidParameterError, match="expected both >= 1"):
        OSQPProjector(0, 1)


def test_qp_solvers_reject_nan_shapes_and_bad_parameters():
    with pytest.raises(InvalidInputError, match="NaN or inf"):
        solve_qp([[1.0]], [math.nan], [0.0])
    with pytest.raises(InvalidInputError, match="expected 1 rows of length 2"):
        solve_qp([[1.0]], [0.0], [0.0, 0.0])
    with pytest.raises(InvalidParameterError, match="u_max"):
        solve_qp([[1.0]], [0.0], [0.0], u_max=[-1.0])
    with pytest.raises(InvalidParameterError, match="slack_penalty"):
        solve_qp([[1.0, -1.0]], [0.0], [0.0], slack_penalty=0.0)
    with pytest.raises(InvalidParameterError):
        solve_mfqp(0.0, [1.0], [1.0], 0.0, -1.0)


def test_every_error_shares_the_library_base_class():
    for cls in (InvalidInputError, InvalidParameterError, OutsideSafeSetError):
        assert issubclass(cls, SafeEnergyGymError) and issubclass(cls, ValueError)


@pytest.mark.parametrize("c", [0.0, -5.0, math.inf])
def test_non_positive_alpha_gain_is_rejected_by_the_validated_row_functions(c):
    with pytest.raises(InvalidParameterError, match="alpha_3 gain"):
        compute_position_rows(PEND, PEND_LIMITS, pendulum_bounds(), [0.1], [0.2], c)
    with pytest.raises(InvalidParameterError, match="alpha_3 gain"):
        compute_arm_velocity_halfspace(ARM, ARM_VEL, arm_bounds(), Q_IN, [0.0, 0.0], (1, 1), c, 0.9)
