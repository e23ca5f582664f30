"""Exceptions raised by safe_energy_gym.

Every error derives from :class:`SafeEnergyGymError` (itself a ``ValueError``) and says what was got,
what was expected and what to do.
"""

from __future__ import annotations


class SafeEnergyGymError(ValueError):
    """Base class of every error this library raises on bad input."""


class InvalidInputError(SafeEnergyGymError):
    """A state, torque or action has NaN/inf, a wrong shape or a wrong dtype."""


class OutsideSafeSetError(SafeEnergyGymError):
    """The state lies outside the safe set (h <= 0), where a reciprocal barrier is undefined."""


class InvalidParameterError(SafeEnergyGymError):
    """A mass, length, bound or gain is not positive, or otherwise out of its domain."""


class SolverError(SafeEnergyGymError):
    """A QP could not be solved and no fallback was allowed."""


class NonFiniteStateError(SafeEnergyGymError):
    """The simulated state became NaN or inf (the integration blew up)."""


class MassOutsideRangeWarning(UserWarning):
    """A mass outside the declared ``mass_range``: the filter's guarantee does not cover it."""


class GuaranteeWarning(UserWarning):
    """A filter configuration outside its proven guarantee (``filter.guarantee["certified_config"]`` is False)."""


class WrapperClosedError(SafeEnergyGymError):
    """A safety wrapper was used after ``close()``: its filter is no longer installed."""
