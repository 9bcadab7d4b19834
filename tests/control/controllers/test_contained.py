"""A controller from outside swerve in episodes: the example plug-in passes, broken user code ends as a failed outcome.

The example package (examples/swerve-pure-pursuit) is 'installed' without pip
(its src/ and a generated dist-info on sys.path, as tests/control/controllers/test_plugins.py
does); the broken controllers are examples/broken_controllers.py, selected by
module:Class path. Episodes run without video except where the video is the
point.
"""

from __future__ import annotations

import hashlib
import json
import os
import re
import subprocess
import sys
import tomllib
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import pytest

from swerve.scenarios.episode.runner import run_episode
from swerve.scenarios.world.loader import load_scenario

ROOT = next(p for p in Path(__file__).resolve().parents if (p / "pyproject.toml").is_file())
EXAMPLES = ROOT / "examples"
PACKAGE = EXAMPLES / "swerve-pure-pursuit"
SRC = PACKAGE / "src"
PROJECT = tomllib.loads((PACKAGE / "pyproject.toml").read_text())["project"]
BROKEN = EXAMPLES / "broken_controllers.py"


@pytest.fixture(scope="module")
def installed(example_plugin):
    """The example package and the broken controllers on the path (conftest `example_plugin`); the folders added."""
    return example_plugin


def _episode(controller, backend="highway-env", out_dir=None, video=False):
    spec = load_scenario("highway-obstacle", [f'controller.kind="{controller}"'])
    return spec, run_episode(spec, backend, out_dir=out_dir, video=video)


@pytest.mark.each_engine("backend")
def test_the_example_plug_in_avoids_the_default_scenario(installed, backend):
    spec, result = _episode("pure-pursuit", backend)
    s = result.summary
    assert s["passed"], s["verdict"]
    assert s["triggered"] and s["side"] == "left" and s["controller_error"] is None
    assert s["min_clearance_obstacle_m"] > 0.5 and s["final_lane"] == 2
    # one command call per control tick of the avoidance plan: counted from the record, at 1 / control_hz apart
    avoid = result.record["plan"] == "avoid"
    timing = s["controller_timing"]
    assert timing["calls"] == int(np.sum(avoid)) > 0
    t = result.record["t"][avoid]
    assert np.allclose(np.diff(t), 1.0 / spec.rates.control_hz)
    # the plan ends at its hand-over to the following law (the steering's end, when that law brakes behind a car in
    # the target lane) or, not handed over, after its settling: the controller drove the whole of it, no more
    lasted = s["plans"][2]["t_s"] - s["plans"][1]["t_s"]
    handed = lasted == pytest.approx(s["period_s"], abs=1e-6)
    assert handed or lasted == pytest.approx(s["period_s"] + spec.avoidance.settle_s, abs=1e-6)
    assert timing["calls"] == round(lasted * spec.rates.control_hz)
    assert s["plans"][2]["kind"] == "cruise" and s["plans"][2]["controller"] == "lpv"  # the nominal cruise gain
    assert timing["budget_us"] == pytest.approx(1e6 / spec.rates.control_hz)
    assert 0 < timing["median_us"] <= timing["p99_us"] <= timing["max_us"] and timing["over_budget"] >= 0
    identity = s["controller_identity"]
    source = SRC / "swerve_pure_pursuit" / "__init__.py"
    assert identity == {
        "name": "pure-pursuit",
        "selected": "entry point",
        "path": "swerve_pure_pursuit:PurePursuitController",
        "distribution": {"name": PROJECT["name"], "version": PROJECT["version"]},
        "source_file": identity["source_file"],
        "source_sha256": hashlib.sha256(source.read_bytes()).hexdigest(),
        "package_sha256": identity["package_sha256"],
    }
    # the whole package's source (test_swerve_test: any file of it counts), a hex SHA-256
    assert re.fullmatch(r"[0-9a-f]{64}", identity["package_sha256"])
    assert Path(identity["source_file"]).resolve() == source.resolve()
    assert [plan["kind"] for plan in s["plans"]][:2] == ["cruise", "avoid"]
    assert s["plans"][1]["controller"] == "pure-pursuit" and s["plans"][1]["lookahead_s"] == pytest.approx(
        1.02, abs=0.01
    )


