"""Agents: train and evaluate stable-baselines3 PPO behind the safety filter (the ``train`` extra).

Importing this package does not import stable-baselines3 or torch; the functions do, lazily, and raise
an error naming ``pip install "safe-energy-gym[train]"`` when they are missing.

    from safe_energy_gym.agents import make_config, train, evaluate
    summary = train(make_config("pendulum", safety="energy"), "runs/pendulum")
    result = evaluate("runs/pendulum")
"""

from __future__ import annotations

from .config import PPOParams, TrainConfig, make_config
from .recipes import RECIPES, Recipe

__all__ = ["RECIPES", "PPOParams", "Recipe", "TrainConfig", "evaluate", "make_config", "train"]


def __getattr__(name: str):
    if name == "train":
        from .train import train

        return train
    if name == "evaluate":
        from .evaluate import evaluate

        return evaluate
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
