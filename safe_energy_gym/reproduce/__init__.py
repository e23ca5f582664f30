"""Reproduction of the paper's Figs. 2-4 (``safe-energy-gym reproduce --out DIR``), beside ``bench/``.

- :mod:`.run`: the command (options, runs in worker processes, tables ``figN_*.json``/``.md``,
  ``reproduce.json``/``.md``);
- :mod:`.sims`: the closed-loop simulations (controllers from :mod:`safe_energy_gym.cbf`, continuous
  feedback in a stiff solver or zero-order hold at 10 kHz, 1 kHz, 50 Hz);
- :mod:`.plots`: the figures (matplotlib, the ``plot`` extra).
"""

from __future__ import annotations

from .run import FIGURES, add_arguments, run_cli

__all__ = ["FIGURES", "add_arguments", "run_cli"]
