"""Typed, inspectable public API: every public function and method of the public modules has type hints,
and a type checker (mypy) is clean on them. (``py.typed`` ships, so users' checkers read these hints.)"""

from __future__ import annotations

import ast
import os
import subprocess
import sys
import tempfile
from pathlib import Path

import pytest

PKG = Path(__file__).resolve().parents[2] / "safe_energy_gym"
#: the public modules: the package's entry points, the wrappers and ids, the CLI, the agents, reproduce
PUBLIC = ["__init__.py", "wrappers.py", "episode_cost.py", "safe_envs.py", "cli.py", "envs/registration.py",
          "agents", "reproduce/__init__.py"]


def _files() -> list[Path]:
    out: list[Path] = []
    for p in PUBLIC:
        path = PKG / p
        out += sorted(path.glob("*.py")) if path.is_dir() else [path]
    return out


def _public_defs(tree: ast.Module):
    """(qualified name, node) of public functions and of public methods of public classes (not nested)."""
    for node in tree.body:
        if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)) and not node.name.startswith("_"):
            yield node.name, node
        elif isinstance(node, ast.ClassDef) and not node.name.startswith("_"):
            for sub in node.body:
                if isinstance(sub, (ast.FunctionDef, ast.AsyncFunctionDef)) and (
                        not sub.name.startswith("_") or sub.name == "__init__"):
                    yield f"{node.name}.{sub.name}", sub


def _missing(fn: ast.FunctionDef | ast.AsyncFunctionDef) -> list[str]:
    a = fn.args
    params = a.posonlyargs + a.args + a.kwonlyargs + [x for x in (a.vararg, a.kwarg) if x is not None]
    miss = [p.arg for p in params if p.annotation is None and p.arg not in ("self", "cls")]
    if fn.returns is None:
        miss.append("return")
    return miss


def test_every_public_function_and_method_has_type_hints():
    gaps = []
    for f in _files():
        for name, fn in _public_defs(ast.parse(f.read_text())):
            miss = _missing(fn)
            if miss:
                gaps.append(f"{f.relative_to(PKG.parent)}:{fn.lineno} {name}: {', '.join(miss)}")
    assert not gaps, "public functions without type hints:\n" + "\n".join(gaps)


def test_mypy_is_clean_on_the_public_modules(tmp_path):
    try:
        import mypy  # noqa: F401
    except ImportError:
        if os.environ.get("CI") == "true":
            raise
        pytest.skip("mypy is not installed (pip install -e '.[dev]')")
    # the cache lives outside the work tree (kept between runs: a second run takes a few seconds)
    cache = Path(os.environ.get("MYPY_CACHE_DIR", Path(tempfile.gettempdir()) / "safe_energy_gym-mypy-cache"))
    cmd = [sys.executable, "-m", "mypy", "--follow-imports=silent", "--ignore-missing-imports",
           "--python-version", "3.10", "--cache-dir", str(cache), "--no-color-output",
           *[str(f) for f in _files()]]
    res = subprocess.run(cmd, cwd=PKG.parent, capture_output=True, text=True, timeout=600)
    assert res.returncode == 0, res.stdout[-6000:] + res.stderr[-2000:]
