"""The sweep config and the CLI's usage errors: no Ray needed (everything here fails or is checked before Ray
starts); a bad config is one line on stderr and exit code 2."""

from __future__ import annotations

import json

import pytest
from sweep_support import TINY_EVAL, TINY_TRAIN, error_lines, require, run_cli, write_config

require("yaml")

from safe_energy_gym.sweep import SweepConfigError, load_config, parse_config  # noqa: E402


def _data(**over):
    return {"grid": {"safety": ["sampled", "none"], "seed": [0, 1]}, "train": TINY_TRAIN, "evaluate": TINY_EVAL,
            **over}


def test_grid_expands_to_every_combination_with_stable_readable_ids():
    cfg = parse_config(_data())
    assert len(cfg.trials) == 4
    assert [t.params for t in cfg.trials] == [{"safety": s, "seed": k} for s in ("sampled", "none") for k in (0, 1)]
    assert cfg.trials[0].id.startswith("sampled-s0-")
    assert len({t.id for t in cfg.trials}) == 4
    assert [t.id for t in parse_config(_data()).trials] == [t.id for t in cfg.trials]  # same config, same ids


def test_trial_config_takes_grid_then_train_then_recipe_values():
    cfg = parse_config(_data(grid={"ppo.learning_rate": [1e-3, 3e-4], "mass_range": [[0.5, 2.0]]}))
    t0, t1 = cfg.trials
    assert t0.train["ppo"]["learning_rate"] == 1e-3 and t1.train["ppo"]["learning_rate"] == 3e-4
    assert t0.train["mass_range"] == [0.5, 2.0]
    assert t0.train["timesteps"] == 256 and t0.train["ppo"]["n_steps"] == 128
    assert t0.train["ppo"]["gamma"] == 0.95  # the pendulum recipe's, not the PPOParams default
    assert t0.train["env_id"] == "safe_energy_gym/Pendulum-v0"


def test_same_trial_in_an_extended_grid_keeps_its_id():
    small = parse_config(_data(grid={"safety": ["sampled"], "seed": [0]}))
    big = parse_config(_data(grid={"safety": ["sampled", "none"], "seed": [0, 1]}))
    assert small.trials[0].id in {t.id for t in big.trials}


def test_yaml_reads_exponent_floats(tmp_path):
    p = tmp_path / "c.yaml"
    p.write_text("grid:\n  ppo.learning_rate: [1e-3, 3.0e-4]\ntrain: {timesteps: 256}\n")
    assert [t.train["ppo"]["learning_rate"] for t in load_config(p).trials] == [1e-3, 3e-4]


@pytest.mark.parametrize("data, needle", [
    ({"grid": {"safety": ["sampled"]}, "trian": {}}, "unknown keys ['trian']"),
    ({"grid": {}}, "grid"),
    ({"grid": {"saftey": ["energy"]}}, "unknown key 'saftey'"),
    ({"grid": {"safety": ["energy", "bogus"]}}, "--safety"),
    ({"grid": {"ppo.lr": [1e-3]}}, "unknown PPO setting 'ppo.lr'"),
    ({"grid": {"mass_range": [0.1, 10.0]}}, "list of [min, max] pairs"),
    ({"grid": {"seed": [0]}, "train": {"seed": 1}}, "both in grid and train"),
    ({"grid": {"seed": [-1]}}, "seed"),
    ({"grid": {"seed": []}}, "empty list"),
    ({"grid": {"seed": [0, 0]}}, "same trial"),
    ({"grid": {"seed": [0]}, "evaluate": {"filters": ["nope"]}}, "evaluate.filters"),
    ({"grid": {"seed": [0]}, "evaluate": {"masses": [0]}}, "evaluate.masses"),
    ({"grid": {"seed": [0]}, "resources": {"cpus_per_trial": 0}}, "cpus_per_trial"),
    ({"grid": {"seed": [0]}, "max_concurrent": 0}, "max_concurrent"),
])
def test_bad_config_is_one_line_on_stderr_and_exit_2(tmp_path, data, needle):
    cfg = tmp_path / "bad.yaml"
    cfg.write_text(json.dumps(data))
    with pytest.raises(SweepConfigError):
        load_config(cfg)
    r = run_cli("sweep", cfg, "--out", tmp_path / "out")
    assert r.rc == 2, r
    lines = error_lines(r.err)
    assert len(lines) == 1, r
    assert lines[0].startswith("safe-energy-gym sweep: error: ") and needle in lines[0], r
    assert not (tmp_path / "out").exists()  # nothing written, Ray not started


def test_invalid_yaml_and_missing_file_are_one_line_exit_2(tmp_path):
    bad = tmp_path / "bad.yaml"
    bad.write_text("grid:\n  safety: [energy\n  seed: 0\n")
    for path, needle in ((bad, "invalid YAML at line"), (tmp_path / "missing.yaml", "no such file")):
        r = run_cli("sweep", path, "--out", tmp_path / "out")
        assert r.rc == 2 and len(error_lines(r.err)) == 1 and needle in r.err, r


def test_out_folder_errors_are_one_line_exit_2(tmp_path):
    cfg = write_config(tmp_path / "ok.yaml", {"seed": [0]})
    used = tmp_path / "used"
    used.mkdir()
    (used / "something").write_text("x")
    cases = [(("--out", used), "not empty"), (("--out", tmp_path / "new", "--resume"), "--resume"),
             (("--out", cfg), "existing file"), (("--out", tmp_path / "o", "--max-concurrent", "0"), "--max-concurrent")]
    for args, needle in cases:
        r = run_cli("sweep", cfg, *args)
        assert r.rc == 2 and len(error_lines(r.err)) == 1 and needle in r.err, r


def test_example_config_is_valid():
    from pathlib import Path

    examples = sorted((Path(__file__).parents[2] / "examples").glob("*.yaml"))
    assert examples
    for path in examples:
        assert load_config(path).trials


def test_old_filter_name_energy_is_the_same_trial_as_sampled():
    old = parse_config(_data(grid={"safety": ["energy"]}, evaluate={**TINY_EVAL, "filters": ["energy", "none"]}))
    new = parse_config(_data(grid={"safety": ["sampled"]}, evaluate={**TINY_EVAL, "filters": ["sampled", "none"]}))
    assert old.trials[0].id == new.trials[0].id and old.trials[0].evaluate["filters"] == ["sampled", "none"]


def test_second_sweep_in_the_same_folder_is_refused_while_one_runs(tmp_path):
    import subprocess
    import sys

    require("ray")
    cfg = write_config(tmp_path / "ok.yaml", {"seed": [0]})
    out = tmp_path / "out"
    out.mkdir()
    holder = subprocess.Popen(  # another process holds the folder's lock, as a running sweep does
        [sys.executable, "-c", "import fcntl, os, sys, time; fd = os.open(sys.argv[1], os.O_RDONLY); "
         "fcntl.flock(fd, fcntl.LOCK_EX); print('locked', flush=True); time.sleep(60)", str(out)],
        stdout=subprocess.PIPE, text=True)
    try:
        assert holder.stdout.readline().strip() == "locked"
        r = run_cli("sweep", cfg, "--out", out)
    finally:
        holder.kill()
        holder.communicate()
    assert r.rc == 2 and len(error_lines(r.err)) == 1 and "lock" in r.err, r
    assert not (out / "sweep_state.json").exists()
