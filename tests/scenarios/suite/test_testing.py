"""`swerve test`: runs as tests, the table, JUnit XML, exit statuses, resume, Ctrl-C, in-process against the cluster."""

from __future__ import annotations

import datetime
import json
import os
import re
import shlex
import signal
import sqlite3
import subprocess
import sys
import time
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import pytest

from swerve.cli import main
from swerve.control.controllers import resolve_controller
from swerve.scenarios.episode.runner import TIMING_FIELDS
from swerve.scenarios.suite import results, testing
from swerve.scenarios.suite.junit import junit_document, write_junit

#: Summary fields that are measured, not simulated: they differ between two runs of the same episode.
MEASURED = (*TIMING_FIELDS, "controller_timing")


def _junit(path: Path) -> ET.Element:
    root = ET.parse(path).getroot()
    assert root.tag == "testsuites"
    return root


#: What Jenkins' xunit schema for JUnit files (junit-10.xsd, the Surefire format) allows, written out here:
#: element -> (required attributes, optional attributes, allowed children). `time` there is a decimal number.
JUNIT_10 = {
    "testsuites": (set(), {"name", "time", "tests", "failures", "errors"}, {"testsuite"}),
    "testsuite": (
        {"name", "tests", "failures", "errors"},
        {"group", "time", "skipped", "timestamp", "hostname", "id", "package", "file", "log", "url"},
        {"testsuite", "properties", "testcase", "system-out", "system-err"},
    ),
    "properties": (set(), set(), {"property"}),
    "property": ({"name", "value"}, set(), set()),
    "testcase": (
        {"name"},
        {"time", "classname", "group"},
        {"skipped", "error", "failure", "system-out", "system-err"},
    ),
    "failure": (set(), {"type", "message"}, set()),
    "error": (set(), {"type", "message"}, set()),
    "skipped": (set(), {"type", "message"}, set()),
    "system-out": (set(), set(), set()),
    "system-err": (set(), set(), set()),
}


def _check_junit_10(element: ET.Element) -> None:
    """`element` and everything below it is what junit-10.xsd allows (`JUNIT_10`)."""
    required, optional, children = JUNIT_10[element.tag]
    assert required <= set(element.attrib) <= required | optional, (element.tag, sorted(element.attrib))
    if "time" in element.attrib:
        assert re.fullmatch(r"[0-9]*(\.[0-9]*)?", element.get("time")), element.get("time")
    for child in element:
        assert child.tag in children, (element.tag, child.tag)
        _check_junit_10(child)


def _check_counts(root: ET.Element) -> None:
    """The document is what junit-10.xsd allows; the counts of every suite and of the whole document agree with its
    test cases (the whole document's: tests, failures and errors; the schema has no skipped there)."""
    _check_junit_10(root)
    totals = dict.fromkeys(("tests", "failures", "errors", "skipped"), 0)
    for suite in root.findall("testsuite"):
        cases = suite.findall("testcase")
        counts = {
            "tests": len(cases),
            "failures": sum(len(c.findall("failure")) for c in cases),
            "errors": sum(len(c.findall("error")) for c in cases),
            "skipped": sum(len(c.findall("skipped")) for c in cases),
        }
        for key, value in counts.items():
            assert int(suite.get(key)) == value, (suite.get("name"), key)
            totals[key] += value
        assert all(len(c.findall("failure")) + len(c.findall("error")) + len(c.findall("skipped")) <= 1 for c in cases)
        assert re.fullmatch(r"\d{4}-\d\d-\d\dT\d\d:\d\d:\d\d", suite.get("timestamp"))
        assert suite.get("hostname") and float(suite.get("time")) >= 0.0
        assert [child.tag for child in suite][0] == "properties"
        assert [child.tag for child in suite][-2:] == ["system-out", "system-err"]
        for case in cases:
            assert case.get("classname") == f"swerve.{suite.get('name')}" and float(case.get("time")) >= 0.0
            assert case.find("system-out") is not None
    for key in ("tests", "failures", "errors"):
        assert int(root.get(key)) == totals[key], key


def _summary_without_timing(summary: dict) -> dict:
    return {key: value for key, value in summary.items() if key not in MEASURED and key != "video"}


