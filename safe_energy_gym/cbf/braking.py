"""The one-tick condition of the sampled-data braking barrier, shared by the pendulum and the arm.

Per limit (distance d to it, speed v toward it, a_b the braking deceleration):

    h_s = d - eps - v_+^2 / (2 a_b)                                                          (S1)

With an upper bound A on the acceleration toward the limit over the whole tick of length dt,
d(t) >= d0 - v0 t - A t^2 / 2 and v(t) <= v0 + A t. The tick is admissible if

    (i)  d(t) >= eps on the whole tick, and
    (ii) h_s(end) >= (1 - lam_eff) h_s(now),  lam_eff = min(1, lam + h_s(now) / h_smooth),     (S3)

and both are monotone in A, so they give one largest admissible A. Any lam_eff in (0, 1] keeps the
guarantee (only h_s(end) >= 0 is needed for safety, and full braking never decreases h_s); the state
dependent rate lets the agent act freely far from the limit (lam_eff = 1) and approaches the limit
geometrically near it (lam_eff -> lam), which removes the bang-bang chatter of lam = 1 at the boundary.

Both functions are compiled (:mod:`._jit`): the compiled kernels of the filters call them directly.
"""

from __future__ import annotations

import math

from ._jit import njit


@njit
def decay_target(h0: float, lam: float, h_smooth: float) -> float:
    """(1 - lam_eff) h0 of (S3) (ii), >= 0."""
    if h0 <= 0.0:
        return 0.0
    lam_eff = lam + h0 / h_smooth
    return 0.0 if lam_eff >= 1.0 else (1.0 - lam_eff) * h0


@njit
def max_face_acceleration(d0: float, v0: float, dt: float, a_b: float, eps: float, lam: float,
                          h_smooth: float = math.inf) -> float:
    """Largest worst-case acceleration toward the limit (m/s^2 or rad/s^2) satisfying (S3) (i), (ii).

    d0 (m or rad), v0 (m/s or rad/s, positive toward the limit), dt (s), a_b > 0, eps >= 0, lam in (0, 1],
    h_smooth > 0 (m or rad; inf gives the constant rate lam). Returns -inf if a_b <= 0 (no braking
    authority: nothing is admissible).
    """
    if a_b <= 0.0:
        return -math.inf
    h0 = d0 - eps - (v0 * v0 if v0 > 0.0 else 0.0) / (2.0 * a_b)
    target = decay_target(h0, lam, h_smooth)
    # (ii): h_end(A) = d0 - eps - v0 dt - A dt^2 / 2 - (v0 + A dt)_+^2 / (2 a_b) >= target
    r = d0 - eps - 0.5 * v0 * dt - target
    if r >= 0.0:
        x = a_b * (-0.5 * dt + math.sqrt(0.25 * dt * dt + 2.0 * r / a_b))  # v_end at equality
        a_ii = (x - v0) / dt
    else:
        a_ii = 2.0 * (d0 - eps - v0 * dt - target) / (dt * dt)
    # (i): min over the tick of d0 - v0 t - A t^2 / 2 >= eps (interior minimum when braking from v0 > 0)
    a_i = 2.0 * (d0 - eps - v0 * dt) / (dt * dt)
    if v0 > 0.0 and a_i < -v0 / dt:
        a_i = -v0 * v0 / (2.0 * max(d0 - eps, 1e-300))
    return min(a_ii, a_i)
