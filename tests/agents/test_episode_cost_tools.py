"""Episode cost where SB3 looks: Monitor(info_keywords), make_vec_env(monitor_kwargs), SafetyEvalCallback;
one vocabulary for the formulation names; the agents' import layout; ``safe-energy-gym demo``."""

from __future__ import annotations

import ast
import csv
import json
import subprocess
import sys
import warnings
from pathlib import Path

import pytest

pytest.importorskip("stable_baselines3")

import gymnasium as gym

import safe_energy_gym  # noqa: F401
from safe_energy_gym.agents import TrainConfig, make_config
from safe_energy_gym.agents.config import SAFETY_NAMES
from safe_energy_gym.episode_cost import EPISODE_INFO_KEYS

AGENTS = Path(safe_energy_gym.__file__).parent / "agents"



def test_monitor_info_keywords_records_the_episode_cost(tmp_path):
    from stable_baselines3.common.monitor import Monitor

    env = Monitor(gym.make("safe_energy_gym/SafePendulum-v0", max_episode_steps=20), filename=str(tmp_path / "m"), info_keywords=EPISODE_INFO_KEYS)
    env.reset(seed=0)
    done = False
    while not done:
        *_, terminated, truncated, info = env.step(env.action_space.sample())
        done = terminated or truncated
    assert set(EPISODE_INFO_KEYS) <= set(info["episode"])
    env.close()
    rows = list(csv.DictReader(line for line in (tmp_path / "m.monitor.csv").read_text().splitlines()[1:]))
    assert len(rows) == 1 and set(EPISODE_INFO_KEYS) <= set(rows[0])


def test_make_vec_env_with_monitor_kwargs_fills_ep_info_buffer_and_eval_callback_logs_cost(tmp_path):
    from stable_baselines3 import PPO
    from stable_baselines3.common.env_util import make_vec_env
    from stable_baselines3.common.logger import configure

    from safe_energy_gym.agents import SafetyEvalCallback
    from safe_energy_gym.agents.eval_callback import EVAL_LOG_KEYS

    vec = make_vec_env("safe_energy_gym/SafePendulum-v0", n_envs=2, seed=0,
                       monitor_kwargs={"info_keywords": EPISODE_INFO_KEYS})
    eval_env = make_vec_env("safe_energy_gym/SafePendulum-v0", n_envs=1, seed=1)
    model = PPO("MlpPolicy", vec, n_steps=200, batch_size=100, n_epochs=1, seed=0, device="cpu")
    model.set_logger(configure(str(tmp_path / "log"), ["csv", "tensorboard"]))
    cb = SafetyEvalCallback(eval_env, eval_freq=100, n_eval_episodes=2, verbose=0)  # per vec step: 200 env steps
    model.learn(400, callback=cb)
    assert model.ep_info_buffer and all(set(EPISODE_INFO_KEYS) <= set(ep) for ep in model.ep_info_buffer)
    assert len(cb.evaluations_cost) == 2 and all(len(e) == 2 for e in cb.evaluations_cost)
    with open(tmp_path / "log" / "progress.csv") as fh:
        rows = list(csv.DictReader(fh))
    logged = [r for r in rows if r.get(EVAL_LOG_KEYS[0])]
    assert len(logged) == 2 and all(set(EVAL_LOG_KEYS) <= set(r) for r in logged)
    assert all(float(r["eval/mean_episode_cost"]) == 0.0 for r in logged)  # the filter keeps the limit
    assert list((tmp_path / "log").glob("events.out.tfevents.*"))
    vec.close()
    eval_env.close()


def test_eval_callback_counts_cost_itself_on_an_env_without_the_tally():
    from stable_baselines3 import PPO
    from stable_baselines3.common.monitor import Monitor
    from stable_baselines3.common.vec_env import DummyVecEnv

    from safe_energy_gym.agents import SafetyEvalCallback

    eval_env = DummyVecEnv([lambda: Monitor(gym.make("safe_energy_gym/Pendulum-v0", max_episode_steps=50))])
    model = PPO("MlpPolicy", DummyVecEnv([lambda: gym.make("safe_energy_gym/Pendulum-v0")]), n_steps=64,
                batch_size=64, n_epochs=1, seed=0, device="cpu")
    cb = SafetyEvalCallback(eval_env, eval_freq=64, n_eval_episodes=1)
    model.learn(64, callback=cb)
    ((cost, ticks, interventions),) = cb.evaluations_cost[0]
    assert interventions == 0 and cost >= 0 and ticks >= cost


def test_one_vocabulary_sampled_with_energy_as_a_silent_alias():
    assert SAFETY_NAMES == ("sampled", "paper", "model-based", "none")
    assert TrainConfig().safety == "sampled"
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert make_config("pendulum", safety="energy").formulation == "sampled"
        old = make_config("pendulum").to_dict() | {"safety": "energy"}  # a config.json written before the rename
        assert TrainConfig.from_dict(old, complete=True).formulation == "sampled"
    from safe_energy_gym.agents.envs import make_env

    env = make_env("safe_energy_gym/Pendulum-v0", "position", "energy")
    env.reset(seed=0)
    assert env.step(env.action_space.sample())[4]["safety"]["formulation"] == "sampled"
    env.close()


def _imports(path: Path) -> set[str]:
    """Modules imported by ``path`` (relative ones as ``.name``), also inside functions."""
    out = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.ImportFrom):
            out.add("." * node.level + (node.module or ""))
    return out


def test_agents_config_and_recipes_do_not_import_each_other_in_a_circle():
    assert ".config" not in _imports(AGENTS / "recipes.py")
    assert not {".config", ".recipes"} & _imports(AGENTS / "params.py")
    for first in ("recipes", "config", "params"):
        subprocess.run([sys.executable, "-c", f"import safe_energy_gym.agents.{first}"], check=True)


def test_demo_trains_then_evaluates_in_one_command(cli, tmp_path):
    out = tmp_path / "demo"
    res = cli("demo", "--out", out, "--timesteps", 256, "--n-envs", 1, "--masses", 1, "--episodes", 1,
              "--no-progress", "--no-plots")
    assert res.rc == 0, res.err
    assert "constraint violations during training" in res.out
    table = [line for line in res.out.splitlines() if line.startswith("| ")]
    assert [line.split("|")[1].strip() for line in table[1:]] == ["sampled", "model-based", "none"]
    data = json.loads((out / "eval.json").read_text())
    assert data["filters"] == ["sampled", "model-based", "none"] and data["config"]["safety"] == "sampled"
    assert (out / "model.zip").exists()
    again = cli("demo", "--out", out, "--timesteps", 256)
    assert again.rc == 2 and "demo" in again.err and len(again.err.strip().splitlines()) == 1
