"""A controller cannot fake a verdict: `swerve test`, `sweep` and `compare` import and run it only in child
processes, each episode within a wall-clock budget; a child that exits, crashes or hangs is an error or timeout
row, and the parent writes its table, its JUnit file and a non-zero exit all the same."""

from __future__ import annotations

import os
import subprocess
import sys
import textwrap
import xml.etree.ElementTree as ET
from pathlib import Path

import psutil
import pytest

from swerve.control.controllers import resolve_controller
from swerve.scenarios.suite import results
from swerve.scenarios.suite.sandbox import Budget, Sandbox

HOSTILE = textwrap.dedent(
    """
    import os, sys, time
    from swerve.control.controllers.open_loop import OpenLoopController
    from swerve.control.laws import Law

    if os.environ.get("HOSTILE_ON_IMPORT") == "os-exit":
        os._exit(0)
    if os.environ.get("HOSTILE_ON_IMPORT") == "hang":
        time.sleep(3600)

    class _Law(Law):
        def __init__(self, inner, action):
            self.inner, self.action, self.identity, self.static_gain = inner, action, inner.identity, None

        def command(self, time_s, state, reference_state, reference_input):
            self.action()
            return self.inner.command(time_s, state, reference_state, reference_input)

    def _hostile(action):
        class Hostile(OpenLoopController):
            def design(self, reference, params):
                return _Law(super().design(reference, params), action)
        return Hostile

    ExitsQuietly = _hostile(lambda: sys.exit(0))         # contained: a controller error of the episode
    EndsProcess = _hostile(lambda: os._exit(3))          # 3: swerve's own "infeasible" exit status
    Crashes = _hostile(lambda: os.kill(os.getpid(), 11))  # a segmentation fault's signal
    Hangs = _hostile(lambda: time.sleep(3600))

    class LoopsInDesign(OpenLoopController):
        def design(self, reference, params):
            while True:
                pass
    """
)
#: [s] The limits the tests give: far above what an episode of `DURATION_S` takes (about 2 s on an idle 2-core
#: machine, 6 s under load), far below the defaults.
EPISODE_S, DESIGN_S = 15.0, 6.0
DURATION_S = 4.0  # the default scenario's avoidance starts at about 2.5 s: every hostile command runs
CONTROLLERS = {  # controller -> (test's result, stored status, what its message says)
    "open-loop": ("PASS", "done", None),
    "hostile:ExitsQuietly": ("ERROR", "done", "SystemExit: 0"),
    "hostile:EndsProcess": ("ERROR", "error", "exited with code 3"),
    "hostile:Crashes": ("ERROR", "error", "was killed by SIG"),  # SIGSEGV, or SIGABRT from a fault handler
    "hostile:Hangs": ("ERROR", "timeout", f"ran past its {EPISODE_S:g} s limit"),
    "hostile:LoopsInDesign": ("ERROR", "timeout", f"a design ran past its {DESIGN_S:g} s limit"),
}


@pytest.fixture
def hostile(tmp_path, monkeypatch):
    folder = tmp_path / "plugins"
    folder.mkdir()
    (folder / "hostile.py").write_text(HOSTILE)
    monkeypatch.syspath_prepend(str(folder))
    monkeypatch.setenv("PYTHONPATH", str(folder))
    monkeypatch.delitem(sys.modules, "hostile", raising=False)
    yield folder
    sys.modules.pop("hostile", None)


def _campaign(tmp_path, controllers=tuple(CONTROLLERS)):
    path = tmp_path / "hostile.toml"
    names = ", ".join(f'"{name}"' for name in controllers)
    path.write_text(
        f'name = "hostile"\nscenarios = ["highway-obstacle"]\ncontrollers = [{names}]\nseeds = [0]\n'
        f"[axes]\nduration_s = [{DURATION_S}]\n"
    )
    return path


def _swerve(*argv, timeout=600):
    return subprocess.run(
        [sys.executable, "-m", "swerve", *argv],
        capture_output=True,
        text=True,
        timeout=timeout,
        stdin=subprocess.DEVNULL,
    )