@pytest.mark.sumo
def test_the_default_scenario_passes_on_both_engines_and_a_rerun_resumes(tmp_path, capsys):
    out, report = tmp_path / "out", tmp_path / "junit.xml"
    argv = ["test", "--engines", "highway-env,sumo", "--out", str(out), "--junit", str(report)]
    assert main(argv) == 0, capsys.readouterr().err
    printed = capsys.readouterr().out
    rows = [line.split() for line in printed.splitlines() if line.startswith("highway-obstacle")]
    assert [(r[1], r[2], r[3], r[4]) for r in rows] == [
        ("highway-env", "0", "lpv", "PASS"),
        ("sumo", "0", "lpv", "PASS"),
    ]
    assert "2 runs: 2 passed, 0 failed, 0 errors; 2 run now in one child process" in printed
    root = _junit(report)
    _check_counts(root)
    (suite,) = root.findall("testsuite")
    assert suite.get("name") == "highway-obstacle" and suite.get("tests") == "2" and suite.get("failures") == "0"
    assert [c.get("name") for c in suite.findall("testcase")] == ["highway-env-seed0-lpv", "sumo-seed0-lpv"]
    properties = {p.get("name"): p.get("value") for p in suite.find("properties")}
    assert properties["controller.lpv.path"] == "swerve.control.controllers.lpv:LpvController"
    assert properties["swerve.source_sha256"] and properties["swerve.version"]
    # the same command again: nothing runs, the stored results are reported, the JUnit file (this store's) rewritten
    assert main(argv) == 0
    assert "0 run now, 2 done before" in capsys.readouterr().out
    # another results folder may not take that file without --force
    other = ["test", "--engines", "highway-env", "--out", str(tmp_path / "other"), "--junit", str(report)]
    assert main(other) == 2 and "exists (add --force to replace it)" in capsys.readouterr().err


def test_the_negative_control_fails_and_its_replay_command_reproduces_the_failure(tmp_path, capsys):
    out, report = tmp_path / "out", tmp_path / "junit.xml"
    assert main(["test", "--controller", "none", "--out", str(out), "--junit", str(report)]) == 1
    printed = capsys.readouterr().out
    assert re.search(r"highway-obstacle +highway-env +0 +none +FAIL +\S*collision", printed)
    root = _junit(report)
    _check_counts(root)
    assert root.get("failures") == "1" and root.get("errors") == "0"
    failure = root.find("testsuite/testcase/failure")
    text = failure.text
    assert "collision with the obstacle" in text
    replay = re.search(r"^replay: (.*)$", text, re.M).group(1)
    assert replay == "swerve run highway-obstacle --backend highway-env --seed 0 --controller none"
    summary_path = Path(re.search(r"^summary: (.*)$", text, re.M).group(1))
    stored = json.loads(summary_path.read_text())
    # the summary's failed criterion (acceptance criteria), or the check read from its fields (older summaries)
    criterion = stored.get("failed_criterion") or {"name": "collision"}
    assert failure.get("type") == criterion["name"] and failure.get("message").startswith(f"{criterion['name']}: ")
    system_out = root.find("testsuite/testcase/system-out").text
    assert f"summary: {summary_path}" in system_out and "episode.mp4" in system_out  # --videos failures

    # the replay command, as printed, gives the same episode: the same outcome and the same record
    again = tmp_path / "replay"
    assert main([*shlex.split(replay)[1:], "--out", str(again), "--no-video"]) == 0  # run exits 0 whatever the outcome
    capsys.readouterr()
    replayed = json.loads((again / "summary.json").read_text())
    assert not replayed["passed"] and replayed["verdict"] == stored["verdict"]
    # everything but the provenance of how it was asked for (`swerve run` records --controller as an override)
    assert replayed["overrides"] == ["controller.kind=none"] and stored["overrides"] == []
    assert _summary_without_timing(replayed) == {**_summary_without_timing(stored), "overrides": replayed["overrides"]}
    with np.load(summary_path.parent / "episode.npz") as a, np.load(again / "episode.npz") as b:
        assert np.array_equal(a["states"], b["states"]) and np.array_equal(a["commands"], b["commands"])


@pytest.mark.cluster
@pytest.mark.slow
def test_in_process_and_on_the_cluster_the_runs_give_the_same_results(tmp_path):
    plan = testing.plan_for_scenarios(seeds=[0, 1], controller="none")
    here = testing.run_plan(plan, tmp_path / "here", videos="none", in_process=True, progress=False)
    there = testing.run_plan(plan, tmp_path / "there", workers=2, videos="none", in_process=False, progress=False)
    assert here.in_process and not there.in_process and here.ran == there.ran == 2
    assert [c.status for c in here.cases] == [c.status for c in there.cases] == ["failed", "failed"]
    for a, b in zip(here.cases, there.cases):
        assert a.identity == b.identity and a.replay == b.replay and a.message == b.message
        assert _summary_without_timing(a.summary) == _summary_without_timing(b.summary)


