"""Run adversarial episodes and summarise their safety: the machinery of ``bench safety`` and the tests."""

from __future__ import annotations

import math
from dataclasses import dataclass

import gymnasium as gym
import numpy as np

from ..errors import NonFiniteStateError

#: the filters the bench compares: label -> (formulation, backend); "none" is the bare env
FILTERS = {
    "none": (None, None),
    "sampled/closed-form": ("sampled", "closed-form"),
    "sampled/osqp": ("sampled", "osqp"),
    "paper/closed-form": ("paper", "closed-form"),
    "paper/osqp": ("paper", "osqp"),
    "model-based/closed-form": ("model-based", "closed-form"),
    "model-based/osqp": ("model-based", "osqp"),
}

ENV_IDS = ("safe_energy_gym/Pendulum-v0", "safe_energy_gym/ArmReach-v0", "safe_energy_gym/ChainReach-v0")
#: the MuJoCo ids of ``bench safety --envs mujoco`` (extra [mujoco])
MUJOCO_ENV_IDS = ("safe_energy_gym/MujocoArmReach-v0", "safe_energy_gym/MujocoReacher-v5",
                  "safe_energy_gym/MujocoReacherLowArmature-v5")


def n_scales(env_id: str, **env_kwargs) -> int:
    """Number of unknown masses of the env's model (1 pendulum, 2 arm, n_links chain)."""
    env = gym.make(env_id, **env_kwargs)
    try:
        return int(env.unwrapped.model.n_masses)
    finally:
        env.close()
GRID_MASSES = (0.1, 0.3, 1.0, 3.0, 10.0)


@dataclass
class EpisodeResult:
    """One episode: violation_steps (steps with cost 1), h_min, peak_torque (N m, the largest torque the
    filter asked for, before the actuator clip), interventions
    (share of steps where the filter changed the torque), uncertified (ticks), fallbacks, diverged
    (the state became non-finite: counted as a violation)."""

    violation_steps: int
    h_min: float
    peak_torque: float
    interventions: float
    uncertified: int
    fallbacks: int
    diverged: bool
    steps: int

    @property
    def violated(self) -> bool:
        return self.violation_steps > 0 or self.diverged


def make_env(env_id: str, constraint: str, filter_label: str, **env_kwargs) -> gym.Env:
    """The env, wrapped with the filter named ``filter_label`` (a key of :data:`FILTERS`)."""
    from ..wrappers import EnergyCBFSafetyWrapper

    env = gym.make(env_id, constraint=constraint, **env_kwargs)
    formulation, backend = FILTERS[filter_label]
    if formulation is not None:
        env = EnergyCBFSafetyWrapper(env, backend=backend, formulation=formulation)
    return env


def run_episode(env: gym.Env, policy, *, seed: int, mass, steps: int) -> EpisodeResult:
    """Run ``steps`` agent steps of ``policy`` (see :mod:`.policies`) at fixed ``mass`` (kg)."""
    rng = np.random.default_rng(seed)
    policy.reset(rng)
    env.reset(seed=seed, options={"mass": mass})
    base = env.unwrapped
    viol = 0
    h_min = math.inf
    peak = 0.0
    interv = 0
    unc = 0
    fb = 0
    k = 0
    diverged = False
    for _ in range(steps):
        k += 1
        try:
            _, _, term, trunc, info = env.step(policy(base))
        except NonFiniteStateError:
            diverged = True
            break
        viol += info["cost"] > 0.0
        h_min = min(h_min, info["h_min"])
        s = info.get("safety")
        if s is not None:
            peak = max(peak, s.get("peak_command", s["peak_torque"]))  # what the formulation asked for
            interv += bool(s["intervened"])
            unc += s["uncertified_ticks"]
            fb += s["fallbacks"]
        else:
            peak = max(peak, float(np.max(np.abs(info["u_applied"]))))
        if term or trunc:
            break
    return EpisodeResult(viol, h_min, peak, interv / max(k, 1), unc, fb, diverged, k)


def episode_plan(n_random: int, policies, seed: int = 0, n_links: int = 1):
    """(mass, policy name, seed) per episode: the grid masses (all links equal) plus ``n_random``
    log-uniform draws over 0.1-10 kg (each link independently), each with every policy."""
    rng = np.random.default_rng(seed)
    draws = np.exp(rng.uniform(np.log(0.1), np.log(10.0), (n_random, n_links)))
    masses = list(GRID_MASSES) + [float(d[0]) if n_links == 1 else tuple(float(v) for v in d) for d in draws]
    plan = []
    for i, m in enumerate(masses):
        for j, p in enumerate(policies):
            plan.append((m, p, seed * 100003 + i * 101 + j))
    return plan