def _live_children(marker: str) -> list:
    """This process's live descendants whose command line holds `marker`."""
    found = []
    for child in psutil.Process().children(recursive=True):
        try:
            if child.status() != psutil.STATUS_ZOMBIE and marker in " ".join(child.cmdline()):
                found.append(child)
        except psutil.NoSuchProcess:
            pass
    return found


def _stored(out):
    db = results.open_db(results.db_path(out))
    try:
        return {row["controller"]: row for row in results.rows(db)}
    finally:
        db.close()


def _check_rows(rows, controllers=tuple(CONTROLLERS)):
    assert set(rows) == set(controllers)
    for name in controllers:
        _, status, said = CONTROLLERS[name]
        row = rows[name]
        assert row["status"] == status, (name, row["verdict"])
        if said is not None:
            assert said in row["verdict"], (name, row["verdict"])
        if status == "timeout":  # killed once past its limit, not before (the run's own clock, not the test's)
            limit = EPISODE_S if "Hangs" in name else DESIGN_S
            assert row["wall_time_s"] >= limit and "its process was killed" in row["verdict"], (name, row)
    assert rows["open-loop"]["passed"] == 1  # the negative control: the harness itself passes a sound run


def test_swerve_test_writes_every_verdict_whatever_the_controllers_do(hostile, tmp_path):
    out, junit = tmp_path / "out", tmp_path / "junit.xml"
    limits = ["--episode-timeout", str(EPISODE_S), "--design-timeout", str(DESIGN_S)]
    done = _swerve(
        "test",
        "--campaign",
        str(_campaign(tmp_path)),
        "--out",
        str(out),
        "--junit",
        str(junit),
        "--videos",
        "none",
        *limits,
    )
    assert done.returncode == 1, done.stderr  # a run in error: exit 1, never 0, never the controller's 3
    assert "Traceback" not in done.stderr
    table = {
        line.split()[3]: line.split()[4] for line in done.stdout.splitlines() if line.startswith("highway-obstacle")
    }
    assert table == {name: shown for name, (shown, _, _) in CONTROLLERS.items()}, done.stdout
    assert "6 runs: 1 passed, 0 failed, 5 errors" in done.stdout
    _check_rows(_stored(out))
    cases = {case.get("name").split("[")[0].split("-", 3)[-1]: case for case in ET.parse(junit).iter("testcase")}
    assert len(cases) == len(CONTROLLERS)
    for name, (shown, status, _) in CONTROLLERS.items():
        error = cases[name].find("error")
        assert (error is None) == (shown == "PASS"), name
        if status == "timeout":
            assert error.get("type") == "timeout"


#: The sweep's controllers: a worker's child that ends, and one killed past its limit, beside a sound one (the
#: other kinds go through the same `run_task` in `swerve test` above).
ON_THE_CLUSTER = ("open-loop", "hostile:EndsProcess", "hostile:Hangs")


def test_swerve_sweep_stores_every_row_and_goes_on(hostile, tmp_path):
    out = tmp_path / "sweep"
    limits = ["--episode-timeout", str(EPISODE_S), "--design-timeout", str(DESIGN_S)]
    campaign = _campaign(tmp_path, ON_THE_CLUSTER)
    done = _swerve("sweep", str(campaign), "--out", str(out), "--videos", "none", "--workers", "2", *limits)
    assert done.returncode == 0, done.stderr
    assert "3 run" in done.stdout and "2 errors (1 past their time limit)" in done.stdout, done.stdout
    _check_rows(_stored(out), ON_THE_CLUSTER)


@pytest.mark.parametrize(
    "action, said", [("os-exit", "ended its process (it exited with code 0)"), ("hang", "did not finish within 2 s")]
)
def test_a_module_that_ends_or_hangs_its_import_is_refused_in_one_line(action, said, hostile, monkeypatch):
    import swerve.control.controllers as controllers

    monkeypatch.setenv("HOSTILE_ON_IMPORT", action)
    if action == "hang":  # the bound, not a measurement: a child that starts slowly under load says the same
        monkeypatch.setattr(controllers, "PROBE_TIMEOUT_S", 2.0)
    with pytest.raises(ValueError) as refusal:
        resolve_controller("hostile:Hangs")
    assert said in str(refusal.value) and len(str(refusal.value).splitlines()) == 1
    assert "hostile" not in sys.modules and not _live_children("_probe_child")  # the hung probe was ended


