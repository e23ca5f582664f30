"""``safe-energy-gym bench safety --envs ...`` takes the MuJoCo ids (issue 12 item 6)."""

from __future__ import annotations

import json

from safe_energy_gym.cli import main


def test_bench_safety_runs_mujoco_ids_filtered_and_unfiltered_into_the_one_table(tmp_path, capsys):
    out = tmp_path / "b"
    rc = main(["bench", "safety", "--envs", "safe_energy_gym/MujocoArmReach-v0", "--steps", "8", "--n-random", "0",
               "--out", str(out)])
    assert rc == 0
    md = (out / "bench.md").read_text()
    rows = [ln for ln in md.splitlines() if ln.startswith("| MujocoArmReach-v0")]
    assert len(rows) == 2 and "| none |" in rows[0] and "every physics step" in rows[1]
    recs = {r["name"]: r["value"] for r in json.loads((out / "bench.json").read_text())}
    assert recs["mujoco/MujocoArmReach-v0/filtered/violating_episodes"] == 0
    assert recs["mujoco/MujocoArmReach-v0/filtered/ticks"] == recs["mujoco/MujocoArmReach-v0/unfiltered/ticks"] > 0


def test_bench_envs_mujoco_expands_to_the_mujoco_ids_and_unknown_ids_are_rejected(capsys):
    from safe_energy_gym.bench.episodes import MUJOCO_ENV_IDS

    assert main(["bench", "safety", "--envs", "nope/Nothing-v0"]) == 2
    err = capsys.readouterr().err
    assert "--envs" in err and "mujoco" in err
    assert "safe_energy_gym/MujocoReacher-v5" in MUJOCO_ENV_IDS
