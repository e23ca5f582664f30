"""An independent plant for the pendulum tests: (59) under zero-order hold, integrated here by RK4 (not by
the env), theta from upright: theta_ddot = T / m + (g / L) sin(theta), L = 1 m, g = 9.81 m/s^2."""

from __future__ import annotations

import math

HALF_PI = math.pi / 2


def fine_tick(th: float, om: float, T: float, m: float, dt: float, h_max: float = 1e-4):
    """One tick of length dt (s) with torque T (N m) held, by RK4 at step <= h_max (s). Returns (theta,
    theta_dot) at the end (rad, rad/s), the smallest distance to the limits |theta| = pi/2 over the substeps
    (rad) and the largest theta_dot over them (rad/s)."""
    n = max(1, math.ceil(dt / h_max - 1e-9))
    h = dt / n
    c = T / m
    k = 9.81
    d_min = HALF_PI - abs(th)
    v_top = om
    for _ in range(n):
        a1 = c + k * math.sin(th)
        w2 = om + h / 2 * a1
        a2 = c + k * math.sin(th + h / 2 * om)
        w3 = om + h / 2 * a2
        a3 = c + k * math.sin(th + h / 2 * w2)
        w4 = om + h * a3
        a4 = c + k * math.sin(th + h * w3)
        th, om = th + h / 6 * (om + 2 * (w2 + w3) + w4), om + h / 6 * (a1 + 2 * (a2 + a3) + a4)
        d_min = min(d_min, HALF_PI - abs(th))
        v_top = max(v_top, om)
    return th, om, d_min, v_top
