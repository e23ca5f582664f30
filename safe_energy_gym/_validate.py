"""Input checks shared by the math and the envs (fast paths: plain Python where possible)."""

from __future__ import annotations

import math

import numpy as np

from .errors import InvalidInputError, InvalidParameterError


def as_vector(x, n: int, name: str) -> np.ndarray:
    """Return ``x`` as a finite float64 vector of shape (n,), or raise :class:`InvalidInputError`."""
    try:
        arr = np.asarray(x, dtype=np.float64)
    except OverflowError as exc:
        raise InvalidInputError(
            f"{name}: got a value too large for a float64 ({_short(x)}); expected finite values of shape ({n},). "
            "Check the upstream computation (policy output, sensor) before filtering."
        ) from exc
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


def _short(x, limit: int = 80) -> str:
    """repr(x) cut to ``limit`` characters (huge ints have 400-digit reprs)."""
    try:
        r = repr(x)
    except Exception:  # pragma: no cover - exotic objects
        r = f"<{type(x).__name__}>"
    return r if len(r) <= limit else r[: limit - 3] + "..."


def _as_float(value, name: str, expected: str) -> float:
    if isinstance(value, (bool, np.bool_, str, bytes)):
        raise InvalidParameterError(f"{name}: got {_short(value)} ({type(value).__name__}); expected {expected}.")
    try:
        return float(value)
    except OverflowError as exc:
        raise InvalidParameterError(f"{name}: got {_short(value)}, too large for a float; expected {expected}.") from exc
    except (TypeError, ValueError) as exc:
        raise InvalidParameterError(f"{name}: got {_short(value)}; expected {expected}.") from exc


def check_real(value, name: str, lo: float = -math.inf, hi: float = math.inf, *, lo_open: bool = False,
               hi_open: bool = False) -> float:
    """``value`` as a finite float in the interval (lo/hi, open or closed), else :class:`InvalidParameterError`.

    The message names the setting, what was got, the interval expected and how to fix it.
    """
    lb, rb = ("(" if lo_open else "["), (")" if hi_open else "]")
    expected = f"a finite number in {lb}{lo:g}, {hi:g}{rb}"
    v = _as_float(value, name, expected)
    ok = math.isfinite(v) and (v > lo if lo_open else v >= lo) and (v < hi if hi_open else v <= hi)
    if not ok:
        raise InvalidParameterError(f"{name}: got {_short(value)}; expected {expected}. Pass a value in that range.")
    return v


def check_flag(value, name: str) -> bool:
    """``value`` as a bool (True/False only), else :class:`InvalidParameterError`."""
    if isinstance(value, (bool, np.bool_)):
        return bool(value)
    raise InvalidParameterError(f"{name}: got {_short(value)}; expected True or False.")


def check_count(value, name: str, minimum: int = 1, maximum: int = 10**9) -> int:
    """``value`` as an int in [minimum, maximum] (no bools, no fractional floats), else InvalidParameterError."""
    ok = isinstance(value, (int, np.integer)) and not isinstance(value, (bool, np.bool_))
    if not ok or not minimum <= int(value) <= maximum:
        raise InvalidParameterError(
            f"{name}: got {_short(value)}; expected an integer in [{minimum}, {maximum}]."
        )
    return int(value)


def check_positive_vector(value, n: int, name: str, what: str = "a positive value") -> np.ndarray:
    """``value`` as a float64 array of shape (n,), finite and > 0: a scalar (the same for every entry) or a
    sequence of n; else :class:`InvalidParameterError` naming ``what`` (e.g. "a torque in N m") and n."""
    expected = f"{what} (finite, > 0), or a sequence of {n} of them" if n > 1 else f"{what} (finite, > 0)"
    if isinstance(value, (str, bytes, bool, np.bool_)):
        raise InvalidParameterError(f"{name}: got {_short(value)}; expected {expected}.")
    try:
        arr = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError, OverflowError) as exc:
        raise InvalidParameterError(f"{name}: got {_short(value)}; expected {expected}.") from exc
    if arr.ndim == 0:
        arr = np.full(n, float(arr))
    if arr.shape != (n,) or not np.all(np.isfinite(arr)) or np.any(arr <= 0):
        raise InvalidParameterError(f"{name}: got {_short(value)}; expected {expected}.")
    return arr


def check_positive(value: float, name: str) -> float:
    """Return ``value`` as float if finite and > 0, else raise :class:`InvalidParameterError`."""
    v = _as_float(value, name, "a positive real number")
    if not math.isfinite(v) or v <= 0.0:
        raise InvalidParameterError(f"{name}: got {value!r}; expected a finite number > 0. Pass a positive value.")
    return v


def check_mass_range(mass_range) -> tuple[float, float]:
    """Return ``(m_min, m_max)`` with 0 < m_min <= m_max, or raise :class:`InvalidParameterError`."""
    expected = "a pair (m_min, m_max) in kg, e.g. (0.1, 10.0)"
    if isinstance(mass_range, (str, bytes)) or not hasattr(mass_range, "__len__") or len(mass_range) != 2:
        raise InvalidParameterError(f"mass_range: got {_short(mass_range)}; expected {expected}.")
    lo = _as_float(mass_range[0], "mass_range[0]", "a mass in kg > 0")
    hi = _as_float(mass_range[1], "mass_range[1]", "a mass in kg > 0")
    check_positive(lo, "mass_range[0]")
    check_positive(hi, "mass_range[1]")
    if lo > hi:
        raise InvalidParameterError(f"mass_range: got {mass_range!r} with m_min > m_max; swap the two values.")
    return lo, hi


def check_nonnegative(value: float, name: str) -> float:
    """Return ``value`` as float if finite and >= 0, else raise :class:`InvalidParameterError`."""
    v = _as_float(value, name, "a real number >= 0")
    if not math.isfinite(v) or v < 0.0:
        raise InvalidParameterError(f"{name}: got {value!r}; expected a finite number >= 0. Pass e.g. 9.81 or 0.0.")
    return v
