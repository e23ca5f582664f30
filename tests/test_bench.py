"""`safe-energy-gym bench` in quick mode writes valid bench.json / bench.md with the required records."""

from __future__ import annotations

import json

import pytest

from safe_energy_gym.cli import main

REQUIRED = {
    "filter": ["filter.sampled.pendulum.position.closed-form", "filter.sampled.arm.position.closed-form",
               "filter.sampled.pendulum.position.osqp", "filter.paper.pendulum.position.closed-form",
               "mfqp.arm.position.closed-form", "filter.paper.arm.position.batch-numpy"],
    "env": ["env/Pendulum-v0/position/steps_per_s_unfiltered", "env/Pendulum-v0/position/steps_per_s_filtered",
            "env/Pendulum-v0/position/filtered_step_time_ratio", "env/ArmReach-v0/velocity/realtime_factor_filtered"],
    "train": ["train/Pendulum-v0/steps_per_s_filtered", "train/Pendulum-v0/steps_per_s_unfiltered",
              "train/Pendulum-v0/steps_per_s_ratio"],
    "safety": ["safety/Pendulum-v0/position/sampled/closed-form/violating_episodes",
               "safety/ArmReach-v0/velocity/none/violating_steps",
               "safety/ArmReach-v0/position/paper/osqp/violating_episodes"],
}


def _records(out):
    data = json.loads((out / "bench.json").read_text())
    assert isinstance(data, list) and data
    for r in data:
        assert set(r) == {"name", "value", "unit", "context"}
        assert isinstance(r["value"], (int, float)) and r["value"] == r["value"]  # a number, not NaN
        assert "cores" in r["context"] and "Python" in r["context"]
    return {r["name"]: r for r in data}


@pytest.mark.parametrize("part", ["filter", "env", "train"])
def test_quick_bench_writes_json_with_required_records(tmp_path, part, capsys):
    if part == "train":
        pytest.importorskip("stable_baselines3")
    out = tmp_path / part
    assert main(["bench", part, "--quick", "--out", str(out)]) == 0
    recs = _records(out)
    missing = [n for n in REQUIRED[part] if n not in recs]
    assert not missing
    assert (out / "bench.md").read_text().startswith("# safe_energy_gym benchmarks")


def test_quick_safety_bench_counts_violations_per_cell(tmp_path, capsys):
    out = tmp_path / "safety"
    assert main(["bench", "safety", "--quick", "--n-random", "0", "--steps", "10", "--out", str(out)]) == 0
    recs = _records(out)
    assert not [n for n in REQUIRED["safety"] if n not in recs]
    assert recs["safety/Pendulum-v0/position/sampled/closed-form/violating_episodes"]["value"] == 0
    assert recs["safety/Pendulum-v0/position/none/violating_episodes"]["value"] > 0
    assert "| Pendulum-v0 | position | sampled/closed-form |" in (out / "bench.md").read_text()


def test_bench_rejects_a_file_as_out_and_unknown_filters(tmp_path, capsys):
    f = tmp_path / "file"
    f.write_text("keep")
    assert main(["bench", "env", "--quick", "--out", str(f)]) == 2
    assert f.read_text() == "keep"
    assert main(["bench", "safety", "--filters", "magic", "--out", str(tmp_path / "x")]) == 2
    assert "--filters" in capsys.readouterr().err
