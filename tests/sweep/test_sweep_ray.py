"""Sweeps through a real local Ray instance (started here, once for the module, 2 CPUs, no dashboard).

Tiny budgets (256 PPO steps, one evaluation episode at one mass): these check the plumbing: one run folder
per trial in the format of `train` + `evaluate`, the records and result files, a failing trial reported
while the others finish, and `--resume` after an interrupted sweep (its process killed while a trial
trains) without redoing the finished trial.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time

import pytest
from sweep_support import TINY_TRAIN, require, run_cli, write_config

ray = require("ray")
require("yaml")
pytest.importorskip("stable_baselines3")

pytestmark = pytest.mark.timeout(120)


@pytest.fixture(scope="module")
def ray_instance():
    """One local Ray instance for the module; the sweeps in this process use it (they do not start their own),
    a sweep in a subprocess joins it with --address."""
    os.environ.setdefault("RAY_worker_niceness", "0")  # as the sweep command's own instance (see runner.start_ray)
    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False)
    try:
        yield ray.get_runtime_context().gcs_address
    finally:
        ray.shutdown()


def _trial_dirs(out):
    return sorted(p for p in (out / "trials").iterdir() if p.is_dir())


def test_tiny_sweep_runs_two_trials_on_ray_and_writes_run_folders_and_results(tmp_path, ray_instance):
    cfg = write_config(tmp_path / "tiny.yaml", {"safety": ["sampled", "none"]})
    out = tmp_path / "out"
    r = run_cli("sweep", cfg, "--out", out, "--max-concurrent", "2")
    assert r.rc == 0, r
    data = json.loads((out / "sweep.json").read_text())
    assert data["counts"] == {"ok": 2, "error": 0, "pending": 0}
    assert data["ray"]["mode"] == "existing" and data["max_concurrent"] == 2
    rows = {row["params"]["safety"]: row for row in data["trials"]}
    assert set(rows) == {"sampled", "none"}
    for safety, row in rows.items():
        run = out / "trials" / row["id"] / "run"
        for name in ("model.zip", "config.json", "vecnormalize.pkl", "train_summary.json", "eval.json", "eval.md"):
            assert (run / name).is_file(), (safety, name)
        assert json.loads((run / "config.json").read_text())["safety"] == safety
        assert row["timesteps"] == 256 and row["final_return"] is not None and row["wall_s"] > 0
        assert set(row["eval"]) == {"sampled", "none"} and len(row["eval_rows"]) == 2
        summary = json.loads((run / "train_summary.json").read_text())
        assert row["violating_training_steps"] == summary["violations_total"]
        assert not list(run.glob(".*.tmp"))  # atomic writes leave no temporaries
    assert rows["sampled"]["violating_training_steps"] == 0  # the filter keeps the limit during training
    assert rows["sampled"]["eval"]["sampled"]["violation_steps"] == 0
    md = (out / "sweep.md").read_text()
    assert "## Aggregated over seeds" in md and "## Trials" in md and rows["none"]["id"] in md
    for png in ("sweep_return_vs_violations.png", "sweep_violations_per_mass.png"):
        assert (out / png).stat().st_size > 1000
    assert "2 of 2 trials finished" in r.out


def test_failing_trial_is_reported_and_the_others_finish(tmp_path, ray_instance):
    import torch

    if torch.cuda.is_available():
        pytest.skip("the failing trial asks for CUDA on a machine without it")
    cfg = write_config(tmp_path / "fail.yaml", {"device": ["cpu", "cuda"], "seed": [0, 1]})
    out = tmp_path / "out"
    r = run_cli("sweep", cfg, "--out", out)
    assert r.rc == 1, r
    data = json.loads((out / "sweep.json").read_text())
    assert data["counts"] == {"ok": 2, "error": 2, "pending": 0}
    for row in data["trials"]:
        if row["params"]["device"] == "cpu":
            assert row["status"] == "ok" and (out / "trials" / row["id"] / "run" / "eval.json").is_file()
        else:
            assert row["status"] == "error" and "CUDA" in row["error"], row
            rec = json.loads((out / "trials" / row["id"] / "trial.json").read_text())
            assert "Traceback" in rec["traceback"]
            assert f"failed: {row['id']}: " in r.err
    assert "## Failed trials" in (out / "sweep.md").read_text()


def test_resume_after_interrupted_sweep_does_not_redo_finished_trials(tmp_path, ray_instance):
    # trial 1 is short, trial 2 long enough to be interrupted while it trains; one at a time
    cfg = write_config(tmp_path / "resume.yaml", {"timesteps": [256, 6144]},
                       train={k: v for k, v in TINY_TRAIN.items() if k != "timesteps"})
    out = tmp_path / "out"
    env = {**os.environ, "PYTHONUNBUFFERED": "1"}
    proc = subprocess.Popen([sys.executable, "-m", "safe_energy_gym.cli", "sweep", str(cfg), "--out", str(out),
                             "--address", ray_instance, "--max-concurrent", "1", "--no-plots"],
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, env=env)
    try:
        deadline = time.monotonic() + 90
        first = second = None
        while time.monotonic() < deadline and proc.poll() is None:
            dirs = _trial_dirs(out) if (out / "trials").is_dir() else []
            done = [d for d in dirs if (d / "trial.json").is_file()]
            started = [d for d in dirs if not (d / "trial.json").is_file() and (d / "run").exists()]
            if done and started:
                first, second = done[0], started[0]
                break
            time.sleep(0.05)
        assert first is not None, "the sweep never got to its second trial"
        proc.kill()  # the sweep's process dies (SIGKILL) while the second trial trains
        log, _ = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.communicate()
    assert proc.returncode == -signal.SIGKILL, log
    deadline = time.monotonic() + 30  # Ray ends the dead driver's trial actor: wait until its CPU is free
    while ray.available_resources().get("CPU", 0) < 2 and time.monotonic() < deadline:
        time.sleep(0.1)
    assert not (second / "trial.json").exists(), log
    assert not (out / "sweep.json").exists()
    record_before = (first / "trial.json").read_bytes()
    model_mtime = (first / "run" / "model.zip").stat().st_mtime_ns

    r = run_cli("sweep", cfg, "--out", out, "--resume", "--no-plots")
    assert r.rc == 0, r
    assert "1 of 2 trials already finished (not redone), 1 to run" in r.err
    assert (first / "trial.json").read_bytes() == record_before
    assert (first / "run" / "model.zip").stat().st_mtime_ns == model_mtime
    assert (second / "run.prev-1").is_dir()  # the interrupted attempt, set aside
    data = json.loads((out / "sweep.json").read_text())
    assert data["counts"] == {"ok": 2, "error": 0, "pending": 0} and data["skipped"] == 1
    assert json.loads((second / "run" / "train_summary.json").read_text())["timesteps_total"] == 6144
    assert [row["skipped"] for row in data["trials"]] == [True, False]
