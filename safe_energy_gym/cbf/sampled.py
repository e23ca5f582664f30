"""The default formulation: sampled-data energy barriers, safe under zero-order-hold actuator ticks.

``SampledDataFilter(spec, backend=..., **kw)`` returns the filter for the spec's robot, the class chosen
by :func:`sampled_filter_class`: :class:`~.sampled_pendulum.SampledPendulumFilter` (1 DOF) or
:class:`~.sampled_arm.SampledArmFilter` (the 2-link arm). See those modules for the equations, the
guarantee and what is not proven.
"""

from __future__ import annotations

from ..errors import InvalidParameterError
from .sampled_arm import SampledArmFilter
from .sampled_pendulum import SampledPendulumFilter
from .spec import SafetySpec


def sampled_filter_class(spec: SafetySpec) -> type:
    """The sampled-data filter class for ``spec.model`` (its constructor takes ``(spec, backend, **kw)``)."""
    if spec.n == 1:
        return SampledPendulumFilter
    if spec.n == 2 and hasattr(spec.model, "jacobian"):
        return SampledArmFilter
    raise InvalidParameterError(
        f"SampledDataFilter: got a model {type(spec.model).__name__} with {spec.n} joints; expected the "
        "Pendulum or the TwoLinkArm. For another robot use formulation='paper' or 'model-based'."
    )


def SampledDataFilter(spec: SafetySpec, backend: str = "closed-form", **kwargs):
    """Build the sampled-data filter for ``spec.model`` (see :func:`sampled_filter_class`)."""
    return sampled_filter_class(spec)(spec, backend=backend, **kwargs)


SampledDataFilter.formulation = "sampled"
