"""Bad input to `safe-energy-gym train`: one line naming the fix, exit code 2, nothing written."""

from __future__ import annotations

import pytest


@pytest.mark.parametrize(
    ("flag", "value", "names"),
    [
        ("--env", "CartPole-v1", ("safe_energy_gym/Pendulum-v0", "safe_energy_gym/ArmReach-v0", "pendulum", "arm")),
        ("--constraint", "torque", ("position", "velocity")),
        ("--backend", "cvxpy", ("closed-form", "osqp")),
        ("--safety", "magic", ("sampled", "model-based", "none")),
    ],
)
def test_unknown_choice_is_one_line_naming_the_valid_ones(cli, tmp_path, flag, value, names):
    out = tmp_path / "run"
    res = cli("train", flag, value, "--out", out, "--timesteps", 64, "--no-progress")
    assert res.rc == 2, res
    lines = res.err.strip().splitlines()
    assert len(lines) == 1, res.err
    assert flag in lines[0] and value in lines[0]
    for name in names:
        assert name in lines[0]
    assert not out.exists()


def test_out_that_is_an_existing_file_is_refused_and_kept(cli, tmp_path):
    path = tmp_path / "model.txt"
    path.write_text("precious")
    mtime = path.stat().st_mtime_ns
    for extra in ((), ("--resume",)):
        res = cli("train", "--out", path, "--timesteps", 64, "--no-progress", *extra)
        assert res.rc == 2, res
        assert len(res.err.strip().splitlines()) == 1, res.err
        assert "existing file" in res.err or "holds no" in res.err
    assert path.read_text() == "precious" and path.stat().st_mtime_ns == mtime
    assert sorted(p.name for p in tmp_path.iterdir()) == ["model.txt"]


@pytest.mark.parametrize(("name", "fix"), [("model.zip", "pass --resume"), ("notes.txt", "choose another --out")])
def test_non_empty_out_without_resume_is_refused_and_kept(cli, tmp_path, name, fix):
    out = tmp_path / "run"
    out.mkdir()
    (out / name).write_bytes(b"old content")
    mtime = (out / name).stat().st_mtime_ns
    res = cli("train", "--out", out, "--timesteps", 64, "--no-progress")
    assert res.rc == 2, res
    assert len(res.err.strip().splitlines()) == 1, res.err
    assert fix in res.err and "another --out" in res.err
    assert (out / name).read_bytes() == b"old content" and (out / name).stat().st_mtime_ns == mtime
    assert sorted(p.name for p in out.iterdir()) == [name]


def test_resume_of_a_folder_without_a_run_is_refused(cli, tmp_path):
    out = tmp_path / "run"
    out.mkdir()
    res = cli("train", "--out", out, "--resume", "--timesteps", 64, "--no-progress")
    assert res.rc == 2, res
    assert len(res.err.strip().splitlines()) == 1
    assert "model.zip" in res.err and "drop --resume" in res.err
    assert not any(out.iterdir())


def test_bad_mass_range_is_one_line_and_writes_nothing(cli, tmp_path):
    out = tmp_path / "run"
    res = cli("train", "--mass-range", 2, 1, "--out", out, "--timesteps", 64, "--no-progress")
    assert res.rc == 2, res
    assert len(res.err.strip().splitlines()) == 1
    assert "mass_range" in res.err and "swap" in res.err
    assert not out.exists()


def test_missing_stable_baselines3_names_the_extra(cli, tmp_path, monkeypatch):
    import sys

    monkeypatch.setitem(sys.modules, "stable_baselines3", None)  # makes `import stable_baselines3` fail
    out = tmp_path / "run"
    res = cli("train", "--out", out, "--timesteps", 64, "--no-progress")
    assert res.rc == 2, res
    assert 'pip install "safe-energy-gym[train]"' in res.err
    assert len(res.err.strip().splitlines()) == 1
    assert not out.exists()