def test_a_static_gain_runs_compiled_and_has_no_timing():
    _, result = _episode("lpv")
    assert result.summary["passed"] and result.summary["controller_timing"] is None
    assert result.summary["controller_error"] is None
    assert result.summary["controller_identity"]["selected"] == "built-in"


def test_the_example_by_its_module_class_path(installed):
    _, result = _episode("swerve_pure_pursuit:PurePursuitController")
    identity = result.summary["controller_identity"]
    assert result.summary["passed"] and identity["selected"] == "path" and identity["distribution"] is None


def _check_fault(summary, record, events, phase, t_s, message, line):
    fault = summary["controller_error"]
    assert set(fault) >= {"controller", "phase", "t_s", "message", "traceback"}
    assert (fault["phase"], fault["message"]) == (phase, message)
    assert fault["t_s"] == pytest.approx(t_s, abs=1e-9)
    if line is None:  # a wrong result: no traceback, the law's command is named instead
        assert fault["traceback"] is None and fault["where"].startswith(str(BROKEN))
    else:
        assert fault["traceback"].startswith("Traceback (most recent call last):")
        assert f'File "{BROKEN}", line {line}' in fault["traceback"]
        assert "contained.py" not in fault["traceback"] and "tracking.py" not in fault["traceback"]
    assert summary["passed"] is False  # the verdict treats a controller fault as a failure
    assert [e for e in events if e["event"] == "controller error"][0]["t_s"] == fault["t_s"]
    assert events[-1]["event"] == "controller error"
    assert record["t"].size >= 1 and record["t"][-1] < fault["t_s"] + 1e-9


def _line_of(text):
    return next(number for number, line in enumerate(BROKEN.read_text().splitlines(), 1) if text in line)


def test_a_law_that_raises_on_its_third_command_ends_the_episode_and_keeps_what_ran(installed):
    spec, result = _episode("broken_controllers:RaiseOnThirdCommand")
    s, record = result.summary, result.record
    tick = 1.0 / spec.rates.control_hz
    trigger = s["trigger_time_s"]
    _check_fault(
        s,
        record,
        result.events,
        "command",
        trigger + 2 * tick,
        "RuntimeError: deliberate failure on the third command (t = 0.017 s)",
        _line_of("raise RuntimeError"),
    )
    # the two commands that worked ran and are in the record; every tick before the trigger too
    assert int(np.sum(record["plan"] == "avoid")) == 2 and s["controller_timing"]["calls"] == 3
    assert record["t"].size == round(trigger / tick) + 2 and s["duration_s"] == pytest.approx(trigger + 2 * tick)


def test_a_law_that_returns_nan_ends_the_episode_at_that_tick(installed):
    _, result = _episode("broken_controllers:ReturnNan")
    s = result.summary
    _check_fault(
        s,
        result.record,
        result.events,
        "command",
        s["trigger_time_s"],
        "returned array [nan, 0., 0.]; expected 3 finite numbers [delta_f rad, tau_f N m, tau_r N m]",
        None,
    )
    assert int(np.sum(result.record["plan"] == "avoid")) == 0 and np.all(np.isfinite(result.record["commands"]))


def test_a_design_that_raises_ends_the_episode_before_it_starts(installed):
    _, result = _episode("broken_controllers:RaiseInDesign")
    s = result.summary
    _check_fault(
        s,
        result.record,
        result.events,
        "design",
        0.0,
        "ZeroDivisionError: float division by zero",
        _line_of("speed / 0.0"),
    )
    assert result.record["t"].tolist() == [0.0] and not s["triggered"] and s["controller_timing"] is None


