"""`swerve compare`: the table has every controller and column, bad lists are refused in one line."""

import json

import pytest

from swerve.cli import main
from swerve.scenarios.suite.compare import COMPARED, PLANTS


@pytest.mark.parametrize(
    "argv, fragment",
    [
        (["compare", "--controllers", "lpv,pid"], "unknown controller 'pid'"),
        (["compare", "--controllers", ""], "--controllers"),
        (["compare", "--controllers", "lpv,lpv"], "repeat"),
        (["compare", "--scenarios", "moon-landing"], "unknown scenario 'moon-landing'"),
        (["compare", "--engines", "carla"], "unknown engine 'carla'"),
        (["compare", "--iso-speeds", "200"], "--iso-speeds"),
        (["compare", "--roa-grid", "1"], "--roa-grid"),
        (["compare", "--seeds=-1"], "seeds are integers in [0, 2^31), got -1"),
    ],
)
def test_bad_lists_exit_2_with_one_line(argv, fragment, capsys):
    assert main(argv) == 2
    err = capsys.readouterr().err.strip()
    assert fragment in err and len(err.splitlines()) == 1


@pytest.mark.slow
def test_compare_writes_every_controller_and_column(tmp_path, capsys):
    out = tmp_path / "compare"
    argv = [
        "compare",
        "--roa-grid",
        "2",
        "--iso-speeds",
        "50",
        "--scenarios",
        "highway-obstacle",
        "--engines",
        "highway-env",
        "--out",
        str(out),
    ]
    assert main(argv) == 0
    result = json.loads((out / "compare.json").read_text())
    assert list(result["controllers"]) == list(COMPARED)
    for _name, r in result["controllers"].items():
        assert set(r["paper_case"]) == set(PLANTS)
        assert r["roa"]["grid_points"] == 4 and len(r["iso3888_2"]["passed"]) == 1
        assert [run["scenario"] for run in r["library"]["highway-env"]] == ["highway-obstacle"]
        assert r["design_time_s"] >= 0 and "python_call_median_us" in r["step_cost"]
    table = (out / "compare.md").read_text()
    for name in COMPARED:
        assert f"| {name} |" in table
    for column in (
        "max lateral error",
        "RoA converged",
        "ISO 3888-2 highest speed",
        "library, highway-env",
        "law call, p99",
    ):
        assert column in table
    assert {p.name for p in out.iterdir()} >= {"compare.md", "compare.json", "bars.png", "roa.png", "traces.png"}