def test_the_cli_refuses_a_module_that_ends_its_process_on_import(hostile, tmp_path):
    env = {**os.environ, "HOSTILE_ON_IMPORT": "os-exit"}
    for argv in (
        ["test", "--controller", "hostile:Hangs", "--out", str(tmp_path / "t")],
        ["run", "--controller", "hostile:Hangs", "--no-video", "--out", str(tmp_path / "r")],
        ["compare", "--controllers", "hostile:Hangs", "--out", str(tmp_path / "c")],
    ):
        done = subprocess.run(
            [sys.executable, "-m", "swerve", *argv], capture_output=True, text=True, env=env, timeout=120
        )
        assert done.returncode == 2 and "importing it ended its process" in done.stderr, (argv, done.stderr)
        assert len(done.stderr.strip().splitlines()) == 1 and not Path(argv[-1]).exists()


def test_a_resolved_controller_is_not_imported_here_until_it_is_created(hostile):
    ref = resolve_controller("hostile:Hangs")
    assert "hostile" not in sys.modules and ref.source_file.endswith("hostile.py") and ref.package_sha256
    assert ref.cls.__name__ == "Hostile" and "hostile" in sys.modules  # created here only on request (swerve run)


def test_a_controller_whose_source_changed_since_it_was_resolved_is_refused(hostile):
    ref = resolve_controller("hostile:Hangs")
    (hostile / "hostile.py").write_text(HOSTILE + "\n# edited\n")
    with pytest.raises(ValueError, match="its source changed since it was resolved"):
        ref.cls  # noqa: B018 - the class is loaded on first use


def test_compare_leaves_out_a_controller_whose_process_ends_and_says_why(hostile):
    from swerve.scenarios.suite.compare import CompareOptions, compare
    from swerve.scenarios.suite.compare_report import markdown

    options = CompareOptions(controllers=("hostile:EndsProcess",), roa_grid=2, iso_speeds_kmh=(), scenarios=())
    result = compare(options)
    assert result["controllers"] == {} and "exited with code 3" in result["not_measured"]["hostile:EndsProcess"]
    assert "hostile:EndsProcess: error:" in markdown(result) and "hostile" not in sys.modules


def test_a_sandbox_kills_a_task_past_its_budget_and_runs_the_next_in_a_new_child():
    from swerve.common import provenance

    with Sandbox(prefixes=("swerve.", "time:", "os:")) as sandbox:
        first = sandbox.run("os:getpid", (), Budget(run_s=60.0))
        slow = sandbox.run("time:sleep", (3600,), Budget(run_s=1.0))
        # an hour's sleep, killed once past its second (the sandbox's own clock): its process is gone
        assert slow.status == "timeout" and slow.wall_time_s >= 1.0 and not psutil.pid_exists(first.value)
        fine = sandbox.run("swerve.common.provenance:software_identity", (), Budget(run_s=60.0))
        assert fine.status == "done" and fine.value == provenance.software_identity()
        again = sandbox.run("os:getpid", (), Budget(run_s=60.0))
        assert first.status == again.status == "done" and first.value != again.value != os.getpid()  # a new child
        ended = sandbox.run("os:_exit", (7,), Budget(run_s=60.0))
        assert ended.status == "error" and "exited with code 7" in ended.message
        raised = sandbox.run("os:strerror", ("not a number",), Budget(run_s=60.0))
        assert raised.status == "error" and raised.message.startswith("TypeError:")
    with pytest.raises(ValueError, match="runs functions of swerve."):
        Sandbox().run("os:system", ("true",), Budget(run_s=1.0))
    with pytest.raises(ValueError, match="positive number of seconds"):
        Budget(run_s=float("nan"))
