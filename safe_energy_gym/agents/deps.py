"""Lazy imports of the optional dependencies (the ``train`` and ``plot`` extras).

Nothing here is imported at package import time: :func:`import_sb3` is called inside the functions
that train or load agents, :func:`import_pyplot` inside the plotting functions.
"""

from __future__ import annotations

import importlib
import importlib.util
from types import ModuleType

from ..errors import SafeEnergyGymError

TRAIN_HINT = 'pip install "safe-energy-gym[train]"'
PLOT_HINT = 'pip install "safe-energy-gym[plot]"'


class MissingDependencyError(SafeEnergyGymError, ImportError):
    """An optional dependency is not installed; the message names the ``pip install`` that fixes it."""


def import_sb3(threads: int = 1) -> ModuleType:
    """Import stable-baselines3 and torch, limit torch to ``threads`` CPU threads; return the sb3 module.

    Raises :class:`MissingDependencyError` naming ``pip install "safe-energy-gym[train]"`` when missing.
    """
    try:
        import stable_baselines3
        import torch
    except ImportError as exc:
        raise MissingDependencyError(
            f"training needs stable-baselines3 and torch ({exc.name or exc} is missing): {TRAIN_HINT}"
        ) from exc
    if threads and threads > 0:
        torch.set_num_threads(int(threads))
    return stable_baselines3


def import_pyplot() -> ModuleType:
    """matplotlib.pyplot on the non-interactive Agg backend, or :class:`MissingDependencyError`."""
    try:
        import matplotlib
    except ImportError as exc:
        raise MissingDependencyError(f"plots need matplotlib: {PLOT_HINT}") from exc
    matplotlib.use("Agg", force=True)
    return importlib.import_module("matplotlib.pyplot")


def has_progress_bar_deps() -> bool:
    """Whether SB3's progress bar can run (it needs tqdm and rich)."""
    return all(importlib.util.find_spec(m) is not None for m in ("tqdm", "rich"))
