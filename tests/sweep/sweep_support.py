"""Shared helpers of the sweep tests (a uniquely named module: several test folders have a conftest.py)."""

from __future__ import annotations

import contextlib
import importlib
import io
import json
import os
from pathlib import Path

import pytest

#: tiny budgets: these tests check the plumbing (Ray, folders, records, resume, errors), not the learning
TINY_TRAIN = {"timesteps": 256, "n_envs": 1, "checkpoint_every": 0,
              "ppo": {"n_steps": 128, "batch_size": 64, "n_epochs": 1, "net_arch": [16, 16]}}
TINY_EVAL = {"masses": [1.0], "episodes": 1, "filters": ["sampled", "none"], "plots": False}


def require(module: str):
    """Import ``module``; skip when it is missing, except in CI (CI=true), where the test must fail."""
    try:
        return importlib.import_module(module)
    except ImportError:
        if os.environ.get("CI") == "true":
            raise
        pytest.skip(f"{module} is not installed (pip install -e \".[dev]\" installs it)", allow_module_level=True)


def write_config(path: Path, grid: dict, train: dict | None = None, evaluate: dict | None = None, **top) -> Path:
    """Write a sweep config (YAML is a superset of JSON, so JSON text is a valid YAML file)."""
    data = {"name": path.stem, "grid": grid, "train": TINY_TRAIN if train is None else train,
            "evaluate": TINY_EVAL if evaluate is None else evaluate, **top}
    path.write_text(json.dumps(data, indent=2))
    return path


class CLIResult:
    def __init__(self, rc: int, out: str, err: str) -> None:
        self.rc, self.out, self.err = rc, out, err

    def __repr__(self) -> str:  # shown by pytest on failure
        return f"CLIResult(rc={self.rc}, out={self.out[-3000:]!r}, err={self.err[-3000:]!r})"


def run_cli(*argv) -> CLIResult:
    """``safe-energy-gym ARGV`` in this process; stdout and stderr captured."""
    import safe_energy_gym.cli as sg_cli

    so, se = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(so), contextlib.redirect_stderr(se):
        rc = sg_cli.main([str(a) for a in argv])
    return CLIResult(rc, so.getvalue(), se.getvalue())


def error_lines(err: str) -> list[str]:
    """The non-empty lines of stderr (Ray and warnings aside, a CLI error is exactly one line)."""
    return [ln for ln in err.splitlines() if ln.strip()]
