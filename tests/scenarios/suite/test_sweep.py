"""The campaign sweep: Dask workers on the loopback only, the SQLite results store, resume after kill -9 and after
SIGINT or SIGTERM at any point, errors stored, CSV export."""

from __future__ import annotations

import csv
import json
import os
import signal
import sqlite3
import subprocess
import sys
import time
from pathlib import Path

import psutil
import pytest

from swerve.cli import main
from swerve.scenarios.suite import results
from swerve.scenarios.suite import sweep as sweep_module
from swerve.scenarios.suite.campaign import load_campaign

#: The dask command of this interpreter (`python -m dask`): a venv's `dask` script may carry another venv's
#: interpreter in its first line (a copied venv), whose workers would import another swerve.
DASK = (sys.executable, "-m", "dask")
#: [s] Generous bounds on waiting for the cluster and the sweep's subprocesses: a loaded 2-core machine takes
#: minutes where an idle one takes seconds; they catch a hang, they measure nothing.
START_WAIT_S = 300.0
SWEEP_WAIT_S = 600.0


def _episodes(folder: Path) -> list[tuple]:
    db = sqlite3.connect(folder / results.DB_NAME)
    try:
        return db.execute("SELECT identity, status, passed, verdict, finished_at, attempts FROM episodes").fetchall()
    finally:
        db.close()


def _committed(folder: Path) -> int:
    """How many episodes the sweep writing into `folder` has stored so far (0 before its tables are made)."""
    if not (folder / results.DB_NAME).is_file():
        return 0
    try:
        return len(_episodes(folder))
    except sqlite3.OperationalError:  # no table yet, or the writer holds the database longer than the busy timeout
        return 0


def _wait_for(predicate, timeout_s, what):
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if predicate():
            return
        time.sleep(0.2)
    raise AssertionError(f"timed out waiting for {what} ({timeout_s:g} s)")


def _listening(processes) -> set[tuple[str, int]]:
    """The (address, port) pairs that `processes` and their children listen on (TCP, IPv4 and IPv6)."""
    found = set()
    for process in processes:
        for each in [process, *process.children(recursive=True)]:
            try:
                connections = each.net_connections(kind="inet")
            except psutil.NoSuchProcess:
                continue
            found |= {c.laddr[:2] for c in connections if c.status == psutil.CONN_LISTEN}
    return found


@pytest.fixture
def dask_cluster(tmp_path):
    """A scheduler and two one-thread worker processes on 127.0.0.1 only, started as subprocesses.

    Yields (address, worker processes, scheduler process). Every server listens on the loopback: a Dask
    scheduler runs whatever function a client sends it, so a test must not open one to the network.
    """
    scheduler_file = tmp_path / "scheduler.json"
    started = []
    try:
        started.append(
            subprocess.Popen(
                [
                    *DASK,
                    "scheduler",
                    "--host",
                    "127.0.0.1",
                    "--port",
                    "0",
                    "--no-dashboard",
                    "--dashboard-address",  # its HTTP server (health, metrics) starts all the same
                    "127.0.0.1:0",
                    "--scheduler-file",
                    str(scheduler_file),
                ],
                stdout=subprocess.DEVNULL,
                stderr=subprocess.DEVNULL,
                start_new_session=True,
            )
        )
        _wait_for(
            lambda: scheduler_file.is_file() and scheduler_file.stat().st_size > 0, START_WAIT_S, "the scheduler file"
        )
        address = json.loads(scheduler_file.read_text())["address"]
        for _ in range(2):
            started.append(
                subprocess.Popen(
                    [
                        *DASK,
                        "worker",
                        address,
                        "--host",  # the nanny's and the worker's
                        "127.0.0.1",
                        "--nworkers",
                        "1",
                        "--nthreads",
                        "1",
                        "--no-dashboard",
                        "--dashboard-address",
                        "127.0.0.1:0",
                    ],
                    stdout=subprocess.DEVNULL,
                    stderr=subprocess.DEVNULL,
                    start_new_session=True,
                )
            )
        from distributed import Client

        with Client(address, timeout=f"{START_WAIT_S:g}s") as client:
            client.wait_for_workers(2, timeout=START_WAIT_S)
        yield address, started[1:], started[0]
    finally:
        for process in reversed(started):
            os.killpg(process.pid, signal.SIGTERM)
        for process in reversed(started):
            try:
                process.wait(timeout=15)
            except subprocess.TimeoutExpired:
                os.killpg(process.pid, signal.SIGKILL)
                process.wait()


