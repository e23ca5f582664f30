"""Agents: train and evaluate stable-baselines3 PPO behind the safety filter (the ``train`` extra).

Importing this package does not import stable-baselines3 or torch; the functions do, lazily, and raise
an error naming ``pip install "safe-energy-gym[train]"`` when they are missing.

    from safe_energy_gym.agents import make_config, train, evaluate
    summary = train(make_config("pendulum", safety="sampled"), "runs/pendulum")
    result = evaluate("runs/pendulum")

``SafetyEvalCallback`` (SB3's ``EvalCallback`` that also logs the evaluation episodes' cost) is in
:mod:`~safe_energy_gym.agents.eval_callback`.
"""

from __future__ import annotations

from typing import Any

from .config import PPOParams, TrainConfig, make_config
from .recipes import RECIPES, Recipe

__all__ = ["RECIPES", "PPOParams", "Recipe", "SafetyEvalCallback", "TrainConfig", "evaluate", "make_config",
           "train"]


def __getattr__(name: str) -> Any:
    if name == "train":
        from .train import train

        return train
    if name == "evaluate":
        from .evaluate import evaluate

        return evaluate
    if name == "SafetyEvalCallback":
        from .eval_callback import SafetyEvalCallback

        return SafetyEvalCallback
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
