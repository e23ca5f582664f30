"""Fixtures of the agent tests: the CLI runner and one tiny trained run shared by the module's tests.

Budgets are tiny (a few thousand env steps): these tests check the plumbing (files, counters, errors,
TensorBoard tags), not the learning.
"""

from __future__ import annotations

import pytest

pytest.importorskip("stable_baselines3")
pytest.importorskip("torch")

from agent_support import train_argv

import safe_energy_gym.cli as sg_cli


class CLIResult:
    def __init__(self, rc: int, out: str, err: str) -> None:
        self.rc, self.out, self.err = rc, out, err

    def __repr__(self) -> str:  # shown by pytest on failure
        return f"CLIResult(rc={self.rc}, out={self.out[-2000:]!r}, err={self.err[-2000:]!r})"


@pytest.fixture
def cli(capsys):
    """``cli(*argv) -> CLIResult`` through ``safe_energy_gym.cli.main``."""

    def run(*argv) -> CLIResult:
        capsys.readouterr()
        rc = sg_cli.main([str(a) for a in argv])
        cap = capsys.readouterr()
        return CLIResult(rc, cap.out, cap.err)

    return run


@pytest.fixture(scope="module")
def sampled_run(tmp_path_factory):
    """A pendulum run trained with the sampled (default) filter: (run dir, CLIResult of train)."""
    out = tmp_path_factory.mktemp("sampled") / "run"
    import contextlib
    import io

    so, se = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(so), contextlib.redirect_stderr(se):
        rc = sg_cli.main([str(a) for a in train_argv(out)])
    return out, CLIResult(rc, so.getvalue(), se.getvalue())
