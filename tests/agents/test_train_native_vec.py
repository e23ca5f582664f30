"""`safe-energy-gym train --n-envs N` on a Gymnasium vector env (``--vec native``, the default for N > 1 where
the id has a ``vector_entry_point``): the same run folder, safety metrics and resume as the DummyVecEnv path.

The plumbing is tested through a stand-in ``vector_entry_point`` (a NEXT_STEP ``SyncVectorEnv`` of the
scalar ``Safe...`` envs, put into the registry for the test only), so it runs whether or not the native
vector envs exist yet; the tests of the native envs themselves skip only while ``gym.make_vec`` raises.
"""

from __future__ import annotations

import csv
import dataclasses
import json

import gymnasium as gym
import pytest
from agent_support import SAFETY_TAGS

import safe_energy_gym
from safe_energy_gym.safe_envs import safe_id

SAFE_PENDULUM = safe_id("safe_energy_gym/Pendulum-v0")
STEPS = 512  # one PPO rollout of the pendulum recipe: 256 steps x 4 envs = 1024 env steps


def _sync_stand_in(num_envs: int, max_episode_steps: int | None = None, **kwargs):
    """A vector entry point: SyncVectorEnv (Gymnasium's default NEXT_STEP autoreset) of the scalar Safe envs."""
    kwargs.pop("base_id", None)  # (the Safe id's registered kwarg; gym.make adds it again)
    return gym.vector.SyncVectorEnv(
        [lambda: gym.make(SAFE_PENDULUM, max_episode_steps=max_episode_steps, **kwargs) for _ in range(num_envs)])


@pytest.fixture
def stand_in_vector_entry_point(monkeypatch):
    safe_energy_gym.register_envs()
    monkeypatch.setitem(gym.registry, SAFE_PENDULUM,
                        dataclasses.replace(gym.spec(SAFE_PENDULUM), vector_entry_point=_sync_stand_in))


@pytest.fixture
def no_vector_entry_point(monkeypatch):
    safe_energy_gym.register_envs()
    monkeypatch.setitem(gym.registry, SAFE_PENDULUM,
                        dataclasses.replace(gym.spec(SAFE_PENDULUM), vector_entry_point=None))


def _argv(out, *extra):
    return ["train", "--env", "pendulum", "--safety", "sampled", "--timesteps", STEPS, "--n-envs", 4,
            "--seed", 0, "--out", out, "--no-progress", *extra]


def _monitor_rows(run_dir, env_id: str = "safe_energy_gym/Pendulum-v0") -> dict[str, list[dict]]:
    rows = {}
    for path in sorted((run_dir / "monitor").glob("*.monitor.csv")):
        with open(path) as fh:
            header = json.loads(next(fh).lstrip("#"))
            assert header["env_id"] == env_id
            rows[path.name] = list(csv.DictReader(fh))
    return rows


def _tags(run_dir) -> set[str]:
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    (tb_run,) = sorted((run_dir / "tb").iterdir())
    acc = EventAccumulator(str(tb_run))
    acc.Reload()
    return set(acc.Tags()["scalars"])


def test_train_n_envs_4_on_a_vector_env_writes_the_same_run_folder_and_resumes_on_dummy(
        cli, tmp_path, stand_in_vector_entry_point):
    out = tmp_path / "run"
    res = cli(*_argv(out, "--vec", "native"))
    assert res.rc == 0, res
    assert "native vector env" in res.err
    for name in ("model.zip", "config.json", "vecnormalize.pkl", "train_summary.json"):
        assert (out / name).is_file(), name
    config = json.loads((out / "config.json").read_text())
    assert config["n_envs"] == 4 and config["safety"] == "sampled" and "vec" not in config
    summary = json.loads((out / "train_summary.json").read_text())
    assert summary["vec_env"] == "native" and summary["timesteps_total"] == 1024
    assert summary["safety"]["steps"] == 1024 and summary["safety"]["episodes"] == 4
    assert summary["violations_total"] == 0 and summary["safety"]["interventions"] > 0
    assert summary["mean_return_last100"] is not None and summary["mean_episode_cost_last100"] == 0.0
    rows = _monitor_rows(out)
    assert sorted(rows) == [f"{i}.monitor.csv" for i in range(4)]
    assert all(len(r) == 1 and r[0]["l"] == "200" and r[0]["episode_cost"] == "0.0" for r in rows.values())
    tags = _tags(out)
    for tag in (*SAFETY_TAGS, "safety/ep_cost_mean", "rollout/ep_rew_mean", "rollout/success_rate"):
        assert tag in tags, (tag, sorted(tags))

    res = cli("train", "--out", out, "--resume", "--timesteps", STEPS, "--no-progress", "--vec", "dummy")
    assert res.rc == 0, res
    summary = json.loads((out / "train_summary.json").read_text())
    assert summary["vec_env"] == "dummy" and summary["timesteps_total"] == 2048 and summary["runs"] == 2
    assert all(len(r) == 2 for r in _monitor_rows(out).values())  # appended, one more episode per env


def test_auto_picks_native_only_for_several_envs_with_a_vector_entry_point(stand_in_vector_entry_point):
    from safe_energy_gym.agents.config import make_config
    from safe_energy_gym.agents.train import resolve_vec

    assert resolve_vec(make_config("pendulum", n_envs=4)) == "native"
    assert resolve_vec(make_config("pendulum", n_envs=1)) == "dummy"
    assert resolve_vec(make_config("pendulum", n_envs=1), "native") == "native"
    assert resolve_vec(make_config("pendulum", n_envs=4), "dummy") == "dummy"


