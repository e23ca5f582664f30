"""The filtered ids: ``safe_energy_gym/Safe<Name>-v0`` = the env ``safe_energy_gym/<Name>-v0`` with the safety
filter and the episode-cost tally built in, so any tool that takes an env id gets both with no wrapper plumbing.

    env = gym.make("safe_energy_gym/SafePendulum-v0", constraint="velocity", mass_range=(0.5, 5.0),
                   formulation="sampled", backend="osqp")

is ``EpisodeCostWrapper(EnergyCBFSafetyWrapper(PendulumEnv(constraint=..., mass_range=...), formulation=...,
backend=...))`` inside the usual ``TimeLimit`` (200 steps) and ``OrderEnforcing``; ``gym.make_vec(id,
num_envs=N, vectorization_mode="vector_entry_point", ...)`` is the native vector env with the batched filter
and the per-env tally (:func:`make_safe_vector_env`). Keyword arguments:
``formulation`` (``"sampled"``, default; ``"paper"``; ``"model-based"``, the nominal-mass baseline;
``"energy"`` = ``"sampled"``), ``backend`` (``"closed-form"`` / ``"osqp"``), ``filter_kwargs`` (a dict passed
to the filter, e.g. ``{"bounds": ...}`` for ``"paper"``); every other keyword goes to the env
(``constraint``, ``mass_range``, ``render_mode``, ...). ``gym.make(env.spec)`` rebuilds the same env.
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
from gymnasium.envs.registration import load_env_creator, parse_env_id

from .episode_cost import EpisodeCostWrapper

NAMESPACE = "safe_energy_gym"


def safe_id(base_id: str) -> str:
    """``safe_energy_gym/Pendulum-v0`` -> ``safe_energy_gym/SafePendulum-v0``."""
    ns, name, version = parse_env_id(base_id)
    return f"{ns}/Safe{name}" + ("" if version is None else f"-v{version}")


def make_safe_env(
    base_id: str,
    formulation: str = "sampled",
    backend: str = "closed-form",
    filter_kwargs: dict[str, Any] | None = None,
    **env_kwargs: Any,
) -> gym.Env:
    """The env of ``base_id`` (built from its entry point with ``env_kwargs``), filtered and tallied.

    The entry point of every ``Safe...`` id (``base_id`` is in the id's registered kwargs).
    """
    from .wrappers import EnergyCBFSafetyWrapper, ModelBasedCBFSafetyWrapper, canonical_formulation

    creator = load_env_creator(gym.spec(base_id).entry_point)  # type: ignore[arg-type]
    env: gym.Env = creator(**env_kwargs)  # type: ignore[assignment]
    try:
        kw = dict(filter_kwargs or {})
        if canonical_formulation(formulation) == "model-based":
            safe: gym.Env = ModelBasedCBFSafetyWrapper(env, backend=backend, **kw)
        else:
            safe = EnergyCBFSafetyWrapper(env, backend=backend, formulation=formulation, **kw)
    except Exception:
        env.close()
        raise
    return EpisodeCostWrapper(safe)


def make_safe_vector_env(
    num_envs: int,
    base_id: str,
    formulation: str = "sampled",
    backend: str = "closed-form",
    filter_kwargs: dict[str, Any] | None = None,
    batch: str = "auto",
    **env_kwargs: Any,
) -> gym.vector.VectorEnv:
    """The native vector env of ``base_id`` (its ``vector_entry_point``, ``num_envs`` envs, ``env_kwargs``)
    with the batched safety filter and the per-env episode-cost tally: the ``vector_entry_point`` of every
    ``Safe...`` id whose base id has one, so ``gym.make_vec("safe_energy_gym/SafePendulum-v0", num_envs=N,
    vectorization_mode="vector_entry_point")`` is N ``gym.make("safe_energy_gym/SafePendulum-v0")``, batched.
    ``formulation="model-based"`` is the nominal-mass baseline, as for :func:`make_safe_env`; ``batch``:
    ``"auto"`` (compiled kernel) or ``"loop"`` (N scalar filters), see
    :class:`~safe_energy_gym.wrappers.VectorEnergyCBFSafetyWrapper`."""
    from .wrappers import VectorEnergyCBFSafetyWrapper, VectorEpisodeCostWrapper

    creator = load_env_creator(gym.spec(base_id).vector_entry_point)  # type: ignore[arg-type]
    env: gym.vector.VectorEnv = creator(num_envs=num_envs, **env_kwargs)  # type: ignore[assignment]
    try:
        safe = VectorEnergyCBFSafetyWrapper(env, backend=backend, formulation=formulation, batch=batch,
                                            **dict(filter_kwargs or {}))
    except Exception:
        env.close()
        raise
    return VectorEpisodeCostWrapper(safe)


def register_safe_envs(base_ids: list[str] | tuple[str, ...] | None = None) -> list[str]:
    """Register ``Safe<Name>`` for each base id (default: every env id of :mod:`.envs.registration`);
    idempotent. Returns the filtered ids."""
    if base_ids is None:
        from .envs import registration

        base_ids = tuple(registration._ENTRY_POINTS)
    out = []
    for base_id in base_ids:
        if base_id not in gym.registry:
            continue
        sid = safe_id(base_id)
        if sid not in gym.registry:
            base = gym.spec(base_id)
            vector = "safe_energy_gym.safe_envs:make_safe_vector_env" if base.vector_entry_point is not None else None
            gym.register(id=sid, entry_point="safe_energy_gym.safe_envs:make_safe_env",
                         kwargs={"base_id": base_id}, max_episode_steps=base.max_episode_steps,
                         disable_env_checker=True, vector_entry_point=vector)
        out.append(sid)
    return out
