"""The `swerve` command line: outputs, exports, bad input (exit 2, one line, no traceback)."""

import json
import subprocess
import sys

import numpy as np
import pytest

from swerve.cli import main


@pytest.mark.parametrize(
    "argv, fragment",
    [
        (["synth", "--speed-kmh", "fast"], "--speed-kmh"),
        (["synth", "--speed-kmh", "400"], "--speed-kmh"),
        (["synth", "--offset-m", "12.5"], "--offset-m"),
        (["synth", "--side", "up"], "--side"),
        (["roa", "--grid", "0"], "--grid"),
        (["synth", "--json", "/no/such/folder/report.json"], "does not exist"),
        (["fly"], "invalid choice"),
        (["roa", "--plant-mu", "0"], "--plant-mu"),
        (["roa", "--plant-mu", "2.5"], "--plant-mu"),
        (["maneuver", "--plant-mu", "nan"], "--plant-mu"),
        (["roa", "--plant-mass-scale", "-1"], "--plant-mass-scale"),
        (["maneuver", "--plant-mass-scale", "inf"], "--plant-mass-scale"),
        (["roa", "--delay-ms", "600"], "--delay-ms"),
        (["roa", "--delay-ms", "-5"], "--delay-ms"),
        (["maneuver", "--delay-ms", "nan"], "--delay-ms"),
        (["maneuver", "--delay-ms", "0.5", "--out", "{tmp}"], "whole number of control periods"),
        (["maneuver", "--controller", "pid"], "--controller"),
        (["roa", "--control-hz", "120"], "--control-hz"),
    ],
)
def test_bad_input_exits_2_with_one_line(argv, fragment, capsys, tmp_path):
    assert main([arg.replace("{tmp}", str(tmp_path)) for arg in argv]) == 2
    err = capsys.readouterr().err.strip()
    assert fragment in err
    assert len(err.splitlines()) == 1


def test_bad_input_in_a_real_process_shows_no_traceback():
    done = subprocess.run(
        [sys.executable, "-m", "swerve.cli", "synth", "--offset-m", "-3"], capture_output=True, text=True
    )
    assert done.returncode == 2
    assert "Traceback" not in done.stderr and len(done.stderr.strip().splitlines()) == 1


def test_synth_exports_what_is_needed_to_check_the_claims(tmp_path, capsys):
    export, report = tmp_path / "design.npz", tmp_path / "report.json"
    assert main(["synth", "--export", str(export), "--json", str(report)]) == 0
    with np.load(export, allow_pickle=False) as data:
        assert data["K"].shape == (3, 8)
        assert data["A_vertices"].shape[0] == 256
        assert data["A_traj"].shape[1:] == (8, 8) and data["B_traj"].shape[1:] == (8, 3)
        worst = np.linalg.eigvals(data["A_traj"] + data["B_traj"] @ data["K"]).real.max()
        torques = data["K"][1:]
    stored = json.loads(report.read_text())
    assert worst == pytest.approx(stored["verification"]["cars"][0]["linear"]["frozen_worst_real"], rel=1e-9)
    # The net-torque design has no front-against-rear component: the torque rows are proportional.
    assert np.linalg.matrix_rank(torques, tol=1e-9 * np.abs(torques).max()) == 1
    assert stored["verification"]["passed"]
    out = capsys.readouterr().out
    assert "inside the strip" in out and "verification PASSED" in out


@pytest.mark.slow
def test_synth_of_the_paper_as_printed_reports_its_infeasibility(capsys):
    assert main(["synth", "--design", "paper-as-printed"]) == 3
    assert "infeasible" in capsys.readouterr().err


def test_roa_writes_csv_png_and_json(tmp_path):
    summary = tmp_path / "roa.json"
    assert main(["roa", "--grid", "3", "--range", "1", "--out", str(tmp_path), "--json", str(summary)]) == 0
    rows = np.genfromtxt(tmp_path / "roa.csv", delimiter=",", names=True)
    assert rows.size == 9 and set(rows.dtype.names) >= {"dv0_mps", "du0_mps", "converged"}
    assert (tmp_path / "roa.png").stat().st_size > 1000
    data = json.loads(summary.read_text())
    assert data["converged_fraction"] == pytest.approx(rows["converged"].mean())
    assert "largest_converged_square_mps" in data


def test_maneuver_writes_a_summary(tmp_path):
    assert main(["maneuver", "--out", str(tmp_path)]) == 0
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert summary["status"] == "ran"
    assert summary["max_lateral_error_after_2s_m"] < 0.05
    for path in summary["outputs"]:
        assert (tmp_path / path.split("/")[-1]).exists()


@pytest.mark.parametrize("controller", ["lqr", "stanley"])
def test_maneuver_and_roa_take_any_controller(controller, tmp_path):
    assert main(["maneuver", "--controller", controller, "--control-hz", "125", "--out", str(tmp_path / "m")]) == 0
    summary = json.loads((tmp_path / "m" / "summary.json").read_text())
    assert (
        summary["controller"] == controller
        and summary["control_hz"] == 125
        and summary["law"]["controller"] == controller
    )
    assert summary["status"] == "ran" and summary["max_lateral_error_after_2s_m"] < 0.05  # the paper case, settled
    argv = [
        "roa",
        "--controller",
        controller,
        "--control-hz",
        "125",
        "--grid",
        "2",
        "--range",
        "0.3",
        "--workers",
        "1",
        "--out",
        str(tmp_path / "r"),
        "--json",
        str(tmp_path / "roa.json"),
    ]
    assert main(argv) == 0
    roa = json.loads((tmp_path / "roa.json").read_text())
    assert roa["controller"] == controller and roa["grid_points"] == 4 and roa["converged_fraction"] == 1.0


@pytest.mark.parametrize(
    "command",
    [
        "run",
        "list",
        "maneuver",
        "synth",
        "roa",
        "figures",
        "compare",
        "tune",
        "precompute",
        "library",
        "sweep",
        "report",
        "test",
    ],
)
def test_every_command_has_help(command, capsys):
    with pytest.raises(SystemExit) as done:
        main([command, "--help"])
    assert done.value.code == 0
    assert "usage: swerve" in capsys.readouterr().out
