"""Docs that run: every ```python block of README.md, executed as written (each in a fresh interpreter, in an
empty folder), so that the examples cannot rot; and the Quickstart is three commands, each a code block."""

from __future__ import annotations

import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
README = (ROOT / "README.md").read_text()
BLOCK = re.compile(r"^```(\w*)\n(.*?)^```", re.S | re.M)


def _blocks(lang: str, text: str = README) -> list[tuple[int, str]]:
    """(line number, code) of each fenced block of ``lang``."""
    return [(text[: m.start()].count("\n") + 1, m.group(2)) for m in BLOCK.finditer(text) if m.group(1) == lang]


PYTHON_BLOCKS = _blocks("python")


def _section(title: str) -> str:
    start = README.index(f"## {title}\n")
    end = README.find("\n## ", start + 1)
    return README[start: end if end != -1 else len(README)]


def test_readme_has_python_examples():
    assert len(PYTHON_BLOCKS) >= 3


@pytest.mark.parametrize("line, code", PYTHON_BLOCKS, ids=[f"README.md:{n}" for n, _ in PYTHON_BLOCKS])
def test_readme_python_block_runs_as_written(line, code, tmp_path):
    if "mujoco" in code:
        try:
            import mujoco  # noqa: F401
        except ImportError:
            if os.environ.get("CI") == "true":
                raise
            pytest.skip("the [mujoco] extra is not installed")
    env = {**os.environ, "MPLBACKEND": "Agg", "SDL_VIDEODRIVER": "dummy", "OMP_NUM_THREADS": "1"}
    res = subprocess.run([sys.executable, "-c", code], cwd=tmp_path, env=env, capture_output=True, text=True,
                         timeout=300)
    assert res.returncode == 0, f"README.md:{line} failed:\n{res.stdout[-2000:]}\n{res.stderr[-4000:]}"


def test_quickstart_is_three_commands_install_main_job_tests_each_a_code_block():
    blocks = _blocks("bash", _section("Quickstart"))
    cmds = [code.strip() for _, code in blocks]
    assert len(cmds) == 3 and all("\n" not in c for c in cmds), cmds
    install, main_job, tests = cmds
    assert install.startswith("pip install torch==") and '-e ".[train,plot,dev]"' in install
    assert main_job == "safe-energy-gym demo --out runs/demo"
    assert tests == "pytest -q"
    ci = (ROOT / ".ci" / "run").read_text()
    assert f"INSTALL='{install}'" in ci and f"TEST='{tests}'" in ci
