"""`safe-energy-gym evaluate DIR`: the table, eval.json / eval.md, plots; a folder without a model."""

from __future__ import annotations

import json


def test_evaluate_prints_the_table_and_writes_json_md_and_plots(cli, sampled_run, tmp_path):
    run_dir, _ = sampled_run
    out = tmp_path / "eval"
    res = cli("evaluate", run_dir, "--masses", 0.3, 3, "--episodes", 1, "--filters", "sampled", "none",
              "--out", out)
    assert res.rc == 0, res
    header = next(line for line in res.out.splitlines() if line.startswith("| filter"))
    for col in ("mass (kg)", "mean return", "episodes with violation", "violation steps",
                "intervention rate", "min h"):
        assert col in header
    assert sum(line.startswith("| sampled") for line in res.out.splitlines()) == 2
    assert sum(line.startswith("| none") for line in res.out.splitlines()) == 2
    data = json.loads((out / "eval.json").read_text())
    assert data["masses"] == [0.3, 3.0] and data["filters"] == ["sampled", "none"]
    assert len(data["rows"]) == 4
    sampled = [r for r in data["rows"] if r["filter"] == "sampled"]
    assert all(r["violation_steps"] == 0 and r["h_min"] > 0 for r in sampled), sampled
    assert all(r["intervention_rate"] == 0 for r in data["rows"] if r["filter"] == "none")
    assert (out / "eval.md").read_text().count("| sampled") == 2
    pngs = sorted(p.name for p in out.glob("*.png"))
    assert pngs == ["eval_h.png", "eval_per_mass.png", "eval_torque.png"]
    assert all((out / p).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" for p in pngs)


def test_evaluate_a_folder_without_a_model_is_an_error(cli, tmp_path):
    empty = tmp_path / "empty"
    empty.mkdir()
    (empty / "notes.txt").write_text("not a run")
    mtime = (empty / "notes.txt").stat().st_mtime_ns
    for target in (empty, tmp_path / "missing"):
        res = cli("evaluate", target)
        assert res.rc == 2, res
        assert len(res.err.strip().splitlines()) == 1, res.err
        assert "model.zip" in res.err or "does not exist" in res.err
        assert "safe-energy-gym train" in res.err
    assert sorted(p.name for p in empty.iterdir()) == ["notes.txt"]
    assert (empty / "notes.txt").stat().st_mtime_ns == mtime
    assert not (tmp_path / "missing").exists()


def test_evaluate_rejects_an_unknown_filter(cli, sampled_run):
    res = cli("evaluate", sampled_run[0], "--filters", "magic")
    assert res.rc == 2
    assert len(res.err.strip().splitlines()) == 1
    assert "sampled" in res.err and "model-based" in res.err


def test_video_is_a_gif_or_a_clear_message(cli, sampled_run, tmp_path):
    import importlib.util

    out = tmp_path / "video"
    common = ("evaluate", sampled_run[0], "--masses", 1, "--episodes", 1, "--filters", "sampled", "--no-plots",
              "--out", out, "--video")
    res = cli(*common)
    assert res.rc == 0, res
    assert (out / "video_sampled_1kg.gif").read_bytes()[:6] in (b"GIF89a", b"GIF87a")
    res = cli(*common, "--video-format", "mp4")
    assert res.rc == 0, res
    if importlib.util.find_spec("imageio_ffmpeg") is None:
        assert "video skipped" in res.err and "pip install imageio-ffmpeg" in res.err
        assert not (out / "video_sampled_1kg.mp4").exists()
    else:
        assert (out / "video_sampled_1kg.mp4").stat().st_size > 0
