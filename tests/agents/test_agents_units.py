"""Units of the agents package: configs, the safety tally, atomic writes, lazy imports."""

from __future__ import annotations

import dataclasses
import json
import math
import os
import subprocess
import sys

import pytest

from safe_energy_gym.agents import RECIPES, TrainConfig, make_config
from safe_energy_gym.agents.callbacks import SafetyTally
from safe_energy_gym.agents.storage import write_bytes_atomic
from safe_energy_gym.errors import SafeEnergyGymError


def test_config_is_frozen_and_round_trips_through_json():
    cfg = make_config("arm", constraint="velocity", safety="model-based", seed=3, mass_range=(0.5, 2.0))
    assert cfg.env_id == "safe_energy_gym/ArmReach-v0"
    assert cfg.ppo == RECIPES["safe_energy_gym/ArmReach-v0"].ppo
    with pytest.raises(dataclasses.FrozenInstanceError):
        cfg.seed = 4  # type: ignore[misc]
    back = TrainConfig.from_dict(json.loads(json.dumps(cfg.to_dict())))
    assert back == cfg


def test_config_rejects_unknown_keys_and_bad_values():
    with pytest.raises(SafeEnergyGymError, match="unknown keys"):
        TrainConfig.from_dict({"env_id": "pendulum", "learning_rat": 1.0})
    with pytest.raises(SafeEnergyGymError, match="--n-envs"):
        make_config("pendulum", n_envs=0)
    with pytest.raises(SafeEnergyGymError, match="mass_range"):
        make_config("pendulum", mass_range=(2.0, 1.0))


def test_tally_counts_violating_steps_interventions_and_h_min():
    tally = SafetyTally(previous={"violations": 5, "steps": 100, "h_min": 0.5})
    safe = {"cost": 0.0, "h_min": 0.2, "violation_ticks": 0,
            "safety": {"intervened": True, "fallbacks": 1, "uncertified_ticks": 0, "certified": True}}
    bad = {"cost": 1.0, "h_min": -0.3, "violation_ticks": 7,
           "safety": {"intervened": False, "fallbacks": 0, "uncertified_ticks": 2, "certified": False}}
    tally.update([safe, bad], dones=[False, True])
    tally.update([bad, {"cost": 0.0, "h_min": 1.0}], dones=[False, False])
    m = tally.end_rollout()
    assert m["safety/violations"] == 5 + 2 and m["safety/violations_rollout"] == 2
    assert m["safety/cost_rate"] == pytest.approx(2 / 4)
    assert m["safety/intervention_rate"] == pytest.approx(1 / 4)
    assert m["safety/h_min"] == pytest.approx(-0.3)
    assert m["safety/fallbacks"] == 1 and m["safety/uncertified"] == 4
    tally.update([safe], dones=[True])
    m2 = tally.end_rollout()
    assert m2["safety/violations_rollout"] == 0 and m2["safety/h_min"] == pytest.approx(0.2)
    s = tally.summary()
    assert s["violations"] == 7 and s["steps"] == 105 and s["episodes"] == 2
    assert s["violation_ticks"] == 14 and s["h_min"] == pytest.approx(-0.3)
    assert s["this_run"]["violations"] == 2 and s["this_run"]["steps"] == 5
    assert math.isnan(SafetyTally().end_rollout()["safety/h_min"])


def test_a_failed_write_keeps_the_old_file_and_no_temporary(tmp_path, monkeypatch):
    path = tmp_path / "model.zip"
    path.write_bytes(b"old")

    def crash(fd):
        raise OSError("disk full")

    monkeypatch.setattr(os, "fsync", crash)
    with pytest.raises(OSError, match="disk full"):
        write_bytes_atomic(path, b"new, half written")
    assert path.read_bytes() == b"old"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["model.zip"]
    monkeypatch.undo()
    write_bytes_atomic(path, b"new")
    assert path.read_bytes() == b"new"


def test_package_and_cli_parser_do_not_import_sb3_or_torch():
    code = (
        "import sys, safe_energy_gym, safe_energy_gym.agents, safe_energy_gym.cli as c\n"
        "import safe_energy_gym.agents.cli, safe_energy_gym.agents.evaluate_cli, safe_energy_gym.agents.evaluate\n"
        "import safe_energy_gym.agents.callbacks, safe_energy_gym.agents.plots, safe_energy_gym.bench.train\n"
        "c.build_parser()\n"
        "bad = [m for m in ('stable_baselines3', 'torch', 'matplotlib', 'tensorboard') if m in sys.modules]\n"
        "print(bad)\n"
    )
    res = subprocess.run([sys.executable, "-c", code], check=False, capture_output=True, text=True, timeout=120)
    assert res.returncode == 0, res.stderr
    assert res.stdout.strip() == "[]", res.stdout
