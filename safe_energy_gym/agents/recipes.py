"""Tuned per-env PPO recipes: hyperparameters, default training length and number of envs.

The pendulum recipe gives a useful agent (it tracks targets for all masses in 0.1-10 kg while the sampled
(default) filter keeps it inside |theta| <= pi/2) in a few minutes on 2 CPU cores with one torch thread.
``RECIPES`` is keyed by env id; ``(env id, constraint)`` keys override it for one constraint.
"""

from __future__ import annotations

from dataclasses import dataclass

from ..envs.registration import ARM_ID, PENDULUM_ID
from .params import PPOParams, resolve_env_id


@dataclass(frozen=True)
class Recipe:
    """Default PPO hyperparameters (:class:`PPOParams`), env steps per run and parallel envs."""

    ppo: PPOParams
    timesteps: int
    n_envs: int
    note: str = ""


RECIPES: dict[str | tuple[str, str], Recipe] = {
    PENDULUM_ID: Recipe(
        ppo=PPOParams(
            learning_rate=1e-3,
            n_steps=256,
            batch_size=256,
            n_epochs=10,
            gamma=0.95,
            gae_lambda=0.95,
            clip_range=0.2,
            ent_coef=0.0,
            net_arch=(64, 64),
            log_std_init=-0.5,
        ),
        timesteps=100_000,
        n_envs=4,
        note="tracks the target angle; ~2-3 min on 2 cores with the sampled filter",
    ),
    ARM_ID: Recipe(
        ppo=PPOParams(
            learning_rate=3e-4,
            n_steps=512,
            batch_size=256,
            n_epochs=10,
            gamma=0.98,
            gae_lambda=0.95,
            net_arch=(64, 64),
            log_std_init=-0.5,
        ),
        timesteps=300_000,
        n_envs=4,
        note="reaching; slower per step (2 links, filter on every tick)",
    ),
}


def get_recipe(env_id: str, constraint: str = "position") -> Recipe:
    """The recipe for ``(env_id, constraint)``, else for ``env_id`` (a full id or a short name)."""
    env_id = resolve_env_id(env_id)
    return RECIPES.get((env_id, constraint), RECIPES[env_id])
