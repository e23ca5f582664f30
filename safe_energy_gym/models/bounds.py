"""Inertia bounds c_l, c_u (Property 1 and 2) as the filter sees them: constants, never the masses.

The paper lumps everything into two constants. We keep them (``c_l``, ``c_u``, used where the paper's
formulas use them, e.g. the velocity rows (36)) and add separate, tighter constants where the paper
lumps them:

- ``e_lo``, ``e_hi``: e_lo |qdot|^2 <= E(q, qdot) <= e_hi |qdot|^2 (eq. (21), kinetic energy part);
- ``g_max``: |G(q)| <= g_max (eq. (21), gravity part), N m;
- ``s_lo``, ``s_hi``: bounds on the Schur-complement inertia D_s of (32) (Property 2 (a));
- ``mass_range``: the declared range (kg) the constants were derived from, or None for a preset.

The paper's presets do NOT cover the range 0.1-10 kg: Table II's c_u = 90 is below the gravity torque
m g = 98.1 N m at 10 kg, and c_l = 0.1 exceeds E/|qdot|^2 = m/2 = 0.05 at 0.1 kg. Use
:func:`pendulum_bounds` / :func:`arm_bounds` for constants that do.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from .._validate import check_mass_range, check_positive
from .arm import TwoLinkArm
from .pendulum import Pendulum


@dataclass(frozen=True)
class InertiaBounds:
    """Inertia constants known to the filter. All > 0; see the module docstring for units."""

    e_lo: float
    e_hi: float
    g_max: float
    c_l: float
    c_u: float
    s_lo: float
    s_hi: float
    mass_range: tuple[float, float] | None = None
    name: str = "custom"

    def __post_init__(self) -> None:
        for field in ("e_lo", "e_hi", "g_max", "c_l", "c_u", "s_lo", "s_hi"):
            check_positive(getattr(self, field), f"InertiaBounds.{field}")
        if self.e_lo > self.e_hi or self.c_l > self.c_u or self.s_lo > self.s_hi:
            from ..errors import InvalidParameterError

            raise InvalidParameterError(
                f"InertiaBounds: got lower > upper ({self}); expected e_lo <= e_hi, c_l <= c_u, s_lo <= s_hi."
            )

    @classmethod
    def lumped(cls, c_l: float, c_u: float, name: str) -> InertiaBounds:
        """The paper's convention: every lower constant c_l, every upper constant c_u."""
        return cls(e_lo=c_l, e_hi=c_u, g_max=c_u, c_l=c_l, c_u=c_u, s_lo=c_l, s_hi=c_u, name=name)


#: Table II (pendulum, position and velocity): c_l = 0.1, c_u = 90.
PAPER_PENDULUM = InertiaBounds.lumped(0.1, 90.0, "paper-table-II")
#: Table III, position constraint column: c_l = 0.1, c_u = 10.
PAPER_ARM_POSITION = InertiaBounds.lumped(0.1, 10.0, "paper-table-III-position")
#: Table III, velocity constraint column: c_l = 0.3, c_u = 5.
PAPER_ARM_VELOCITY = InertiaBounds.lumped(0.3, 5.0, "paper-table-III-velocity")


def pendulum_bounds(mass_range=(0.1, 10.0), model: Pendulum | None = None) -> InertiaBounds:
    """Bounds that truly cover ``mass_range`` (kg) for the pendulum (59).

    E = m theta_dot^2 / 2, |G| <= m g / L, D_s = D = m, D^-1 = 1/m.
    """
    lo, hi = check_mass_range(mass_range)
    model = model or Pendulum()
    g_max = hi * model.g / model.length
    c_l = min(lo / 2.0, lo, 1.0 / hi)
    c_u = max(hi / 2.0, hi, 1.0 / lo, g_max)
    return InertiaBounds(
        e_lo=lo / 2.0, e_hi=hi / 2.0, g_max=g_max, c_l=c_l, c_u=c_u, s_lo=lo, s_hi=hi,
        mass_range=(lo, hi), name=f"derived-pendulum[{lo:g},{hi:g}]",
    )


def arm_bounds(mass_range=(0.1, 10.0), model: TwoLinkArm | None = None) -> InertiaBounds:
    """Bounds that truly cover ``mass_range`` (kg, each link independently) for the arm of Section VI-B.

    Rigorous, from D = m1 A1 + m2 A2 (see :mod:`.arm`), valid for every q:
    lambda_max(D) <= trace D <= l^2 (m1 + 5 m2);  lambda_min(D) >= det D / trace D >= l^2 m1 m2 / (m1 + 5 m2);
    |G| <= g l sqrt(m2^2 + (m1 + 2 m2)^2). The Schur complement of the task-space inertia
    D_e = m2 I + m1 M1 (M1 >= 0 rank one) lies in [m2, m2 + m1 ||M1||]; ||M1|| is unbounded near the
    singularity, so s_hi is reported for the box workspace only through ``c_u``.
    """
    lo, hi = check_mass_range(mass_range)
    model = model or TwoLinkArm()
    l2 = model.length**2
    corners = [(a, b) for a in (lo, hi) for b in (lo, hi)]
    lam_hi = max(l2 * (a + 5.0 * b) for a, b in corners)
    # m1 m2 / (m1 + 5 m2) is increasing in both masses: its minimum is at (lo, lo).
    lam_lo = l2 * lo * lo / (lo + 5.0 * lo)
    g_max = model.g * model.length * math.hypot(hi, 3.0 * hi)
    s_lo, s_hi = lo, hi * 10.0
    c_l = min(lam_lo / 2.0, lam_lo, 1.0 / lam_hi, s_lo)
    c_u = max(lam_hi / 2.0, lam_hi, 1.0 / lam_lo, g_max, s_hi)
    return InertiaBounds(
        e_lo=lam_lo / 2.0, e_hi=lam_hi / 2.0, g_max=g_max, c_l=c_l, c_u=c_u, s_lo=s_lo, s_hi=s_hi,
        mass_range=(lo, hi), name=f"derived-arm[{lo:g},{hi:g}]",
    )


def check_bounds(bounds: InertiaBounds) -> InertiaBounds:
    """Return ``bounds`` if it is an :class:`InertiaBounds`, else raise a clear error."""
    if not isinstance(bounds, InertiaBounds):
        from ..errors import InvalidParameterError

        raise InvalidParameterError(
            f"bounds: got {type(bounds).__name__}; expected InertiaBounds (e.g. pendulum_bounds((0.1, 10)))."
        )
    return bounds


__all__ = [
    "PAPER_ARM_POSITION",
    "PAPER_ARM_VELOCITY",
    "PAPER_PENDULUM",
    "InertiaBounds",
    "arm_bounds",
    "check_bounds",
    "check_positive",
    "pendulum_bounds",
]
