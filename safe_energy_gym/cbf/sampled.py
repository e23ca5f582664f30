"""The default formulation: sampled-data energy barriers, safe under zero-order-hold actuator ticks.

``SampledDataFilter(spec, backend=..., **kw)`` returns the filter for the spec's robot:
:class:`~.sampled_pendulum.SampledPendulumFilter` (1 DOF) or :class:`~.sampled_arm.SampledArmFilter`
(the 2-link arm). See those modules for the equations, the guarantee and what is not proven.
"""

from __future__ import annotations

from ..errors import InvalidParameterError
from .sampled_arm import SampledArmFilter
from .sampled_pendulum import SampledPendulumFilter
from .spec import SafetySpec


def SampledDataFilter(spec: SafetySpec, backend: str = "closed-form", **kwargs):
    """Build the sampled-data filter for ``spec.model`` (pendulum or 2-link arm)."""
    if spec.n == 1:
        return SampledPendulumFilter(spec, backend=backend, **kwargs)
    if spec.n == 2 and hasattr(spec.model, "jacobian"):
        return SampledArmFilter(spec, backend=backend, **kwargs)
    raise InvalidParameterError(
        f"SampledDataFilter: got a model {type(spec.model).__name__} with {spec.n} joints; expected the "
        "Pendulum or the TwoLinkArm. For another robot use formulation='paper' or 'model-based'."
    )


SampledDataFilter.formulation = "sampled"
