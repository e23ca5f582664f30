"""Shared constants and helpers of the agent tests (a uniquely named module: several test folders
have a conftest.py, so ``from conftest import ...`` would pick whichever was imported first)."""

from __future__ import annotations

#: tiny training budgets (env steps, summed over envs)
TRAIN_STEPS = 2048
RESUME_STEPS = 1024
N_ENVS = 2
SAFETY_TAGS = ("safety/violations", "safety/cost_rate", "safety/intervention_rate", "safety/h_min",
               "safety/fallbacks", "safety/uncertified")


def train_argv(out, safety: str = "sampled", steps: int = TRAIN_STEPS, *extra) -> list:
    return ["train", "--env", "pendulum", "--safety", safety, "--timesteps", steps, "--n-envs", N_ENVS,
            "--seed", 0, "--out", out, "--no-progress", *extra]