def test_the_choice_of_process_follows_the_simulated_time():
    one = testing.plan_for_scenarios().episodes()
    five = testing.plan_for_scenarios(seeds=range(5)).episodes()  # 5 x 12 s: 60 s
    six = testing.plan_for_scenarios(seeds=range(6)).episodes()
    long_one = testing.plan_for_scenarios(overrides=["duration_s=150", "road.length_m=4000"]).episodes()
    assert testing.IN_PROCESS_MAX_SIMULATED_S == 5 * five[0].spec().duration_s
    assert testing.runs_in_process(one) and testing.runs_in_process(five) and testing.runs_in_process(long_one)
    assert not testing.runs_in_process(six)
    assert testing.runs_in_process(six, force=True) and not testing.runs_in_process(one, force=False)


def test_a_campaign_runs_its_episodes_with_another_controller(tmp_path, capsys):
    campaign = tmp_path / "two.toml"
    campaign.write_text(
        'name = "two"\nscenarios = ["highway-obstacle"]\nseeds = [0]\n[axes]\n"ego.speed_kmh" = [60, 80]\n'
    )
    report = tmp_path / "junit.xml"
    status = main(
        [
            "test",
            "--campaign",
            str(campaign),
            "--controller",
            "none",
            "--videos",
            "none",
            "--out",
            str(tmp_path / "out"),
            "--junit",
            str(report),
        ]
    )
    assert status == 1, capsys.readouterr().err
    root = _junit(report)
    _check_counts(root)
    names = [c.get("name") for c in root.iter("testcase")]
    assert names == ["highway-env-seed0-none[ego.speed_kmh=60]", "highway-env-seed0-none[ego.speed_kmh=80]"]
    properties = {p.get("name"): p.get("value") for p in root.find("testsuite/properties")}
    assert properties["campaign"] == "two" and properties["campaign.file"] == str(campaign.resolve())
    failure = root.find("testsuite/testcase/failure")
    assert "--set ego.speed_kmh=60" in failure.text and "summary: " in failure.text


#: [s] How long the test below waits for its subprocess, at most (to store an episode, to stop).
WAIT_S = 300.0


def _stored(out: Path) -> int:
    if not results.db_path(out).is_file():
        return 0
    db = sqlite3.connect(results.db_path(out))
    try:
        return db.execute("SELECT COUNT(*) FROM episodes").fetchone()[0]
    except sqlite3.OperationalError:  # the tables are not made yet, or the writer holds the file
        return 0
    finally:
        db.close()


def _wait_for(predicate, process, what):
    deadline = time.monotonic() + WAIT_S  # generous: a loaded machine starts a cluster slowly; no measure
    while process.poll() is None and time.monotonic() < deadline:
        if predicate():
            return
        time.sleep(0.05)
    raise AssertionError(f"no {what} while the run went on ({process.poll()=})")


@pytest.mark.parametrize(
    "options, runs, where, name",
    [
        # 60 s simulated: here (the hit is at 5.2 s)
        (["--seeds", "0-9", "--set", "duration_s=6"], 10, "one child process", "SIGINT"),
        (["--seeds", "0-9", "--set", "duration_s=6"], 10, "one child process", "SIGTERM"),
        pytest.param(
            ["--seeds", "0-11"], 12, "2 worker processes", "SIGINT", marks=[pytest.mark.cluster, pytest.mark.slow]
        ),
    ],
)
def test_ctrl_c_keeps_and_reports_what_ran(tmp_path, options, runs, where, name):
    out, report = tmp_path / "out", tmp_path / "junit.xml"
    command = [
        sys.executable,
        "-m",
        "swerve",
        "test",
        *options,
        "--controller",
        "none",
        "--videos",
        "none",
        "--out",
        str(out),
        "--junit",
        str(report),
    ]
    # output into files: nobody reads a pipe until the end, and a full one (a cluster's warnings) blocks the run
    printed, errors = tmp_path / "stdout.txt", tmp_path / "stderr.txt"
    with open(printed, "w") as stdout, open(errors, "w") as stderr:
        process = subprocess.Popen(command, stdout=stdout, stderr=stderr, text=True)
    try:
        _wait_for(lambda: _stored(out), process, "episode stored")
        process.send_signal(getattr(signal, name))
        process.wait(timeout=WAIT_S)
    finally:
        if process.poll() is None:
            process.kill()
            process.wait()
    stdout, stderr = printed.read_text(), errors.read_text()
    assert process.returncode == 128 + getattr(signal, name), stderr
    assert f"interrupted by {name}" in stderr.strip().splitlines()[-1]
    # no traceback, but Python's own note when the signal's KeyboardInterrupt landed in a finaliser (then swallowed:
    # the runs stop at the next one all the same)
    assert "Traceback" not in stderr or "Exception ignored in" in stderr, stderr
    statuses = [line.split()[4] for line in stdout.splitlines() if line.startswith("highway-obstacle")]
    assert len(statuses) == runs and "FAIL" in statuses and "NOT" in statuses, stdout
    assert f"run now in {where}" in stdout
    root = _junit(report)
    _check_counts(root)
    skipped = root.findall("testsuite/testcase/skipped")
    assert skipped and skipped[0].get("message") == f"not run: interrupted by {name}"
    db = results.open_db(results.db_path(out))
    try:
        assert len(results.done_identities(db)) == runs - len(skipped)
    finally:
        db.close()


