"""MuJoCo tests: skipped when mujoco is missing, except in CI (CI=true), where a missing mujoco fails."""

import importlib.util
import os

collect_ignore_glob = []
if importlib.util.find_spec("mujoco") is None:
    if os.environ.get("CI") == "true":
        raise ImportError('CI=true but mujoco is not installed: pip install -e ".[train,plot,dev]" installs it '
                          "(the dev extra includes [mujoco]).")
    collect_ignore_glob = ["test_*.py"]