def test_swerve_run_with_a_broken_controller_exits_0_writes_everything_and_prints_no_traceback(installed, tmp_path):
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([*installed, os.environ.get("PYTHONPATH", "")])}
    out = tmp_path / "run"
    done = subprocess.run(
        [
            sys.executable,
            "-m",
            "swerve",
            "run",
            "--controller",
            "broken_controllers:RaiseOnThirdCommand",
            "--out",
            str(out),
        ],
        env=env,
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert done.returncode == 0, done.stderr
    assert "Traceback" not in done.stderr and "Traceback" not in done.stdout
    assert "FAILED: " in done.stdout.splitlines()[0] and "controller FAILED in command" in done.stdout
    assert {p.name for p in out.iterdir()} >= {"summary.json", "episode.npz", "episode.mp4", "summary.png"}
    summary = json.loads((out / "summary.json").read_text())
    assert (
        summary["controller_error"]["phase"] == "command"
        and "broken_controllers.py" in summary["controller_error"]["traceback"]
    )
    with np.load(out / "episode.npz", allow_pickle=False) as npz:
        assert npz["t"][-1] < summary["controller_error"]["t_s"]
        assert (
            json.loads(str(npz["identity"]))["controller_identity"]["path"] == "broken_controllers:RaiseOnThirdCommand"
        )
        assert json.loads(str(npz["events"]))[-1]["event"] == "controller error"
    assert (out / "episode.mp4").stat().st_size > 0


@pytest.mark.sumo
@pytest.mark.slow
def test_swerve_test_passes_the_example_on_both_engines_and_fails_a_broken_one_with_exit_1(installed, tmp_path):
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([*installed, os.environ.get("PYTHONPATH", "")])}

    def swerve_test(*args):
        return subprocess.run(
            [sys.executable, "-m", "swerve", "test", *args], env=env, capture_output=True, text=True, timeout=600
        )

    good = swerve_test("--controller", "pure-pursuit", "--engines", "highway-env,sumo", "--out", str(tmp_path / "pp"))
    assert good.returncode == 0, good.stdout + good.stderr
    rows = [line.split() for line in good.stdout.splitlines() if line.startswith("highway-obstacle")]
    assert sorted(row[1] for row in rows) == ["highway-env", "sumo"] and all(row[4] == "PASS" for row in rows)
    junit = tmp_path / "broken.xml"
    bad = swerve_test(
        "--controller", "broken_controllers:ReturnNan", "--junit", str(junit), "--out", str(tmp_path / "nan")
    )
    assert bad.returncode == 1 and "Traceback" not in bad.stderr + bad.stdout
    assert [line.split()[4] for line in bad.stdout.splitlines() if line.startswith("highway-obstacle")] == ["ERROR"]
    case = ET.parse(junit).getroot().find("testsuite/testcase")
    assert case.find("error") is not None and case.find("failure") is None  # it could not run: an error, not a failure


@pytest.mark.cluster
def test_a_sweep_records_a_controller_fault_as_a_failed_episode_and_goes_on(installed, tmp_path):
    from distributed import Client, LocalCluster

    from swerve.scenarios.suite import results
    from swerve.scenarios.suite import sweep as sweep_module
    from swerve.scenarios.suite.campaign import campaign_from_dict

    campaign = campaign_from_dict(
        {"name": "faults", "scenarios": ["highway-obstacle"], "controllers": ["broken_controllers:ReturnNan", "lpv"]}
    )
    out = tmp_path / "sweep"
    with LocalCluster(n_workers=1, threads_per_worker=1, processes=False, dashboard_address=None) as cluster:
        with Client(cluster) as client:
            report = sweep_module.sweep(campaign, out, client=client, videos="none", progress=False)
    assert (report.ran, report.errors, report.done, report.passed) == (2, 0, 2, 1)
    db = results.open_db(results.db_path(out))
    try:
        stored = {row["controller"]: row for row in results.rows(db)}
    finally:
        db.close()
    broken = stored["broken_controllers:ReturnNan"]
    assert broken["status"] == "done" and broken["passed"] is not None and not broken["passed"]
    assert broken["summary"]["controller_error"]["phase"] == "command"
    assert stored["lpv"]["status"] == "done" and stored["lpv"]["passed"]


def test_a_contained_law_still_shows_what_the_law_records_besides_the_protocol():
    from swerve.control.controllers.contained import ContainedLaw
    from swerve.control.laws import Law

    class Recording(Law):
        identity = {"controller": "recording"}

        def __init__(self):
            self.stats = {"solves": 0}

        def command(self, time_s, state, reference_state, reference_input):
            self.stats["solves"] += 1
            return np.asarray(reference_input, dtype=float)

    law = ContainedLaw(Recording(), "recording")
    law.command(0.0, np.zeros(8), np.zeros(8), np.zeros(3))
    assert law.stats == {"solves": 1} and law.calls == 1  # swerve compare reads an MPC law's solver record so
    with pytest.raises(AttributeError):
        _ = law.no_such_attribute
