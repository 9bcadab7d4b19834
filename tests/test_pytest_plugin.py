"""The pytest plugin (swerve.pytest_plugin): the swerve_run fixture in a user's
test session, its failure report, its import cost.
"""

from __future__ import annotations

import importlib.metadata
import json
import re
import subprocess
import sys

import pytest

pytest_plugins = ["pytester"]

USER_TESTS = """
import pytest


def test_the_default_scenario_passes(swerve_run):
    result = swerve_run("highway-obstacle", engine="highway-env", overrides={"ego.speed_kmh": 70})
    assert result.passed and result and result.failed_criterion is None
    assert result.summary_path.is_file() and result.record_path.is_file() and result.video_path is None
    assert result.replay.startswith("swerve run highway-obstacle --backend highway-env --seed 0 --controller lpv")


def test_without_avoidance_it_hits_the_obstacle(swerve_run):
    assert swerve_run("highway-obstacle", controller="none", seed=0).passed


@pytest.mark.swerve(controller="none")
def test_assert_passed_says_why(swerve_run):
    swerve_run(overrides=["obstacle.distance_m=60"]).assert_passed()


def test_a_bad_scenario_is_one_line(swerve_run):
    swerve_run("no-such-scenario")
"""


def _plugin_args() -> list[str]:
    """`-p swerve.pytest_plugin` unless the installed entry point (pytest11: swerve) loads it already."""
    installed = any(point.name == "swerve" for point in importlib.metadata.entry_points(group="pytest11"))
    return [] if installed else ["-p", "swerve.pytest_plugin"]


@pytest.mark.slow
def test_a_user_test_session_with_passing_and_failing_runs(pytester, tmp_path):
    pytester.makeini("[pytest]\n")  # not the repository's configuration
    pytester.makepyfile(test_user=USER_TESTS)
    out = tmp_path / "runs"
    # no:warnings: run from a checkout, pytest finds swerve's egg-info there and marks its top-level folders
    # (control, vehicle, ...) for assertion rewriting, and warns that python-control's `control` is imported
    # already; a warning of pytest's own is not what this test is about
    result = pytester.runpytest(
        *_plugin_args(), "--swerve-out", str(out), "-p", "no:cacheprovider", "-p", "no:warnings"
    )
    result.assert_outcomes(passed=1, failed=3)
    text = result.stdout.str()
    replay = "swerve run highway-obstacle --backend highway-env --seed 0 --controller none"
    # `assert result.passed`: the result's one-line repr, then the runs' section with the verdict and the replay command
    # (the verdict names the failed criterion first where the summary has acceptance criteria: "no_collision: ...")
    assert re.search(
        r"where False = <SwerveResult FAILED highway-obstacle on highway-env, seed 0, none: "
        r"[^>\n]*collision with the obstacle>\.passed",
        text,
    )
    section = text.split("swerve runs", 1)[1].split("test_assert_passed_says_why", 1)[0]
    assert (
        re.search(r"swerve run FAILED: [^\n]*collision with the obstacle", section) and f"replay:   {replay}" in section
    )
    # assert_passed(): the same text as the assertion's message, and the section not repeated
    failure = text.split("test_assert_passed_says_why", 1)[1].split("test_a_bad_scenario_is_one_line", 1)[0]
    assert re.search(r"E       AssertionError: swerve run FAILED: [^\n]*collision with the obstacle", failure)
    assert f"E         replay:   {replay} --set obstacle.distance_m=60" in failure and "swerve runs" not in failure
    # a bad argument: one line, no traceback
    bad = text.split("test_a_bad_scenario_is_one_line", 1)[1].split("short test summary", 1)[0]
    assert "swerve_run: unknown scenario 'no-such-scenario'" in bad and "Traceback" not in bad and ">" not in bad
    # no frame of swerve's own code is shown: only the user's test file
    frames = set(re.findall(r"^(\S+\.py):\d+: ", text, re.M))
    assert frames == {"test_user.py"}, frames
    assert "swerve/" not in text.replace(str(out), "") and "site-packages" not in text
    # --swerve-out: each run's folder under the test's own, with summary.json and the record
    passed = out / "test_user.py_test_the_default_scenario_passes" / "00-highway-obstacle-highway-env-seed0"
    assert json.loads((passed / "summary.json").read_text())["passed"] and (passed / "episode.npz").is_file()


def test_swerve_run_resolves_its_controller_once(pytester, counted_controller):
    # the plan resolves the name; the run, its identity and the result take that object (conftest `counted_controller`)
    pytester.makeini("[pytest]\n")
    pytester.makepyfile(
        test_counted=f"""
def test_it(swerve_run):
    result = swerve_run(controller={counted_controller.path!r},
                        overrides={{"duration_s": 2, "acceptance.min_clearance_m": "off"}})
    assert result.passed and result.controller == {counted_controller.path!r}
    assert result.summary["controller_identity"]["selected"] == "path"
"""
    )
    result = pytester.runpytest(*_plugin_args(), "-p", "no:cacheprovider", "-p", "no:warnings")
    result.assert_outcomes(passed=1)
    # once in the child that resolves the name, once where the episode runs (the test's process)
    assert counted_controller.count("lookup", here=False) == 1 and counted_controller.count("lookup", here=True) == 1


def test_a_bad_marker_fails_the_test_in_one_line(pytester):
    pytester.makeini("[pytest]\n")
    pytester.makepyfile(
        test_marker="import pytest\n\n@pytest.mark.swerve(engin='sumo')\ndef test_it(swerve_run):\n    swerve_run()\n"
    )
    result = pytester.runpytest(*_plugin_args(), "-p", "no:cacheprovider")
    result.assert_outcomes(failed=1)
    assert (
        "@pytest.mark.swerve: unknown argument 'engin'" in result.stdout.str()
        and "Traceback" not in result.stdout.str()
    )


def test_importing_the_plugin_is_cheap():
    # it loads into every pytest session where swerve is installed: the standard library and pytest only.
    # What it imports is the check (its import time, about 0.01 s once pytest is imported, is no test's business).
    probe = "import sys; import pytest; import swerve.pytest_plugin; print(' '.join(sorted(sys.modules)))"
    done = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True, check=True)
    modules = done.stdout.split()
    assert "swerve.pytest_plugin" in modules
    heavy = [
        m
        for m in modules
        if m.split(".")[0] in ("numpy", "numba", "scipy", "distributed", "gymnasium")
        or m.startswith(("swerve.scenarios", "swerve.control", "swerve.vehicle"))
    ]
    assert not heavy, heavy
