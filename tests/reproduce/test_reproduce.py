"""``safe-energy-gym reproduce`` (safe_energy_gym/reproduce/): quick mode end to end, through the CLI."""

from __future__ import annotations

import json
import struct
from pathlib import Path

import pytest

pytest.importorskip("matplotlib")
pytest.importorskip("scipy")

from safe_energy_gym import cli
from safe_energy_gym.reproduce.plots import DPI, figure_size
from safe_energy_gym.reproduce.run import TABLE_COLUMNS, TABLE_FILES

REQUIRED_COLUMNS = {"min_h", "peak_torque_Nm", "final_tracking_error_m", "violation"}
#: (rows, columns) of each PNG's grid in quick mode (all three rates are kept)
EXPECTED_GRIDS = {
    "fig2_pendulum_paper_law.png": (4, 4),
    "fig2_pendulum_paper_rows.png": (4, 4),
    "fig2_pendulum_sampled.png": (3, 4),
    "fig3_arm_position_continuous.png": (2, 3),
    "fig3_arm_position_sampled.png": (6, 3),
    "fig4_arm_velocity_continuous.png": (2, 3),
    "fig4_arm_velocity_sampled.png": (6, 3),
}


@pytest.fixture(scope="module")
def quick_out(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("reproduce")
    rc = cli.main(["reproduce", "--quick", "--out", str(out)])
    assert rc == 0
    return out


def _table(out: Path, fig: str) -> dict:
    return json.loads((out / f"{TABLE_FILES[fig]}.json").read_text())


def _png_size(path: Path) -> tuple[int, int]:
    data = path.read_bytes()
    assert data[:8] == b"\x89PNG\r\n\x1a\n", f"{path.name} is not a PNG"
    assert data[12:16] == b"IHDR"
    return struct.unpack(">II", data[16:24])


def test_quick_reproduce_reports_no_violation_under_continuous_feedback_for_paper_formulation(quick_out):
    rows = _table(quick_out, "fig2")["rows"]
    cont = [r for r in rows if r["feedback"] == "continuous" and r["controller"] in ("paper-law", "paper-rows")]
    assert {(r["constraint"], r["controller"]) for r in cont} == {
        (c, k) for c in ("position", "velocity") for k in ("paper-law", "paper-rows")}
    for r in cont:
        assert r["violation"] is False, r
        assert r["min_h"] > 0.0, r
        assert r["status"] == "ok" and r["simulated_s"] == pytest.approx(r["duration_s"]), r
    # the position law must actually have acted (the pendulum reaches the limit region in the quick run)
    law = next(r for r in cont if r["constraint"] == "position" and r["controller"] == "paper-law")
    assert law["peak_torque_Nm"] > 1.0
    for fig in ("fig3", "fig4"):
        mfqp = [r for r in _table(quick_out, fig)["rows"]
                if r["feedback"] == "continuous" and r["controller"] == "paper-mfqp"]
        assert mfqp and all(r["violation"] is False and r["min_h"] > 0.0 for r in mfqp), mfqp


def test_quick_reproduce_shows_clf_only_leaving_the_box(quick_out):
    # Fig. 3's point: without the CBF rows the tracking controller leaves the box (targets lie outside)
    rows = [r for r in _table(quick_out, "fig3")["rows"] if r["controller"] == "clf-only"]
    assert rows and all(r["violation"] for r in rows)


def test_figures_are_nonempty_pngs_of_the_expected_size(quick_out):
    summary = json.loads((quick_out / "reproduce.json").read_text())
    assert set(summary["figures"]) == set(EXPECTED_GRIDS)
    for name, (n_rows, n_cols) in EXPECTED_GRIDS.items():
        path = quick_out / name
        assert path.stat().st_size > 10_000, name
        w_in, h_in = figure_size(n_rows, n_cols)
        assert _png_size(path) == (round(w_in * DPI), round(h_in * DPI)), name
        assert path.stat().st_size < 400_000, f"{name} is {path.stat().st_size} bytes; keep the PNGs small"


def test_table_json_has_the_required_columns_and_parameter_header(quick_out):
    for fig in ("fig2", "fig3", "fig4"):
        tab = _table(quick_out, fig)
        assert REQUIRED_COLUMNS <= set(tab["columns"]) == set(TABLE_COLUMNS)
        assert tab["rows"], fig
        for r in tab["rows"]:
            assert REQUIRED_COLUMNS <= set(r), r
            assert isinstance(r["violation"], bool)
            assert r["mass_kg"] == 1.0  # quick mode: one mass
        params = tab["parameters"]
        assert any(v["source"] == "chosen" for v in params.values()), "the chosen parameters must be stated"
        assert all(isinstance(v["value"], str) and v["value"] for v in params.values())
        md = (quick_out / f"{TABLE_FILES[fig]}.md").read_text()
        assert "| min h |" in md and "*chosen*" in md
    arm_errors = [r["final_tracking_error_m"] for r in _table(quick_out, "fig3")["rows"]
                  if r["final_tracking_error_m"] is not None]
    assert arm_errors and all(e >= 0.0 for e in arm_errors)
    report = (quick_out / "reproduce.md").read_text()
    assert "Where each formulation holds" in report and "constants against the masses" in report


def test_reproduce_rejects_an_unknown_figure_with_exit_code_2(tmp_path, capsys):
    rc = cli.main(["reproduce", "--quick", "--only", "fig9", "--out", str(tmp_path)])
    assert rc == 2
    err = capsys.readouterr().err
    assert "--only" in err and "fig2" in err and len(err.strip().splitlines()) == 1
