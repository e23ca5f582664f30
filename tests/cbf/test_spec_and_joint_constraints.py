"""SafetySpec as the README writes it, per-scale ranges, joint-space constraints and clear shape errors."""

from __future__ import annotations

import math

import pytest

from safe_energy_gym.cbf import PositionLimits, SafetySpec, VelocityLimit
from safe_energy_gym.cbf.constraints import JointLimits, JointVelocityLimits
from safe_energy_gym.errors import InvalidParameterError
from safe_energy_gym.models import PlanarChain, TwoLinkArm

ARM_BOX = PositionLimits((-0.4, 0.8), (0.4, 1.6))


def test_safety_spec_works_as_written_in_the_readme_with_geometric_mean_nominal_scales():
    spec = SafetySpec(TwoLinkArm(), ARM_BOX, (0.1, 10.0), 1e-3, (1000.0, 1000.0))
    assert spec.nominal_masses == pytest.approx((1.0, 1.0))
    assert spec.scale_box == ((0.1, 10.0), (0.1, 10.0)) and spec.mass_range == (0.1, 10.0)


def test_mass_range_is_one_pair_for_every_scale_or_one_pair_per_scale():
    chain = PlanarChain((0.5, 0.4, 0.3))
    cons = (JointLimits((-2, -2, -2), (2, 2, 2)), PositionLimits((-1, -1), (1, 1)))
    spec = SafetySpec(chain, cons, ((0.1, 1.0), (0.2, 2.0), (0.5, 5.0)), 1e-3, (100.0,) * 3)
    assert spec.scale_box == ((0.1, 1.0), (0.2, 2.0), (0.5, 5.0))
    assert spec.mass_range == (0.1, 5.0)  # the hull, for filters that take one pair
    assert spec.nominal_masses == pytest.approx(tuple(math.sqrt(a * b) for a, b in spec.scale_box))
    assert spec.constraints == cons


@pytest.mark.parametrize("kwargs,needle", [
    ({"mass_range": (1, 2, 3)}, "expected one (lo, hi) pair or 2 pairs"),
    ({"mass_range": ((0.1, 1.0),) * 3}, "expected 1 or 2"),
    ({"mass_range": (2.0, 1.0)}, "lo <= hi"),
    ({"constraint": VelocityLimit(1.0, axis=5)}, "expected an axis in 0..1"),
    ({"constraint": PositionLimits((0.0,), (1.0,))}, "expected 2"),
    ({"constraint": JointLimits((0.0,) * 3, (1.0,) * 3)}, "expected 2"),
    ({"constraint": (ARM_BOX, "box")}, "expected PositionLimits"),
    ({"nominal_masses": (1.0,)}, "one mass per scale"),
])
def test_bad_shapes_raise_naming_what_was_got_and_what_was_expected(kwargs, needle):
    kw = {"model": TwoLinkArm(), "constraint": ARM_BOX, "mass_range": (0.1, 10.0), "tick_dt": 1e-3,
          "u_max": (1000.0, 1000.0)} | kwargs
    with pytest.raises(InvalidParameterError, match="got") as err:
        SafetySpec(**kw)
    assert needle in str(err.value)


def test_joint_constraints_validate_their_values():
    assert JointVelocityLimits(2.0).per_joint(3) == (2.0, 2.0, 2.0)
    assert JointLimits((-1.0, -math.inf), (1.0, math.inf)).dim == 2
    for bad in (lambda: JointLimits((1.0,), (0.0,)), lambda: JointLimits((0.0,), (1.0, 2.0)),
                lambda: JointVelocityLimits(0.0), lambda: JointVelocityLimits((1.0, float("nan")))):
        with pytest.raises(InvalidParameterError, match="got"):
            bad()


def test_a_model_missing_protocol_methods_is_rejected_clearly():
    from safe_energy_gym.cbf.sampled import GeneralSampledFilter

    class Half:
        n, n_params = 2, 2

        def task_point(self, q):
            return q

    with pytest.raises(InvalidParameterError, match="protocol"):
        GeneralSampledFilter(_spec_of(Half()))


def _spec_of(model):
    """A SafetySpec that skips its own checks (to reach the filter's)."""
    spec = object.__new__(SafetySpec)
    for k, v in {"model": model, "constraint": ARM_BOX, "mass_range": (0.1, 10.0), "tick_dt": 1e-3,
                 "u_max": (1.0, 1.0), "nominal_masses": (1.0, 1.0), "workspace": None,
                 "_scale_box": ((0.1, 10.0),) * 2}.items():
        object.__setattr__(spec, k, v)
    return spec
