"""Sweeps on Ray Tune (the ``sweep`` extra): a grid of ``train`` + ``evaluate`` runs, locally or on a cluster.

Importing this package imports neither ray nor stable-baselines3; :func:`run_sweep` does.

    from safe_energy_gym.sweep import load_config, run_sweep
    summary = run_sweep(load_config("examples/sweep_pendulum.yaml"), "sweeps/pendulum")
"""

from __future__ import annotations

from .config import SweepConfig, SweepConfigError, TrialSpec, load_config, parse_config

__all__ = ["SweepConfig", "SweepConfigError", "TrialSpec", "load_config", "parse_config", "run_sweep"]


def __getattr__(name: str):
    if name == "run_sweep":
        from .runner import run_sweep

        return run_sweep
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