@pytest.mark.cluster
@pytest.mark.slow
def test_a_sweep_on_a_dask_scheduler_with_two_worker_processes(tmp_path, dask_cluster, capsys):
    dask_cluster, workers, scheduler = dask_cluster
    listening = _listening([psutil.Process(p.pid) for p in (scheduler, *workers)])
    assert len(listening) >= 5 and {host for host, _ in listening} == {"127.0.0.1"}, listening
    assert dask_cluster.startswith("tcp://127.0.0.1:")
    out, table = tmp_path / "sweep", tmp_path / "smoke.csv"
    status = main(
        ["sweep", "smoke", "--out", str(out), "--scheduler", dask_cluster, "--videos", "none", "--csv", str(table)]
    )
    captured = capsys.readouterr()
    assert status == 0, captured.err
    episodes = load_campaign("smoke").episodes()
    stored = _episodes(out)
    assert sorted(row[0] for row in stored) == sorted(e.identity for e in episodes)  # each once
    assert all(row[1] == "done" and row[5] == 1 for row in stored)
    assert captured.out.strip().startswith("sweep: 4 episodes: 4 run, 0 skipped")

    # the stored verdict is what the runner says for the same episode
    from swerve.scenarios.episode.runner import run_episode

    first = episodes[0]
    direct = run_episode(first.spec(), first.engine, seed=first.seed, out_dir=None, video=False).summary
    db = results.open_db(results.db_path(out))
    try:
        row = next(r for r in results.rows(db) if r["identity"] == first.identity)
    finally:
        db.close()
    assert (bool(row["passed"]), row["verdict"]) == (direct["passed"], direct["verdict"])
    assert row["summary"]["min_clearance_obstacle_m"] == pytest.approx(direct["min_clearance_obstacle_m"], abs=1e-9)
    assert row["replay"].startswith("swerve run highway-obstacle --backend highway-env --seed 0 --controller lpv --set")
    assert row["feasibility"]["applicable"] and row["feasible"] in (0, 1) and row["artefacts"] is None

    # the CSV has one row per episode, summary fields as columns
    with open(table, newline="") as handle:
        lines = list(csv.DictReader(handle))
    assert len(lines) == 4 and {line["identity"] for line in lines} == {e.identity for e in episodes}
    assert "summary.verdict" in lines[0] and "axis.ego.speed_kmh" in lines[0]

    # the same command again: nothing to run; another campaign in the folder: refused in one line
    assert main(["sweep", "smoke", "--out", str(out), "--scheduler", dask_cluster]) == 0
    assert "0 run, 4 skipped" in capsys.readouterr().out
    other = tmp_path / "other.toml"
    other.write_text('name = "other"\nscenarios = ["highway-obstacle"]\nseeds = [0]\n')
    assert main(["sweep", str(other), "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "campaign 'smoke'" in err


@pytest.mark.cluster
@pytest.mark.slow
def test_a_worker_killed_with_sigkill_loses_no_episode_and_duplicates_none(tmp_path, dask_cluster):
    address, workers, _ = dask_cluster
    campaign = tmp_path / "eight.toml"
    campaign.write_text(
        'name = "eight"\nscenarios = ["highway-obstacle"]\nseeds = [0]\n'
        '[axes]\n"ego.speed_kmh" = [50, 60, 70, 80]\n"obstacle.distance_m" = [50, 70]\n'
    )
    out = tmp_path / "sweep"
    command = [
        sys.executable,
        "-m",
        "swerve",
        "sweep",
        str(campaign),
        "--out",
        str(out),
        "--scheduler",
        address,
        "--videos",
        "none",
    ]
    # its output into files: a pipe nobody reads until the end fills with the cluster's warnings and blocks it
    log, errors = tmp_path / "client.out", tmp_path / "client.err"
    with open(log, "w") as stdout, open(errors, "w") as stderr:
        client = subprocess.Popen(command, stdout=stdout, stderr=stderr, text=True)
    try:
        _wait_for(lambda: _committed(out) >= 1, START_WAIT_S, "a committed row")
        os.killpg(workers[0].pid, signal.SIGKILL)  # one worker and its nanny, mid-sweep: its task goes to the other
        client.wait(timeout=SWEEP_WAIT_S)
    finally:
        if client.poll() is None:
            client.kill()
            client.wait()
    stdout = log.read_text()
    assert client.returncode == 0, errors.read_text()
    stored = _episodes(out)
    identities = [row[0] for row in stored]
    assert len(identities) == len(set(identities)) == 8  # none lost, none twice
    assert all(row[1] == "done" for row in stored) and "8 episodes" in stdout  # the dead worker's task ran again


@pytest.mark.cluster
@pytest.mark.slow
def test_a_sweep_killed_with_sigkill_resumes_without_rerunning_or_duplicating(tmp_path):
    out = tmp_path / "sweep"
    command = [
        sys.executable,
        "-m",
        "swerve",
        "sweep",
        "smoke",
        "--out",
        str(out),
        "--workers",
        "1",
        "--videos",
        "none",
    ]
    client = subprocess.Popen(command, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True)
    try:
        _wait_for(lambda: _committed(out) >= 1, START_WAIT_S, "a committed row")
    finally:
        os.killpg(client.pid, signal.SIGKILL)  # the client and the cluster it started: nothing ends cleanly
        client.wait()
    before = {row[0]: row[4] for row in _episodes(out)}
    assert 1 <= len(before) < 4, "the sweep finished before it could be killed"
    done = subprocess.run(command, capture_output=True, text=True, timeout=SWEEP_WAIT_S)
    assert done.returncode == 0, done.stderr
    after = _episodes(out)
    identities = [row[0] for row in after]
    assert len(identities) == len(set(identities)) == load_campaign("smoke").count
    finished = {row[0]: row[4] for row in after}
    assert all(finished[identity] == stamp for identity, stamp in before.items())  # not rerun
    assert f"{4 - len(before)} run, {len(before)} skipped" in done.stdout


class _Result:
    def __init__(self, summary):
        self.summary = summary


@pytest.mark.cluster
class _InThisProcess:
    """A sandbox that runs its task in this process (the test's fakes reach it), raising faults as the child's
    answer would report them."""

    def run(self, function, args, budget, stop=False, what="episode"):
        from swerve.common.jsonio import json_ready
        from swerve.scenarios.suite.sandbox import TaskOutcome

        assert function == "swerve.scenarios.suite.sweep:episode_outcome" and budget.run_s > 0
        try:
            return TaskOutcome("done", value=json_ready(sweep_module.episode_outcome(*args)))
        except Exception as error:  # noqa: BLE001 - what the child would answer
            return TaskOutcome("error", message=f"{type(error).__name__}: {error}")


def test_an_episode_that_raises_is_stored_as_an_error_and_the_sweep_goes_on(tmp_path, monkeypatch):
    from distributed import Client, LocalCluster

    campaign = load_campaign("smoke")
    episodes = campaign.episodes()
    broken, failing = episodes[1].identity, episodes[2].identity
    calls = []

    def fake_run(spec, episode, out_dir, video):
        calls.append((episode.identity, out_dir is not None))
        if episode.identity == broken:
            raise RuntimeError("the engine fell over")
        if out_dir is not None:
            (out_dir / "summary.json").write_text("{}")
        passed = episode.identity != failing
        return _Result({"passed": passed, "verdict": "fine" if passed else "collided", "wall_time_s": 0.1})

    monkeypatch.setattr(sweep_module, "_run", fake_run)
    monkeypatch.setattr(sweep_module, "_sandbox", _InThisProcess)  # the fake reaches the episodes (a threads cluster)
    out = tmp_path / "sweep"
    with LocalCluster(n_workers=1, threads_per_worker=1, processes=False, dashboard_address=None) as cluster:
        with Client(cluster) as client:
            report = sweep_module.sweep(campaign, out, client=client, progress=False)
    assert (report.ran, report.errors, report.done, report.passed) == (4, 1, 3, 2)
    db = results.open_db(results.db_path(out))
    try:
        stored = {row["identity"]: row for row in results.rows(db)}
        assert results.done_identities(db) == {e.identity for e in episodes} - {broken}
        assert results.export_csv(db, tmp_path / "out.csv") == 4
    finally:
        db.close()
    error = stored[broken]
    assert error["status"] == "error" and error["passed"] is None and error["summary"] is None
    assert error["verdict"] == "error: RuntimeError: the engine fell over"
    assert calls.count((broken, False)) == 1  # an episode's failure is the task's result: not retried
    # --videos failures: the failed episode ran again with outputs, into its folder; the others left none
    assert stored[failing]["artefacts"] == f"episodes/{failing[:16]}" and (out / stored[failing]["artefacts"]).is_dir()
    assert (failing, True) in calls and stored[episodes[0].identity]["artefacts"] is None
    with open(tmp_path / "out.csv", newline="") as handle:
        assert len(list(csv.DictReader(handle))) == 4

    # a resumed sweep reruns only the error, and counts its attempts
    monkeypatch.setattr(
        sweep_module, "_run", lambda spec, episode, out_dir, video: _Result({"passed": True, "verdict": "fine"})
    )
    with LocalCluster(n_workers=1, threads_per_worker=1, processes=False, dashboard_address=None) as cluster:
        with Client(cluster) as client:
            again = sweep_module.sweep(campaign, out, client=client, progress=False)
    assert (again.ran, again.skipped, again.errors, again.done) == (1, 3, 0, 4)
    assert {row[0]: row[5] for row in _episodes(out)}[broken] == 2


@pytest.mark.cluster
def test_the_local_cluster_listens_on_the_loopback_only():
    """The scheduler, the nannies, the workers and their HTTP servers: on 127.0.0.1, none on another interface."""
    client = sweep_module.make_client(2, None)
    try:
        client.wait_for_workers(2, timeout=START_WAIT_S)
        listening = _listening([psutil.Process()])
        assert client.scheduler.address.startswith("tcp://127.0.0.1:")
    finally:
        cluster = client.cluster
        client.close()
        cluster.close()
    # scheduler and its HTTP server, two nannies, two workers and their HTTP servers
    assert len(listening) >= 7 and {host for host, _ in listening} == {"127.0.0.1"}, listening
    assert all(port != 8787 for _, port in listening)  # no fixed port that a second sweep would compete for


def test_a_dashboard_needs_bokeh_and_the_local_cluster(tmp_path, capsys, monkeypatch):
    import importlib.util

    real = importlib.util.find_spec
    monkeypatch.setattr(importlib.util, "find_spec", lambda name, *a: None if name == "bokeh" else real(name, *a))
    assert main(["sweep", "smoke", "--out", str(tmp_path / "a"), "--dashboard"]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "pip install 'swerve[dashboard]'" in err
    monkeypatch.setattr(importlib.util, "find_spec", real)
    assert main(["sweep", "smoke", "--out", str(tmp_path / "b"), "--dashboard", "--scheduler", "tcp://h:1"]) == 2
    assert "a running scheduler has its own" in capsys.readouterr().err
    assert main(["sweep", "smoke", "--out", str(tmp_path / "c"), "--dashboard", "nowhere"]) == 2
    assert "host:port" in capsys.readouterr().err
    assert not (tmp_path / "a").exists() and not (tmp_path / "b").exists()


def _leftovers(folder: Path) -> list[Path]:
    episodes = folder / "episodes"
    return sorted(episodes.glob(".*")) if episodes.is_dir() else []


@pytest.mark.cluster
@pytest.mark.slow
@pytest.mark.parametrize(
    "name, when",
    [
        ("SIGINT", "start"),  # as soon as the process handles signals: while it imports, or as the cluster starts
        ("SIGTERM", "cluster-start"),  # held as the local cluster starts (the test hook)
        ("SIGTERM", "stored"),  # mid-run, after the first stored episode, workers writing their videos
        ("SIGINT", "cluster-stop"),  # held as the local cluster shuts down, every episode stored
    ],
)
def test_a_signal_at_any_point_stops_the_sweep_cleanly_and_a_rerun_finishes_it(tmp_path, name, when, handles_sigterm):
    out, held = tmp_path / "sweep", tmp_path / "held"
    command = [sys.executable, "-m", "swerve", "sweep", "smoke", "--out", str(out), "--workers", "1"]
    command += ["--videos", "all"]  # every episode writes its folder: a killed worker would leave a .partial one
    env = {**os.environ, "SWERVE_HOLD_AT": f"{when}:{held}"}
    printed, errors = tmp_path / "stdout.txt", tmp_path / "stderr.txt"
    with open(printed, "w") as stdout, open(errors, "w") as stderr:
        process = subprocess.Popen(command, stdout=stdout, stderr=stderr, text=True, env=env)
    try:
        if when == "start":
            _wait_for(lambda: handles_sigterm(process.pid), START_WAIT_S, "the signal handlers")
        elif when == "stored":
            _wait_for(lambda: _committed(out) >= 1, START_WAIT_S, "a committed row")
        else:
            _wait_for(held.is_file, SWEEP_WAIT_S, f"the sweep at {when}")
        assert process.poll() is None, errors.read_text()
        process.send_signal(getattr(signal, name))
        process.wait(timeout=SWEEP_WAIT_S)
    finally:
        if process.poll() is None:
            process.kill()
            process.wait()
    stdout, stderr = printed.read_text(), errors.read_text()
    assert process.returncode == 128 + getattr(signal, name), stderr
    last = stderr.strip().splitlines()[-1]
    assert f"sweep interrupted by {name}: " in last and "rerun the command to resume" in last, stderr
    assert "Traceback" not in stderr and "distributed." not in stderr, stderr  # no Dask traceback or warning
    assert stdout.startswith("sweep: 4 episodes: "), stdout
    stored = _committed(out)
    if when == "start":
        assert stored < 4
    elif when == "cluster-start":
        assert stored == 0 and "0 run, 0 skipped (done before), 0 errors, 4 not run" in stdout
    elif when == "cluster-stop":
        assert stored == 4 and "4 run, 0 skipped" in stdout
    assert f"{stored} episodes stored now" in last
    assert _leftovers(out) == []  # no .partial (or .old) folder of a worker killed mid-episode
    before = {row[0]: row[4] for row in _episodes(out)}

    again = subprocess.run(command, capture_output=True, text=True, timeout=SWEEP_WAIT_S)
    assert again.returncode == 0, again.stderr
    after = _episodes(out)
    identities = [row[0] for row in after]
    assert sorted(identities) == sorted(e.identity for e in load_campaign("smoke").episodes())  # each once
    assert all(row[1] == "done" for row in after)
    assert all({row[0]: row[4] for row in after}[identity] == stamp for identity, stamp in before.items())
    assert f"{4 - len(before)} run, {len(before)} skipped" in again.stdout
    assert _leftovers(out) == [] and len(list((out / "episodes").iterdir())) == 4
