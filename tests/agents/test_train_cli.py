"""`safe-energy-gym train` end to end: the files, TensorBoard safety tags, the violation counter, resume."""

from __future__ import annotations

import csv
import json

from agent_support import N_ENVS, RESUME_STEPS, SAFETY_TAGS, TRAIN_STEPS, train_argv


def _scalars(run_dir):
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    (tb_run,) = sorted((run_dir / "tb").iterdir())
    acc = EventAccumulator(str(tb_run))
    acc.Reload()
    return acc


def _monitor_episode_costs(run_dir) -> list[float]:
    costs = []
    for path in sorted((run_dir / "monitor").glob("*.monitor.csv")):
        with open(path) as fh:
            next(fh)  # the JSON header line
            costs += [float(row["episode_cost"]) for row in csv.DictReader(fh)]
    return costs


def test_train_writes_model_config_stats_summary_and_tensorboard(sampled_run):
    run_dir, res = sampled_run
    assert res.rc == 0, res
    for name in ("model.zip", "config.json", "vecnormalize.pkl", "train_summary.json"):
        assert (run_dir / name).is_file(), name
    assert list((run_dir / "tb").glob("*/events.out.tfevents.*")), "no TensorBoard event file"
    config = json.loads((run_dir / "config.json").read_text())
    assert config["env_id"] == "safe_energy_gym/Pendulum-v0"
    assert config["safety"] == "sampled" and config["n_envs"] == N_ENVS
    assert config["ppo"]["net_arch"] == [64, 64]
    assert not list(run_dir.glob(".*.tmp")), "a temporary file was left behind"


def test_tensorboard_has_the_safety_tags_next_to_the_usual_ones(sampled_run):
    run_dir, _ = sampled_run
    tags = set(_scalars(run_dir).Tags()["scalars"])
    for tag in (*SAFETY_TAGS, "rollout/ep_rew_mean", "train/value_loss"):
        assert tag in tags, (tag, sorted(tags))


def test_sampled_filtered_training_has_no_violation(sampled_run):
    run_dir, res = sampled_run
    summary = json.loads((run_dir / "train_summary.json").read_text())
    assert summary["timesteps_total"] >= TRAIN_STEPS
    assert summary["safety"]["steps"] == summary["timesteps_total"]
    assert summary["violations_total"] == 0, summary
    assert summary["safety"]["interventions"] > 0  # the filter did act
    assert "0 this run, 0 in total" in res.out
    acc = _scalars(run_dir)
    assert max(e.value for e in acc.Scalars("safety/violations")) == 0
    assert min(e.value for e in acc.Scalars("safety/h_min")) > 0


def test_unfiltered_training_counts_every_violation(cli, tmp_path):
    out = tmp_path / "none"
    res = cli(*train_argv(out, "none"))
    assert res.rc == 0, res
    summary = json.loads((out / "train_summary.json").read_text())
    total = summary["violations_total"]
    assert total > 0, summary
    assert f"{total} this run, {total} in total" in res.out
    # every violating step of every finished episode is in the Monitor CSVs; the unfinished tail of each
    # env's last episode (fewer than 200 steps per env) may add more
    costs = _monitor_episode_costs(out)
    assert costs and sum(costs) <= total <= sum(costs) + N_ENVS * 200
    acc = _scalars(out)
    assert acc.Scalars("safety/violations")[-1].value == total
    assert max(e.value for e in acc.Scalars("safety/cost_rate")) > 0


def test_resume_continues_step_count_and_appends(cli, sampled_run, tmp_path):
    import shutil

    run_dir = tmp_path / "resumed"
    shutil.copytree(sampled_run[0], run_dir)
    before = json.loads((run_dir / "train_summary.json").read_text())
    events_before = sorted((run_dir / "tb").glob("*/events.out.tfevents.*"))
    steps_before = max(e.step for e in _scalars(run_dir).Scalars("safety/violations"))
    # "energy", the old name of "sampled", is the same filter: the resume is accepted
    res = cli("train", "--out", run_dir, "--resume", "--safety", "energy", "--timesteps", RESUME_STEPS)
    assert res.rc == 0, res
    after = json.loads((run_dir / "train_summary.json").read_text())
    assert after["timesteps_total"] >= before["timesteps_total"] + RESUME_STEPS
    assert after["timesteps_this_run"] == after["timesteps_total"] - before["timesteps_total"]
    assert after["runs"] == 2
    assert after["safety"]["steps"] == after["timesteps_total"]
    assert after["violations_total"] == before["violations_total"] + after["violations_this_run"]
    # same TensorBoard run folder, a new event file, steps continuing past the first run's
    events_after = sorted((run_dir / "tb").glob("*/events.out.tfevents.*"))
    assert len(list((run_dir / "tb").iterdir())) == 1
    assert len(events_after) == len(events_before) + 1
    assert max(e.step for e in _scalars(run_dir).Scalars("safety/violations")) > steps_before


def test_resume_with_another_filter_is_refused(cli, sampled_run):
    run_dir = sampled_run[0]
    mtimes = {p: p.stat().st_mtime_ns for p in run_dir.iterdir()}
    res = cli("train", "--out", run_dir, "--resume", "--safety", "none", "--timesteps", 512)
    assert res.rc == 2
    assert len(res.err.strip().splitlines()) == 1, res.err
    assert "--safety" in res.err and "another --out" in res.err
    assert {p: p.stat().st_mtime_ns for p in run_dir.iterdir()} == mtimes
