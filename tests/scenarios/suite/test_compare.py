"""`swerve compare`: the table has every controller and column, bad lists are refused in one line."""

import json

import pytest

from swerve.cli import main
from swerve.scenarios.suite.compare import PLANTS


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


#: The compared controllers of the test: every kind of law (a static gain with checks of its own, a time-varying
#: gain, a law with memory) at a fraction of the MPC's cost (its 4.5 ms solves; tests/control/controllers/test_mpc.py)
TESTED = ("lpv", "lqr", "stanley")


@pytest.mark.slow
def test_compare_writes_every_controller_and_column(tmp_path, capsys):
    out = tmp_path / "compare"
    argv = [
        "compare",
        "--controllers",
        ",".join(TESTED),
        "--roa-grid",
        "2",
        "--iso-speeds",
        "50",
        "--scenarios",
        "highway-obstacle",
        "--engines",
        "highway-env",
        "--tune-budget",
        "2",
        "--tune-grid",
        "2",
        "--workers",  # one process: no pool to start for each region of attraction, gate and tuning candidate
        "1",
        "--out",
        str(out),
    ]
    assert main(argv) == 0
    result = json.loads((out / "compare.json").read_text())
    assert list(result["controllers"]) == list(TESTED)
    assert result["options"]["tune_budget"] == 2 and "same gate" in result["rule"]
    for name, r in result["controllers"].items():
        assert set(r["paper_case"]) == set(PLANTS)
        assert r["roa"]["grid_points"] == 4 and len(r["iso3888_2"]["passed"]) == 1
        assert [run["scenario"] for run in r["library"]["highway-env"]] == ["highway-obstacle"]
        assert r["design_time_s"] >= 0 and "python_call_median_us" in r["step_cost"]
        # one gate for all: the same checks' names and thresholds for every controller
        assert isinstance(r["gate"]["passed"], bool) and r["gate"]["passed"] == (not r["gate"]["failed"]), name
        assert r["gate"]["thresholds"] == result["controllers"]["lqr"]["gate"]["thresholds"]
        iso = r["iso3888_2"]
        # the highest passed speed is always gated; a failed one never
        assert (iso["verified"][0] is None) == (not iso["passed"][0])
        assert iso["highest_verified_kmh"] in (None, iso["highest_passed_kmh"])
        # the same budget for each: candidate 0 is the shipped controller, never beaten by a worse one
        tuning = r["tuning"]
        assert tuning["rule"]["budget"] == 2 and tuning["shipped"]["candidate"] == 0, name
        shipped, best = tuning["shipped"]["score"], tuning["best"]["score"]
        assert shipped is None or best["converged"] >= shipped["converged"], name
        if "tuned" in r:
            assert r["tuned"]["options"] == {k: v for k, v in tuning["best"]["parameters"].items() if v is not None}
            assert "library" not in r["tuned"] or not r["tuned"]["library"]
    table = (out / "compare.md").read_text()
    for name in TESTED:
        assert f"| {name} |" in table
    for column in (
        "max lateral error",
        "RoA converged",
        "gate, paper case",
        "ISO 3888-2 highest speed, ungated",
        "ISO 3888-2 highest speed, verified",
        "library, highway-env",
        "converged, shipped -> tuned",
        "law call, p99",
        result["rule"],
    ):
        assert column in table
    assert {p.name for p in out.iterdir()} >= {"compare.md", "compare.json", "bars.png", "roa.png", "traces.png"}


def test_tuned_file_takes_the_best_parameters_and_refuses_what_is_not_a_tuning(tmp_path):
    import argparse

    from swerve.cli.compare_commands import tuned_file

    path = tmp_path / "tune.json"
    best = {"candidate": 3, "score": {"converged": 25}, "parameters": {"cross_track_scale": 1.5, "yaw": None}}
    shipped = {"candidate": 0, "score": {"converged": 28}, "parameters": {"strip_right": -1.0}}
    path.write_text(json.dumps({"controllers": {"stanley": {"best": best}, "lpv": {"best": shipped}}}))
    # a None is the controller's own rule (left to its constructor); a shipped best is given, with nothing tuned
    assert tuned_file(str(path)) == (("stanley", (("cross_track_scale", 1.5),)), ("lpv", ()))
    for text in (
        "[]",
        '{"controllers": {"lqr": {"best": {"candidate": 1, "score": {}, "parameters": {"a": [1]}}}}}',
        "{",
    ):
        path.write_text(text)
        with pytest.raises(argparse.ArgumentTypeError):
            tuned_file(str(path))
