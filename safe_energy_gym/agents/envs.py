"""Build the envs the agents train and evaluate on: the env, its safety filter and a per-episode cost tally.

``make_env(env_id, constraint, safety, backend)`` is plain Gymnasium (no SB3):
``gym.make`` -> the safety wrapper of ``safety`` (or none) ->
:class:`~safe_energy_gym.episode_cost.EpisodeCostWrapper` (the public tally, re-exported here).
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym

from ..episode_cost import EPISODE_INFO_KEYS, EpisodeCostWrapper
from ..errors import InvalidParameterError
from .config import FORMULATION_OF, SAFETY_CHOICES, SAFETY_NAMES, TrainConfig

__all__ = ["EPISODE_INFO_KEYS", "EpisodeCostWrapper", "check_buildable", "make_env", "make_env_from_config",
           "wrap_safety"]


def wrap_safety(env: gym.Env, safety: str, backend: str = "closed-form") -> gym.Env:
    """Put the filter named by ``safety`` (sampled | paper | model-based | none; energy = sampled) around ``env``."""
    from ..wrappers import EnergyCBFSafetyWrapper, ModelBasedCBFSafetyWrapper

    if safety not in SAFETY_CHOICES:
        raise InvalidParameterError(f"safety: got {safety!r}; expected one of {', '.join(SAFETY_NAMES)}.")
    formulation = FORMULATION_OF[safety]
    if formulation is None:
        return env
    if formulation == "model-based":
        return ModelBasedCBFSafetyWrapper(env, backend=backend)
    return EnergyCBFSafetyWrapper(env, backend=backend, formulation=formulation)


def make_env(env_id: str, constraint: str, safety: str, backend: str = "closed-form",
             mass_range: tuple[float, float] = (0.1, 10.0), render_mode: str | None = None,
             tally: bool = True) -> gym.Env:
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


def make_env_from_config(config: TrainConfig, **kwargs: Any) -> gym.Env:
    """:func:`make_env` with the env, constraint, filter, backend and mass range of ``config``."""
    return make_env(config.env_id, config.constraint, config.safety, config.backend, config.mass_range, **kwargs)


def check_buildable(config: TrainConfig) -> None:
    """Build (and close) one env of ``config`` so an unsupported combination fails before anything is written."""
    env = make_env_from_config(config)
    env.close()
