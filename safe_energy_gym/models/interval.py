"""Minimal interval arithmetic for rigorous enclosures of a model's functions over a state box.

Two faces of one set of rules (one copy of the math):

- compiled primitives on float pairs, ``iv_*`` below (``from safe_energy_gym.cbf._jit import njit``:
  numba, or plain Python under ``SAFE_ENERGY_GYM_JIT=0``), each returning ``(lo, hi)``: the bundled models'
  compiled enclosures (``enclose_arrays``) are written with them;
- an :class:`Interval` ``[lo, hi]`` class built on them, supporting ``+ - *`` with intervals and floats,
  :func:`isin`, :func:`icos` and :func:`isq` (the square, tight when the interval contains 0), for users
  who write their own model's ``enclose`` in Python.

Every operation returns an interval that contains the exact result for every point of its arguments.
Floating-point rounding is covered by widening each result outward by a relative ``SLACK`` (1e-12) plus
``TINY`` (1e-300), which bounds the rounding error of one IEEE-754 operation (<= 2^-53 relative, or
2^-1075 absolute when subnormal) many times over (directed rounding is not used); ``iv_cos`` / ``iv_sin``
widen by a further 1e-15 absolute for the libm error of cos/sin (< 1 ulp) and return [-1, 1] for angles
beyond 1e8 rad (where the float k pi of an extremum is no longer within 1e-8 of the true one). ``SLACK``
and ``TINY`` are compile-time constants of the compiled primitives.
"""

from __future__ import annotations

import math

from ..cbf._jit import njit

SLACK = 1e-12
TINY = 1e-300
_TRIG_ABS = 1e-15  # extra absolute widening of cos / sin (libm error)
# |angle| (rad) beyond which cos / sin are enclosed by [-1, 1]: below it the float k * pi of an extremum is
# within k 1.2e-16 + ulp / 2 <= 1.2e-8 rad of the true k pi, so an extremum missed by the test moves the
# value by <= (1.2e-8)^2 / 2 < 1e-16, inside _TRIG_ABS (Python's Interval before the compiled primitives
# had no such bound: a 1e15 angle could miss an extremum by 0.04 rad).
_TRIG_HUGE = 1e8


@njit
def iv_widen(lo, hi):
    """[lo, hi] widened outward by SLACK |.| + TINY (covers one rounding of lo and of hi)."""
    return lo - SLACK * abs(lo) - TINY, hi + SLACK * abs(hi) + TINY


@njit
def iv_add(al, ah, bl, bh):
    """[a] + [b]."""
    return iv_widen(al + bl, ah + bh)


@njit
def iv_add_f(al, ah, f):
    """[a] + f (f a float)."""
    return iv_widen(al + f, ah + f)


@njit
def iv_sub(al, ah, bl, bh):
    """[a] - [b]."""
    return iv_widen(al - bh, ah - bl)


@njit
def iv_sub_f(al, ah, f):
    """[a] - f."""
    return iv_widen(al - f, ah - f)


@njit
def iv_rsub_f(f, al, ah):
    """f - [a]."""
    return iv_widen(f - ah, f - al)


@njit
def iv_mul(al, ah, bl, bh):
    """[a] * [b] (the extremes of the four endpoint products)."""
    p1, p2, p3, p4 = al * bl, al * bh, ah * bl, ah * bh
    return iv_widen(min(p1, p2, p3, p4), max(p1, p2, p3, p4))


@njit
def iv_mul_f(al, ah, f):
    """[a] * f."""
    x, y = al * f, ah * f
    return iv_widen(min(x, y), max(x, y))


@njit
def iv_sq(lo, hi):
    """[x]^2 (tight: [0, max^2] when [x] contains 0)."""
    if lo >= 0.0:
        return iv_widen(lo * lo, hi * hi)
    if hi <= 0.0:
        return iv_widen(hi * hi, lo * lo)
    return iv_widen(0.0, max(lo * lo, hi * hi))


@njit
def _iv_trig_extrema(lo, hi, shift, f_lo, f_hi):
    """Enclosure of a sinusoid with values f_lo, f_hi at the ends and extrema +-1 at k pi + shift (+1 for k
    even): the endpoints and every extremum inside, widened (cos: shift 0; sin: shift pi/2)."""
    if not (lo == lo and hi == hi):
        return math.nan, math.nan
    if hi - lo >= 2.0 * math.pi or abs(lo) > _TRIG_HUGE or abs(hi) > _TRIG_HUGE:
        return -1.0, 1.0
    vlo, vhi = min(f_lo, f_hi), max(f_lo, f_hi)
    k = float(math.ceil((lo - shift) / math.pi))
    while k * math.pi + shift <= hi:
        if abs(int(k)) % 2 == 0:
            vhi = 1.0
        else:
            vlo = -1.0
        k += 1.0
    wl, wh = iv_widen(vlo, vhi)
    return max(wl - _TRIG_ABS, -1.0), min(wh + _TRIG_ABS, 1.0)


@njit
def iv_cos(lo, hi):
    """cos over [lo, hi] (exact extrema: the endpoints and the multiples of pi inside, widened)."""
    return _iv_trig_extrema(lo, hi, 0.0, math.cos(lo), math.cos(hi))


@njit
def iv_sin(lo, hi):
    """sin over [lo, hi] (the endpoints and the points pi/2 + k pi inside, widened)."""
    return _iv_trig_extrema(lo, hi, 0.5 * math.pi, math.sin(lo), math.sin(hi))


class Interval:
    """A closed interval [lo, hi] of reals (floats, lo <= hi); arithmetic by the ``iv_*`` primitives."""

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
            return Interval(*iv_add(self.lo, self.hi, o.lo, o.hi))
        return Interval(*iv_add_f(self.lo, self.hi, float(o)))

    __radd__ = __add__

    def __neg__(self):
        return Interval(-self.hi, -self.lo)

    def __sub__(self, o):
        if isinstance(o, Interval):
            return Interval(*iv_sub(self.lo, self.hi, o.lo, o.hi))
        return Interval(*iv_sub_f(self.lo, self.hi, float(o)))

    def __rsub__(self, o):
        return Interval(*iv_rsub_f(float(o), self.lo, self.hi))

    def __mul__(self, o):
        if isinstance(o, Interval):
            return Interval(*iv_mul(self.lo, self.hi, o.lo, o.hi))
        return Interval(*iv_mul_f(self.lo, self.hi, float(o)))

    __rmul__ = __mul__


def as_interval(x) -> Interval:
    return x if isinstance(x, Interval) else Interval(float(x))


def isq(x) -> Interval:
    """x^2 (tight: [0, max^2] when x contains 0)."""
    x = as_interval(x)
    return Interval(*iv_sq(x.lo, x.hi))


def icos(x) -> Interval:
    """cos over an interval (exact extrema: endpoints and the multiples of pi inside)."""
    x = as_interval(x)
    return Interval(*iv_cos(x.lo, x.hi))


def isin(x) -> Interval:
    """sin over an interval (endpoints and pi/2 + k pi inside)."""
    x = as_interval(x)
    return Interval(*iv_sin(x.lo, x.hi))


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


__all__ = [
    "Interval", "as_interval", "box", "icos", "interval_pair", "isin", "isq", "iv_add", "iv_add_f", "iv_cos",
    "iv_mul", "iv_mul_f", "iv_rsub_f", "iv_sin", "iv_sq", "iv_sub", "iv_sub_f", "iv_widen", "radius_from",
]
