"""models/ and cbf/ are pure math: they import neither gymnasium nor stable_baselines3 nor torch."""

from __future__ import annotations

import ast
import pathlib
import subprocess
import sys
import textwrap

import safe_energy_gym

PKG = pathlib.Path(safe_energy_gym.__file__).parent
FORBIDDEN = ("gymnasium", "gym", "stable_baselines3", "torch")
FORBIDDEN_RELATIVE = ("envs", "wrappers", "agents", "cli")


def _imports(path: pathlib.Path):
    tree = ast.parse(path.read_text(), filename=str(path))
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            for a in node.names:
                yield 0, a.name
        elif isinstance(node, ast.ImportFrom):
            yield node.level, node.module or ""


def test_no_module_under_models_or_cbf_imports_rl_or_gym_packages_ast():
    files = sorted((PKG / "models").glob("*.py")) + sorted((PKG / "cbf").glob("*.py"))
    assert len(files) >= 10
    offenders = []
    for f in files:
        for level, mod in _imports(f):
            top = mod.split(".")[0]
            if level == 0 and top in FORBIDDEN:
                offenders.append((f.name, mod))
            # a relative import that climbs to the package and enters a gym-side module
            if level >= 2 and top in FORBIDDEN_RELATIVE:
                offenders.append((f.name, "." * level + mod))
    assert not offenders, offenders


def test_importing_cbf_and_models_loads_no_rl_or_gym_package_subprocess():
    """Bypass the top-level __init__ (which registers the envs with gymnasium) with a bare package stub."""
    code = textwrap.dedent(
        f"""
        import sys, types
        pkg = types.ModuleType("safe_energy_gym")
        pkg.__path__ = [{str(PKG)!r}]
        sys.modules["safe_energy_gym"] = pkg
        import safe_energy_gym.cbf, safe_energy_gym.models
        from safe_energy_gym.cbf import PaperFilter, ModelBasedFilter, OSQPProjector
        from safe_energy_gym.cbf.spec import SafetySpec
        from safe_energy_gym.cbf.constraints import PositionLimits
        from safe_energy_gym.models import Pendulum
        f = PaperFilter(SafetySpec(Pendulum(), PositionLimits((-1.5,), (1.5,))), backend="osqp")
        f.filter_tick([0.1], [0.2], [1.0])
        bad = [m for m in sys.modules if m.split(".")[0] in {FORBIDDEN!r}]
        print("LOADED:" + ",".join(bad))
        """
    )
    out = subprocess.run([sys.executable, "-c", code], check=False, capture_output=True, text=True, timeout=60)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip().endswith("LOADED:"), out.stdout
