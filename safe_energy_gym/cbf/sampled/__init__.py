"""The default formulation: sampled-data energy barriers, safe under zero-order-hold actuator ticks.

``SampledDataFilter(spec, backend=..., **kw)`` returns the filter for the spec's robot, the class chosen
by :func:`sampled_filter_class`:

- :class:`~safe_energy_gym.cbf.sampled_pendulum.SampledPendulumFilter` for the bundled pendulum (1 DOF,
  1 scale, a single joint-or-task constraint): the proven closed-form fast path (about 2 us per call);
- :class:`~safe_energy_gym.cbf.sampled_arm.SampledArmFilter` for the bundled 2-link arm with its single
  box or x_e_dot constraint (kept as the arm's default: in the adversarial bench the general filter
  matches it on the box but not yet on the x_e_dot limit, see the README);
- :class:`.general.GeneralSampledFilter` for every other model of the robot-model protocol
  (:mod:`safe_energy_gym.models.protocol`) and constraint set: the braking barrier with the worst case
  over the scale box from the Bernstein form (:mod:`.bernstein`), energy-based identification and
  within-tick margins (:mod:`.margins`).

``sampled_filter_class(spec, arm="legacy" | "general")``: ``"general"`` uses the general filter for the
arm too (comparisons, ``bench filter``).
"""

from __future__ import annotations

from ..spec import SafetySpec
from .general import GeneralSampledFilter


def sampled_filter_class(spec: SafetySpec, arm: str = "legacy") -> type:
    """The sampled-data filter class for ``spec.model`` (its constructor takes ``(spec, backend, **kw)``)."""
    from ...models.arm import TwoLinkArm
    from ...models.pendulum import Pendulum

    if type(spec.model) is Pendulum and len(spec.constraints) == 1 and spec.n_params == 1:
        from ..constraints import PositionLimits, VelocityLimit

        if isinstance(spec.constraint, (PositionLimits, VelocityLimit)):
            from ..sampled_pendulum import SampledPendulumFilter

            return SampledPendulumFilter
    if arm == "legacy" and type(spec.model) is TwoLinkArm and len(spec.constraints) == 1 \
            and spec.n_params == 2 and spec.scale_box[0] == spec.scale_box[1]:
        from ..constraints import PositionLimits, VelocityLimit

        if isinstance(spec.constraint, (PositionLimits, VelocityLimit)):
            from ..sampled_arm import SampledArmFilter

            return SampledArmFilter
    return GeneralSampledFilter


def SampledDataFilter(spec: SafetySpec, backend: str = "closed-form", **kwargs):
    """Build the sampled-data filter for ``spec.model`` (see :func:`sampled_filter_class`)."""
    return sampled_filter_class(spec)(spec, backend=backend, **kwargs)


SampledDataFilter.formulation = "sampled"

__all__ = ["GeneralSampledFilter", "SampledDataFilter", "sampled_filter_class"]
