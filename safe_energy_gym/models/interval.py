"""Minimal interval arithmetic for rigorous enclosures of a model's functions over a state box.

An :class:`Interval` ``[lo, hi]`` supports ``+ - *`` with intervals and floats, :func:`isin`, :func:`icos`
and :func:`isq` (the square, tight when the interval contains 0). Every operation returns an interval that
contains the exact result for every point of its arguments; floating-point rounding is covered by widening
each result by a relative ``SLACK`` (1e-12) plus ``TINY`` (1e-300), which bounds the rounding error of one
IEEE-754 operation many times over (directed rounding is not used).

Used by the built-in models' ``enclose`` (the optional part of the robot-model protocol,
:mod:`.protocol`) and available to users who write their own models.
"""

from __future__ import annotations

import math

SLACK = 1e-12
TINY = 1e-300


def _widen(lo: float, hi: float) -> Interval:
    return Interval(lo - SLACK * abs(lo) - TINY, hi + SLACK * abs(hi) + TINY)


class Interval:
    """A closed interval [lo, hi] of reals (floats, lo <= hi)."""

    __slots__ = ("hi", "lo")

    def __init__(self, lo: float, hi: float | None = None) -> None:
        self.lo = float(lo)
        self.hi = float(lo if hi is None else hi)

    def __repr__(self) -> str:
        return f"Interval({self.lo!r}, {self.hi!r})"

    @property
    def mid(self) -> float:
        return 0.5 * (self.lo + self.hi)

    @property
    def mag(self) -> float:
        """max |x| over the interval."""
        return max(abs(self.lo), abs(self.hi))

    def contains(self, x: float) -> bool:
        return self.lo <= x <= self.hi

    def __add__(self, o):
        if isinstance(o, Interval):
            return _widen(self.lo + o.lo, self.hi + o.hi)
        return _widen(self.lo + o, self.hi + o)

    __radd__ = __add__

    def __neg__(self):
        return Interval(-self.hi, -self.lo)

    def __sub__(self, o):
        if isinstance(o, Interval):
            return _widen(self.lo - o.hi, self.hi - o.lo)
        return _widen(self.lo - o, self.hi - o)

    def __rsub__(self, o):
        return _widen(o - self.hi, o - self.lo)

    def __mul__(self, o):
        if isinstance(o, Interval):
            p = (self.lo * o.lo, self.lo * o.hi, self.hi * o.lo, self.hi * o.hi)
            return _widen(min(p), max(p))
        a, b = self.lo * o, self.hi * o
        return _widen(min(a, b), max(a, b))

    __rmul__ = __mul__


def as_interval(x) -> Interval:
    return x if isinstance(x, Interval) else Interval(float(x))


def isq(x) -> Interval:
    """x^2 (tight: [0, max^2] when x contains 0)."""
    x = as_interval(x)
    if x.lo >= 0.0:
        return _widen(x.lo * x.lo, x.hi * x.hi)
    if x.hi <= 0.0:
        return _widen(x.hi * x.hi, x.lo * x.lo)
    return _widen(0.0, max(x.lo * x.lo, x.hi * x.hi))


def icos(x) -> Interval:
    """cos over an interval (exact extrema: endpoints and the multiples of pi inside)."""
    x = as_interval(x)
    if x.hi - x.lo >= 2.0 * math.pi:
        return Interval(-1.0, 1.0)
    vals = [math.cos(x.lo), math.cos(x.hi)]
    k = math.ceil(x.lo / math.pi)
    while k * math.pi <= x.hi:
        vals.append(1.0 if k % 2 == 0 else -1.0)
        k += 1
    lo, hi = _widen(min(vals), max(vals)).lo, _widen(min(vals), max(vals)).hi
    return Interval(max(lo - 1e-15, -1.0), min(hi + 1e-15, 1.0))


def isin(x) -> Interval:
    """sin over an interval: sin(x) = cos(x - pi/2) with the shift enclosed."""
    x = as_interval(x)
    if x.hi - x.lo >= 2.0 * math.pi:
        return Interval(-1.0, 1.0)
    vals = [math.sin(x.lo), math.sin(x.hi)]
    k = math.ceil((x.lo - 0.5 * math.pi) / math.pi)
    while k * math.pi + 0.5 * math.pi <= x.hi:
        vals.append(1.0 if k % 2 == 0 else -1.0)
        k += 1
    w = _widen(min(vals), max(vals))
    return Interval(max(w.lo - 1e-15, -1.0), min(w.hi + 1e-15, 1.0))


def box(lo, hi) -> list[Interval]:
    """A list of intervals from two equal-length sequences."""
    return [Interval(float(a), float(b)) for a, b in zip(lo, hi, strict=True)]


def radius_from(iv: Interval, x0: float) -> float:
    """sup |x - x0| over the interval (x0 need not be inside)."""
    return max(abs(iv.hi - x0), abs(x0 - iv.lo))


def interval_pair(m) -> tuple:
    """(lo, hi) numpy arrays from a (nested) list of Intervals / floats (vector or matrix)."""
    import numpy as np

    if m and isinstance(m[0], (list, tuple)):
        lo = [[v.lo if isinstance(v, Interval) else float(v) for v in row] for row in m]
        hi = [[v.hi if isinstance(v, Interval) else float(v) for v in row] for row in m]
    else:
        lo = [v.lo if isinstance(v, Interval) else float(v) for v in m]
        hi = [v.hi if isinstance(v, Interval) else float(v) for v in m]
    return np.array(lo), np.array(hi)


__all__ = ["Interval", "as_interval", "box", "icos", "interval_pair", "isin", "isq", "radius_from"]
