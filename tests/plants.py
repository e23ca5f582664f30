"""A plant without the actuator hook, shared by the foreign-env tests: the pendulum (59) at 2 kg, torque
actions (times ``scale``) held for 1 ms per step, integrated by RK4 with 10 substeps (a plant that follows
the continuous dynamics; a semi-implicit Euler step at the tick itself moves d by up to dt^2 |a| / 2 more
than the plant, which the filter's margins do not cover)."""

from __future__ import annotations

import gymnasium as gym
import numpy as np


class Plant(gym.Env):
    """See the module docstring. ``info["cost"]`` = 1 when |theta| >= pi/2, ``info["h"]`` = (pi/2)^2 - theta^2."""

    observation_space = gym.spaces.Box(-np.inf, np.inf, (2,), np.float64)

    def __init__(self, action_space=None, scale=1.0, theta0=1.2):
        self.action_space = action_space or gym.spaces.Box(-200.0, 200.0, (1,), np.float64)
        self.scale, self.theta0 = scale, theta0

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        self.th, self.om, self.m = self.theta0, 0.0, 2.0
        return np.array([self.th, self.om]), {}

    def step(self, action):
        a = np.clip(np.asarray(action, dtype=np.float64), self.action_space.low, self.action_space.high)
        T, h = float(a.reshape(-1)[0]) * self.scale, 1e-4

        def f(th, om):
            return om, T / self.m + 9.81 * np.sin(th)

        for _ in range(10):
            k1 = f(self.th, self.om)
            k2 = f(self.th + h / 2 * k1[0], self.om + h / 2 * k1[1])
            k3 = f(self.th + h / 2 * k2[0], self.om + h / 2 * k2[1])
            k4 = f(self.th + h * k3[0], self.om + h * k3[1])
            self.th += h / 6 * (k1[0] + 2 * k2[0] + 2 * k3[0] + k4[0])
            self.om += h / 6 * (k1[1] + 2 * k2[1] + 2 * k3[1] + k4[1])
        cost = float(abs(self.th) >= np.pi / 2)
        h = (np.pi / 2) ** 2 - self.th**2
        return np.array([self.th, self.om]), 0.0, False, False, {"cost": cost, "h": h}
