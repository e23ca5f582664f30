"""Input checks shared by the math and the envs (fast paths: plain Python where possible)."""

from __future__ import annotations

import math

import numpy as np

from .errors import InvalidInputError, InvalidParameterError


def as_vector(x, n: int, name: str) -> np.ndarray:
    """Return ``x`` as a finite float64 vector of shape (n,), or raise :class:`InvalidInputError`."""
    try:
        arr = np.asarray(x, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise InvalidInputError(
            f"{name}: got {x!r} of type {type(x).__name__}; expected a real array of shape ({n},). "
            f"Pass a float numpy array."
        ) from exc
    if arr.ndim == 0 and n == 1:
        arr = arr.reshape(1)
    if arr.shape != (n,):
        raise InvalidInputError(
            f"{name}: got shape {arr.shape}; expected ({n},). Reshape it, e.g. np.reshape(x, ({n},))."
        )
    if not np.all(np.isfinite(arr)):
        raise InvalidInputError(
            f"{name}: got {arr.tolist()} with NaN or inf; expected finite values. "
            f"Check the upstream computation (policy output, sensor) before filtering."
        )
    return arr


def check_positive(value: float, name: str) -> float:
    """Return ``value`` as float if finite and > 0, else raise :class:`InvalidParameterError`."""
    try:
        v = float(value)
    except (TypeError, ValueError) as exc:
        raise InvalidParameterError(f"{name}: got {value!r}; expected a positive real number.") from exc
    if not math.isfinite(v) or v <= 0.0:
        raise InvalidParameterError(f"{name}: got {value!r}; expected a finite number > 0. Pass a positive value.")
    return v


def check_mass_range(mass_range) -> tuple[float, float]:
    """Return ``(m_min, m_max)`` with 0 < m_min <= m_max, or raise :class:`InvalidParameterError`."""
    try:
        lo, hi = (float(mass_range[0]), float(mass_range[1]))
    except (TypeError, ValueError, IndexError) as exc:
        raise InvalidParameterError(
            f"mass_range: got {mass_range!r}; expected a pair (m_min, m_max) in kg, e.g. (0.1, 10.0)."
        ) from exc
    check_positive(lo, "mass_range[0]")
    check_positive(hi, "mass_range[1]")
    if lo > hi:
        raise InvalidParameterError(f"mass_range: got {mass_range!r} with m_min > m_max; swap the two values.")
    return lo, hi


def check_nonnegative(value: float, name: str) -> float:
    """Return ``value`` as float if finite and >= 0, else raise :class:`InvalidParameterError`."""
    try:
        v = float(value)
    except (TypeError, ValueError) as exc:
        raise InvalidParameterError(f"{name}: got {value!r}; expected a real number >= 0.") from exc
    if not math.isfinite(v) or v < 0.0:
        raise InvalidParameterError(f"{name}: got {value!r}; expected a finite number >= 0. Pass e.g. 9.81 or 0.0.")
    return v