@pytest.mark.cluster
@pytest.mark.slow
@pytest.mark.parametrize(
    "name, when",
    [
        ("SIGTERM", "start"),  # as soon as it handles signals: while it imports and builds the plan, or the cluster
        ("SIGINT", "cluster-start"),  # held as the local cluster starts (the test hook)
        ("SIGTERM", "cluster-stop"),  # held as the local cluster shuts down, every run stored
    ],
)
def test_a_signal_at_any_point_leaves_the_table_the_junit_file_and_a_store_that_resumes(
    tmp_path, name, when, handles_sigterm
):
    out, report, held = tmp_path / "out", tmp_path / "junit.xml", tmp_path / "held"
    command = [sys.executable, "-m", "swerve", "test", "--seeds", "0-5", "--videos", "none"]  # 72 s: on the cluster
    command += ["--out", str(out), "--junit", str(report)]
    env = {**os.environ, "SWERVE_HOLD_AT": f"{when}:{held}"}
    printed, errors = tmp_path / "stdout.txt", tmp_path / "stderr.txt"
    with open(printed, "w") as stdout, open(errors, "w") as stderr:
        process = subprocess.Popen(command, stdout=stdout, stderr=stderr, text=True, env=env)
    try:
        if when == "start":
            _wait_for(lambda: handles_sigterm(process.pid), process, "signal handler")
        else:
            _wait_for(held.is_file, process, f"hold at {when}")
        process.send_signal(getattr(signal, name))
        process.wait(timeout=WAIT_S)
    finally:
        if process.poll() is None:
            process.kill()
            process.wait()
    stdout, stderr = printed.read_text(), errors.read_text()
    assert process.returncode == 128 + getattr(signal, name), stderr
    last = stderr.strip().splitlines()[-1]
    assert f"test interrupted by {name}: " in last and "rerun the command to resume" in last, stderr
    assert "Traceback" not in stderr and "distributed." not in stderr, stderr  # no Dask traceback or warning
    statuses = [line.split()[4] for line in stdout.splitlines() if line.startswith("highway-obstacle")]
    assert len(statuses) == 6, stdout
    root = _junit(report)
    _check_counts(root)
    cases = root.findall("testsuite/testcase")
    skipped = [case.find("skipped") for case in cases if case.find("skipped") is not None]
    assert len(cases) == 6 and statuses.count("NOT") == len(skipped)
    assert all(s.get("message") == f"not run: interrupted by {name}" for s in skipped)
    if when == "cluster-start":
        assert len(skipped) == 6 and _stored(out) == 0
    elif when == "cluster-stop":
        assert not skipped and _stored(out) == 6
    assert f"{6 - len(skipped)} runs stored now" in last

    # the JUnit file of the stopped run is this store's own record: the same command resumes and rewrites it
    again = subprocess.run(command, capture_output=True, text=True, timeout=WAIT_S)
    assert again.returncode in (0, 1), again.stderr  # every run done: passed or failed, none interrupted
    assert "Traceback" not in again.stderr
    root = _junit(report)
    assert root.get("tests") == "6" and not root.findall("testsuite/testcase/skipped")
    db = results.open_db(results.db_path(out))
    try:
        identities = [row["identity"] for row in results.rows(db)]
        assert len(identities) == len(set(identities)) == 6 and len(results.done_identities(db)) == 6
    finally:
        db.close()