def test_auto_falls_back_to_dummy_vec_env_for_an_id_without_a_vector_entry_point(no_vector_entry_point):
    from safe_energy_gym.agents.config import make_config
    from safe_energy_gym.agents.train import resolve_vec

    assert resolve_vec(make_config("pendulum", n_envs=8)) == "dummy"


def test_vec_native_for_an_id_without_one_is_a_one_line_error_before_anything_is_written(
        cli, tmp_path, no_vector_entry_point):
    out = tmp_path / "run"
    res = cli(*_argv(out, "--vec", "native"))
    assert res.rc == 2, res
    assert "--vec dummy" in res.err and len(res.err.strip().splitlines()) == 1
    assert not out.exists()
    res = cli(*_argv(out, "--vec", "fast"))
    assert res.rc == 2 and "expected one of auto, native, dummy" in res.err, res


@pytest.mark.parametrize("safety", ["sampled", "none"])
def test_train_n_envs_4_uses_the_native_vector_env_by_default(cli, tmp_path, safety):
    """The real native vector env (skipped only while gym.make_vec(..., "vector_entry_point") raises)."""
    _native_available_or_skip(SAFE_PENDULUM if safety != "none" else "safe_energy_gym/Pendulum-v0")
    out = tmp_path / safety
    res = cli(*[a if a != "sampled" else safety for a in _argv(out)])
    assert res.rc == 0, res
    summary = json.loads((out / "train_summary.json").read_text())
    assert summary["vec_env"] == "native" and summary["safety"]["episodes"] == 4
    rows = _monitor_rows(out)
    assert len(rows) == 4 and all(len(r) == 1 for r in rows.values())
    if safety == "sampled":
        assert summary["violations_total"] == 0 and summary["safety"]["interventions"] > 0
    else:
        assert summary["violations_total"] > 0
        assert 0 < sum(float(r[0]["episode_cost"]) for r in rows.values()) <= summary["violations_total"]


def test_bench_train_n_envs_times_native_and_dummy_and_the_filtered_runs_never_violate(capsys):
    from safe_energy_gym.agents.vec_env import has_vector_entry_point
    from safe_energy_gym.bench.train import run

    safe_energy_gym.register_envs()
    recs = {r["name"]: r["value"] for r in run(quick=True, n_envs=[2], envs=["Pendulum-v0"])}
    assert not [name for name in recs if "ArmReach" in name]
    for env in ("Pendulum-v0",):  # (the arm's native filtered training: the equality test below)
        base = f"train/{env}/n2"
        assert recs[f"{base}/dummy/steps_per_s_filtered"] > 0 and recs[f"{base}/dummy/steps_per_s_unfiltered"] > 0
        assert recs[f"{base}/dummy_filtered_over_dummy_unfiltered"] > 0
        assert recs[f"{base}/dummy/violations_filtered"] == 0 and recs[f"{base}/dummy/violations_unfiltered"] > 0
        assert recs[f"{base}/native/violations_unfiltered"] > 0  # the unfiltered native env does violate
        if has_vector_entry_point(safe_id(f"safe_energy_gym/{env}")):
            assert recs[f"{base}/native/violations_filtered"] == 0
            assert recs[f"{base}/native_filtered_over_dummy_unfiltered"] > 0
            assert recs[f"{base}/native_filtered_over_dummy_unfiltered_p50"] > 0


def _native_available_or_skip(env_id: str) -> None:
    """The bundled ids all have a native vector env: a missing one is a failure, never a skip."""
    from safe_energy_gym.agents.vec_env import has_vector_entry_point, make_vector_env

    safe_energy_gym.register_envs()
    assert has_vector_entry_point(env_id), f"{env_id} has no vector_entry_point"
    make_vector_env(env_id, 2).close()


@pytest.mark.parametrize(("env", "safety"), [("arm", "sampled"), ("pendulum", "none"), ("pendulum", "sampled")])
def test_seeded_training_on_the_native_vector_env_equals_the_dummy_vec_env_run(cli, tmp_path, env, safety):
    """Same seed, same config: the native vector env (batched physics and filter) and DummyVecEnv of scalar envs
    train the same policy weights, with the same summary (safety counts, h_min, returns) and Monitor episodes."""
    import zipfile

    env_id = f"safe_energy_gym/{'Pendulum' if env == 'pendulum' else 'ArmReach'}-v0"
    _native_available_or_skip(env_id if safety == "none" else safe_id(env_id))
    runs = {}
    for vec in ("native", "dummy"):
        out = tmp_path / vec
        res = cli("train", "--env", env, "--safety", safety, "--timesteps", 64, "--n-envs", 2, "--seed", 3,
                  "--out", out, "--no-progress", "--vec", vec)
        assert res.rc == 0, res
        summary = json.loads((out / "train_summary.json").read_text())
        assert summary["vec_env"] == vec
        for key in ("vec_env", "wall_s_this_run", "steps_per_s_this_run"):
            summary.pop(key)
        monitor = {name: [{k: v for k, v in row.items() if k != "t"} for row in rows]
                   for name, rows in _monitor_rows(out, env_id).items()}
        runs[vec] = (zipfile.ZipFile(out / "model.zip").read("policy.pth"), summary, monitor)
    assert runs["native"][1] == runs["dummy"][1]
    assert runs["native"][2] == runs["dummy"][2]
    assert runs["native"][0] == runs["dummy"][0], "the policy weights differ"
