"""`bench safety --tick-hz` runs the grid at each actuator rate; `bench filter --n-envs` times the default
filter per model (p50/p99) and the batched default filter per env-tick."""

from __future__ import annotations

import json

import pytest

from safe_energy_gym.bench.filter import _default_filter_records
from safe_energy_gym.bench.safety import run as run_safety
from safe_energy_gym.cli import main
from safe_energy_gym.errors import InvalidParameterError

PEND = "safe_energy_gym/Pendulum-v0"


def test_safety_bench_runs_the_grid_at_each_rate_and_names_the_rate(tmp_path, capsys):
    out = tmp_path / "rates"
    argv = ["bench", "safety", "--quick", "--n-random", "0", "--steps", "10", "--envs", PEND,
            "--filters", "none,sampled/closed-form", "--tick-hz", "1000,50", "--out", str(out)]
    assert main(argv) == 0
    recs = {r["name"]: r for r in json.loads((out / "bench.json").read_text())}
    for hz in (1000, 50):
        for c in ("position", "velocity"):
            base = f"safety/Pendulum-v0/{c}"
            assert recs[f"{base}/sampled/closed-form/{hz}Hz/violating_episodes"]["value"] == 0
            assert recs[f"{base}/sampled/closed-form/{hz}Hz/uncertified_ticks"]["value"] == 0
            assert recs[f"{base}/none/{hz}Hz/violating_episodes"]["value"] > 0
            assert f"at {hz} Hz" in recs[f"{base}/none/{hz}Hz/violating_steps"]["context"]
    md = (out / "bench.md").read_text()
    assert "| tick (Hz) |" in md and "| Pendulum-v0 | position | sampled/closed-form | 50 |" in md


def test_safety_bench_rows_carry_the_env_default_rate_without_tick_hz():
    _, rows = run_safety(quick=True, n_random=0, steps=2, filters=["none"], env_ids=[PEND], constraints=["position"])
    assert [r["tick_hz"] for r in rows] == [1000]


@pytest.mark.parametrize("bad", [[30], [0], [True], ["50"]])
def test_safety_bench_rejects_rates_the_agent_step_cannot_hold(bad):
    with pytest.raises(InvalidParameterError, match="tick_hz"):
        run_safety(quick=True, n_random=0, steps=1, filters=["none"], env_ids=[PEND], tick_hz=bad)


def test_filter_bench_reports_p50_p99_per_model_and_the_batched_cost_per_env_tick():
    recs = {r["name"]: r for r in _default_filter_records(True, (1, 4))}
    for model in ("pendulum", "arm", "chain"):
        p50, p99 = recs[f"filter.default.{model}.p50"]["value"], recs[f"filter.default.{model}.p99"]["value"]
        assert 0.0 < p50 <= p99
    for N in (1, 4):
        for model in ("pendulum", "arm"):
            r = recs[f"filter.default.{model}.batch-N{N}.per-env-tick.p50"]
            assert r["unit"] == "us/env-tick" and r["value"] > 0.0
            assert r["value"] <= recs[f"filter.default.{model}.batch-N{N}.per-env-tick.p99"]["value"]
    assert "BatchSampledPendulumFilter" in recs["filter.default.pendulum.batch-N4.per-env-tick.p50"]["context"]
    assert recs["filter.default.pendulum.import_s"]["value"] > 0.0
    assert recs["filter.default.pendulum.first_call_s"]["value"] > 0.0


def test_filter_bench_rejects_bad_batch_sizes():
    from safe_energy_gym.bench.filter import run

    with pytest.raises(InvalidParameterError, match="n_envs"):
        run(quick=True, n_envs=[0])
