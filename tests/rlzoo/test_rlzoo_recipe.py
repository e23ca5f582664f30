"""The README's rl-zoo3 recipe (``rlzoo/ppo.yml``), run as written with a tiny budget: train and enjoy a
filtered id, and the episode cost lands in rl-zoo3's monitor logs."""

from __future__ import annotations

import csv
import os
import subprocess
import sys
from pathlib import Path

import pytest
import yaml

ROOT = Path(__file__).resolve().parents[2]
CONF = ROOT / "rlzoo" / "ppo.yml"
ENV_ID = "safe_energy_gym/SafePendulum-v0"

try:
    import rl_zoo3  # noqa: F401
except ImportError:  # the dev extra installs it: only a local run without it may skip
    if os.environ.get("CI") == "true":
        raise
    pytest.skip("rl_zoo3 is not installed (pip install -e '.[dev]')", allow_module_level=True)


def _zoo(tmp_path: Path, *argv: str) -> subprocess.CompletedProcess:
    env = {**os.environ, "MPLBACKEND": "Agg", "OMP_NUM_THREADS": "1"}
    return subprocess.run([sys.executable, "-m", *argv], cwd=tmp_path, env=env, capture_output=True, text=True,
                          timeout=300)


def test_recipe_has_both_filtered_ids_and_logs_the_episode_cost_keys():
    from safe_energy_gym.episode_cost import EPISODE_INFO_KEYS

    conf = yaml.safe_load(CONF.read_text())
    assert set(conf) == {"safe_energy_gym/SafePendulum-v0", "safe_energy_gym/SafeArmReach-v0"}
    for hp in conf.values():
        assert eval(hp["monitor_kwargs"]) == {"info_keywords": EPISODE_INFO_KEYS}


def test_rl_zoo3_trains_and_enjoys_a_filtered_id_and_its_monitor_csv_has_the_episode_cost(tmp_path):
    common = ["--algo", "ppo", "--env", ENV_ID, "--gym-packages", "safe_energy_gym", "-f", "logs", "--seed", "0"]
    train = _zoo(tmp_path, "rl_zoo3.train", *common, "--conf-file", str(CONF), "-n", "256", "--eval-freq", "-1",
                 "-params", "n_envs:2", "n_steps:128", "batch_size:64", "n_epochs:1",
                 "--env-kwargs", "max_episode_steps:50")  # short episodes: a few end within the budget
    assert train.returncode == 0, train.stderr[-3000:]
    (run,) = (tmp_path / "logs" / "ppo").iterdir()
    monitors = sorted(run.glob("*.monitor.csv"))
    assert len(monitors) == 2
    header = monitors[0].read_text().splitlines()[1]
    assert header.split(",") == ["r", "l", "t", "episode_cost", "episode_violation_ticks", "episode_interventions"]
    rows = list(csv.DictReader(monitors[0].read_text().splitlines()[1:]))
    assert rows and all(float(r["episode_cost"]) == 0.0 for r in rows)  # trained with the filter built in
    enjoy = _zoo(tmp_path, "rl_zoo3.enjoy", *common, "--no-render", "-n", "120")
    assert enjoy.returncode == 0, enjoy.stderr[-3000:]
    assert "Episode Reward" in enjoy.stdout
