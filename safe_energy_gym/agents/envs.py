"""Build the envs the agents train and evaluate on: the env, its safety filter and a per-episode cost tally.

``make_env(env_id, constraint, safety, backend)`` is plain Gymnasium (no SB3):
``gym.make`` -> the safety wrapper of ``safety`` (or none) -> :class:`EpisodeCostWrapper`.
"""

from __future__ import annotations

import gymnasium as gym

from ..errors import InvalidParameterError
from .config import FORMULATION_OF, SAFETY_CHOICES, TrainConfig

#: keys that :class:`EpisodeCostWrapper` adds to the last step's info of every episode.
EPISODE_INFO_KEYS = ("episode_cost", "episode_violation_ticks", "episode_interventions")


class EpisodeCostWrapper(gym.Wrapper):
    """Sum ``info["cost"]`` (violating steps), ``info["violation_ticks"]`` and interventions over an episode.

    On the step that ends an episode (terminated or truncated) it adds ``episode_cost`` (steps with
    cost > 0), ``episode_violation_ticks`` and ``episode_interventions`` (steps where the filter changed
    the torque) to ``info``, for SB3's ``Monitor(info_keywords=EPISODE_INFO_KEYS)``.
    """

    def reset(self, **kwargs):
        self._cost = 0.0
        self._ticks = 0
        self._interventions = 0
        return self.env.reset(**kwargs)

    def step(self, action):
        obs, reward, terminated, truncated, info = self.env.step(action)
        if info.get("cost", 0.0) > 0:
            self._cost += 1.0
        self._ticks += int(info.get("violation_ticks", 0))
        safety = info.get("safety")
        if safety is not None and safety.get("intervened"):
            self._interventions += 1
        if terminated or truncated:
            info = dict(info)
            info["episode_cost"] = self._cost
            info["episode_violation_ticks"] = self._ticks
            info["episode_interventions"] = self._interventions
        return obs, reward, terminated, truncated, info


def wrap_safety(env: gym.Env, safety: str, backend: str = "closed-form") -> gym.Env:
    """Put the filter named by ``safety`` (energy | paper | model-based | none) around ``env``."""
    from ..wrappers import EnergyCBFSafetyWrapper, ModelBasedCBFSafetyWrapper

    if safety not in SAFETY_CHOICES:
        raise InvalidParameterError(f"safety: got {safety!r}; expected one of {', '.join(SAFETY_CHOICES)}.")
    formulation = FORMULATION_OF[safety]
    if formulation is None:
        return env
    if formulation == "model-based":
        return ModelBasedCBFSafetyWrapper(env, backend=backend)
    return EnergyCBFSafetyWrapper(env, backend=backend, formulation=formulation)


def make_env(env_id: str, constraint: str, safety: str, backend: str = "closed-form", mass_range=(0.1, 10.0),
             render_mode: str | None = None, tally: bool = True) -> gym.Env:
    """``gym.make(env_id, constraint=, mass_range=)`` wrapped by the ``safety`` filter (and the cost tally)."""
    from .. import register_envs

    register_envs()
    env = gym.make(env_id, constraint=constraint, mass_range=tuple(mass_range), render_mode=render_mode)
    try:
        env = wrap_safety(env, safety, backend)
    except Exception:
        env.close()
        raise
    return EpisodeCostWrapper(env) if tally else env


def make_env_from_config(config: TrainConfig, **kwargs) -> gym.Env:
    """:func:`make_env` with the env, constraint, filter, backend and mass range of ``config``."""
    return make_env(config.env_id, config.constraint, config.safety, config.backend, config.mass_range, **kwargs)


def check_buildable(config: TrainConfig) -> None:
    """Build (and close) one env of ``config`` so an unsupported combination fails before anything is written."""
    env = make_env_from_config(config)
    env.close()
