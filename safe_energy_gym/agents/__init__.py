"""Agents: train and evaluate stable-baselines3 PPO behind the safety filter (the ``train`` extra).

Importing this package does not import stable-baselines3 or torch; the functions do, lazily, and raise
an error naming ``pip install "safe-energy-gym[train]"`` when they are missing.

    from safe_energy_gym.agents import make_config
    from safe_energy_gym.agents.evaluate import evaluate
    from safe_energy_gym.agents.train import train
    summary = train(make_config("pendulum", safety="sampled"), "runs/pendulum")
    result = evaluate("runs/pendulum")

(``safe_energy_gym.agents.train`` and ``.evaluate`` are the modules: Python sets a package attribute to
its submodule once the submodule is imported, so a package-level alias of the same name could not stay
the function.)

``SafetyEvalCallback`` (SB3's ``EvalCallback`` that also logs the evaluation episodes' cost) is in
:mod:`~safe_energy_gym.agents.eval_callback`.
"""

from __future__ import annotations

from typing import Any

from .config import PPOParams, TrainConfig, make_config
from .recipes import RECIPES, Recipe

__all__ = ["RECIPES", "PPOParams", "Recipe", "SafetyEvalCallback", "TrainConfig", "make_config"]


def __getattr__(name: str) -> Any:
    if name == "SafetyEvalCallback":
        from .eval_callback import SafetyEvalCallback

        return SafetyEvalCallback
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