@pytest.mark.parametrize(
    "argv, fragment",
    [
        (["no-such-scenario"], "unknown scenario 'no-such-scenario'"),
        (["--set", "ego.sped_kmh=3"], "unknown key ego.sped_kmh"),
        (["--set", "ego.speed_kmh=fast"], "ego.speed_kmh"),
        (["--set", "controller.kind=none"], "use --controller"),
        (["--set", "traffic.seed=3"], "use --seeds"),
        (["--seeds", "4-1"], "--seeds"),
        (["--seeds", "x"], "--seeds"),
        (["--seeds", "2147483648"], "--seeds"),
        (["--engines", "carla"], "unknown engine 'carla'"),
        (["--controller", "pid"], "unknown controller 'pid'"),
        (["--controller", "no_such_module:Ctl"], "cannot load controller 'no_such_module:Ctl'"),
        (["--controller", "json:JSONDecoder"], "is not a subclass"),
        (["--campaign", "smoke", "highway-obstacle"], "not with --campaign"),
        (["--campaign", "smoke", "--seeds", "1"], "not with --campaign"),
        (["--campaign", "no-such-campaign"], "unknown campaign"),
        (["--workers", "0"], "--workers"),
        (["--videos", "some"], "--videos"),
        (["--junit", "/no/such/folder/junit.xml"], "does not exist"),
    ],
)
def test_bad_input_exits_2_with_one_line_before_anything_runs(argv, fragment, tmp_path, capsys):
    out = tmp_path / "out"
    assert main(["test", *argv, "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip()
    assert fragment in err and len(err.splitlines()) == 1, err
    assert not out.exists()


def test_an_out_folder_that_is_not_a_results_folder_is_refused(tmp_path, capsys):
    (tmp_path / "notes.txt").write_text("mine")
    assert main(["test", "--out", str(tmp_path)]) == 2
    assert "not a results folder" in capsys.readouterr().err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["notes.txt"]


def test_seeds_take_ranges_and_lists():
    assert testing.parse_seeds("0-4") == (0, 1, 2, 3, 4)
    assert testing.parse_seeds("0,2,5") == (0, 2, 5)
    assert testing.parse_seeds("5, 0-2,2") == (5, 0, 1, 2)
    for bad in ("", "4-1", "a", "-1", "1-", "1,,2", "2147483648"):
        with pytest.raises(ValueError, match="--seeds"):
            testing.parse_seeds(bad)


def test_a_user_controller_identity_covers_its_source(tmp_path, monkeypatch):
    package = tmp_path / "mine_ctl"
    package.mkdir()
    (package / "__init__.py").write_text("from .law import Mine\n")
    (package / "law.py").write_text(
        "from swerve.control.controllers.open_loop import NoAvoidance\n\n\n"
        "class Mine(NoAvoidance):\n    name = 'mine'\n"
    )
    monkeypatch.syspath_prepend(str(tmp_path))
    builtin = testing.plan_for_scenarios(controller="none").episodes()[0]
    first = testing.plan_for_scenarios(controller="mine_ctl:Mine").episodes()[0]
    assert resolve_controller("none").package_sha256 is None and first.identity != builtin.identity
    (package / "helpers.py").write_text("GAIN = 2.0\n")  # any file of the package counts, not only the class's
    second = testing.plan_for_scenarios(controller="mine_ctl:Mine").episodes()[0]
    assert second.identity != first.identity  # a rerun after an edit runs again
    assert (
        testing.plan_for_scenarios(controller="mine_ctl:Mine").episodes()[0].identity == second.identity
    )  # else resumes


def _row(status="done", passed=True, summary=None, artefacts=None, wall=1.5):
    return {
        "status": status,
        "passed": passed,
        "verdict": (summary or {}).get("verdict", "error: RuntimeError: boom"),
        "summary": summary,
        "artefacts": artefacts,
        "wall_time_s": wall,
        "attempts": 1,
    }


def test_the_junit_document_has_the_ant_structure_and_consistent_counts(tmp_path):
    plan = testing.plan_for_scenarios(["highway-obstacle", "cut-in"], seeds=[0, 1, 2])
    episodes = plan.episodes()
    base = {"min_clearance_obstacle_m": 1.2, "controller_error": None, "backend_error": None}
    criteria = [
        {"name": "min_clearance_obstacle_m", "value": 0.1, "limit": 0.5, "passed": False},
        {"name": "peak_lateral_accel_mu_g", "value": 0.4, "limit": 0.8, "passed": True},
    ]
    failed = {
        **base,
        "passed": False,
        "verdict": "came within 0.10 m of the obstacle",
        "criteria": criteria,
        "failed_criterion": {
            "name": "min_clearance_obstacle_m",
            "value": 0.1,
            "limit": 0.5,
            "message": "came within 0.10 m of the obstacle (limit 0.5 m)",
        },
    }
    fault = {
        "controller": "mine:Ctl",
        "phase": "command",
        "t_s": 2.5,
        "message": "ZeroDivisionError: division by zero",
        "traceback": 'Traceback (most recent call last):\n  File "mine.py", line 3\n\x1b[31mZeroDivisionError\x1b[0m',
    }
    folder = tmp_path / "episodes" / "abc"
    folder.mkdir(parents=True)
    for name in ("summary.json", "episode.npz", "episode.mp4"):
        (folder / name).write_text("x")
    rows = [
        _row(summary={**base, "passed": True, "verdict": "no collision"}),
        _row(passed=False, summary=failed, artefacts="episodes/abc"),
        _row(
            passed=False, summary={**base, "passed": False, "verdict": "controller failed", "controller_error": fault}
        ),
        _row(status="error", passed=None, summary=None, wall=None),
        None,  # not run
        _row(summary={**base, "passed": True, "verdict": "no collision"}),
    ]
    cases = [testing.case_of(plan, e, row, tmp_path) for e, row in zip(episodes, rows)]
    assert [c.status for c in cases] == ["passed", "failed", "error", "error", "not run", "passed"]
    assert cases[1].message == "min_clearance_obstacle_m: 0.1 vs 0.5"
    outcome = testing.Outcome(
        plan,
        tmp_path,
        cases,
        5,
        0,
        True,
        2,
        "failures",
        "SIGINT",
        datetime.datetime(2026, 1, 2, 3, 4, 5, tzinfo=datetime.UTC),
        9.0,
    )
    path = write_junit(tmp_path / "junit.xml", outcome)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["episodes", "junit.xml"]  # no temporary file left
    root = _junit(path)
    _check_counts(root)
    assert (root.get("tests"), root.get("failures"), root.get("errors")) == ("6", "1", "2")
    assert sum(int(suite.get("skipped")) for suite in root.findall("testsuite")) == 1
    suites = root.findall("testsuite")
    assert [s.get("name") for s in suites] == ["highway-obstacle", "cut-in"] and suites[0].get(
        "timestamp"
    ) == "2026-01-02T03:04:05"
    failure = suites[0].find("testcase[@name='highway-env-seed1-lpv']/failure")
    assert (
        failure.get("type") == "min_clearance_obstacle_m"
        and failure.get("message") == "min_clearance_obstacle_m: 0.1 vs 0.5"
    )
    assert "came within 0.10 m" in failure.text and f"summary: {folder / 'summary.json'}" in failure.text
    assert "replay: swerve run highway-obstacle --backend highway-env --seed 1 --controller lpv" in failure.text
    assert "peak_lateral_accel_mu_g: 0.4 vs 0.8 passed" in failure.text
    error = suites[0].find("testcase[@name='highway-env-seed2-lpv']/error")
    assert error.get("type") == "controller_error" and "ZeroDivisionError" in error.get("message")
    assert "\x1b" not in error.text and "mine.py" in error.text  # the traceback, without what XML cannot carry
    assert suites[1].find("testcase/error").get("type") == "task error"
    assert (
        suites[1].find("testcase[@name='highway-env-seed1-lpv']/skipped").get("message")
        == "not run: interrupted by SIGINT"
    )
    out = suites[0].find("testcase[@name='highway-env-seed1-lpv']/system-out").text
    assert all(
        f"{kind}: {folder / name}" in out
        for kind, name in (("summary", "summary.json"), ("record", "episode.npz"), ("video", "episode.mp4"))
    )
    properties = {p.get("name"): p.get("value") for p in suites[1].find("properties")}
    assert properties["scenario"] == "cut-in" and properties["controller.lpv.selected"] == "built-in"
    # written again: replaced whole
    outcome.cases = cases[:1]
    write_junit(path, outcome)
    assert _junit(path).get("tests") == "1"
    assert junit_document(outcome).tag == "testsuites"
