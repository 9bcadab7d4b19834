"""Benchmark of `swerve sweep` (run by hand, not by the tests): scaling over workers and the sweep's overhead.

    python benchmarks/sweep.py [--speeds 8] [--skip-shell] [--smoke]

One small campaign (highway-obstacle on highway-env, LPV, seed 0, `--speeds`
entry speeds x 2 obstacle distances), no videos. Measured, wall clock:

- the whole sweep with 1 and with 2 local workers (cluster start included):
  the throughput ratio, target >= 1.7 (on 2 cores the client shares them);
- the same episodes run one after another in one process with `run_episode`
  (no Dask, no SQLite, no feasibility): the sweep's own overhead, target <= 5 %;
- the same episodes as separate `swerve run --no-video` commands, each paying
  the start of a process (imports, kernels, library): what a shell loop costs.

`--memory N` measures instead one worker's memory over a sweep of N episodes
(highway-obstacle, seeds 0 to N-1, 3 s each): the resident memory of the Dask
worker process and of the sandbox child it runs the episodes in
(`swerve.scenarios.suite.sandbox`, replaced every `RECYCLE_AFTER` episodes),
sampled twice a second, printed every N/10 episodes, and the growth of each
as a least-squares slope [MB/episode]: the worker's after its first 50
episodes, the sandbox's within each of its lives; target <= 0.1 MB/episode
over 500.

`--smoke` runs every part at tiny sizes (one episode of 4 s) in seconds and
asserts nothing about time: it is CI's check that this script still runs.
"""

from __future__ import annotations

import argparse
import os
import sqlite3
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from swerve.scenarios.suite.campaign import load_campaign
from swerve.scenarios.suite.sweep import replay_command, sweep


def campaign_file(folder: Path, speeds: int, duration_s: float | None = None, distances=(50, 70)) -> Path:
    values, gaps = ", ".join(str(50 + 5 * k) for k in range(speeds)), ", ".join(map(str, distances))
    path = folder / "bench.toml"
    path.write_text(
        'name = "bench"\nscenarios = ["highway-obstacle"]\nengines = ["highway-env"]\ncontrollers = ["lpv"]\n'
        f'seeds = [0]\n[axes]\n"ego.speed_kmh" = [{values}]\n"obstacle.distance_m" = [{gaps}]\n'
        + (f'"duration_s" = [{duration_s:g}]\n' if duration_s is not None else "")
    )
    return path


def timed_sweep(campaign, folder: Path, workers: int) -> float:
    start = time.perf_counter()
    report = sweep(campaign, folder, workers=workers, videos="none", progress=False)
    elapsed = time.perf_counter() - start
    assert report.ran == report.episodes and report.errors == 0, report
    return elapsed


def cluster_start(workers: int) -> float:
    """Seconds to start and stop a LocalCluster of `workers` processes and its client (no task)."""
    from swerve.scenarios.suite.sweep import make_client

    start = time.perf_counter()
    client = make_client(workers, None)
    client.wait_for_workers(workers)
    cluster = client.cluster
    client.close()
    cluster.close()
    return time.perf_counter() - start


def task_seconds(folder: Path) -> float:
    """The sum of the episodes' task times (in the workers) stored by a sweep in `folder`."""
    db = sqlite3.connect(folder / "results.sqlite")
    try:
        return db.execute("SELECT SUM(wall_time_s) FROM episodes").fetchone()[0]
    finally:
        db.close()


def sequential(campaign) -> float:
    """The episodes in a fresh process, one after another with run_episode.

    Timed as the sweep is: from the loaded campaign (its expansion, the runner's imports and the first
    episode's kernel and library loading included), not the interpreter's start.
    """
    code = (
        "import sys, time\n"
        "from threadpoolctl import threadpool_limits\n"
        "from swerve.scenarios.suite.campaign import load_campaign\n"
        "threadpool_limits(1)\n"
        "campaign = load_campaign(sys.argv[1])\n"
        "start = time.perf_counter()\n"
        "from swerve.scenarios.episode.runner import run_episode\n"
        "episodes = campaign.episodes()\n"
        "for e in episodes:\n"
        "    run_episode(e.spec(), e.engine, seed=e.seed, out_dir=None, video=False, overrides=e.overrides)\n"
        "print(time.perf_counter() - start)\n"
    )
    done = subprocess.run([sys.executable, "-c", code, str(campaign.path)], capture_output=True, text=True, check=True)
    return float(done.stdout.strip().splitlines()[-1])


def shell_loop(campaign, folder: Path) -> float:
    start = time.perf_counter()
    for k, episode in enumerate(campaign.episodes()):
        words = replay_command(episode).split()  # no quoting needed for these overrides
        words[0:1] = [sys.executable, "-m", "swerve"]
        subprocess.run(
            [*words, "--no-video", "--out", str(folder / f"run-{k}")],
            check=True,
            stdout=subprocess.DEVNULL,
            stderr=subprocess.DEVNULL,
        )
    return time.perf_counter() - start


def _rss_mb(process) -> float:
    try:
        return process.memory_info().rss / 2**20
    except Exception:  # noqa: BLE001 - a child that was just replaced
        return float("nan")


def worker_memory(folder: Path, episodes: int) -> None:
    """One worker's memory over a sweep of `episodes` episodes (module docstring): printed."""
    import threading

    import numpy as np
    import psutil

    from swerve.scenarios.suite.sandbox import RECYCLE_AFTER
    from swerve.scenarios.suite.sweep import make_client

    path = folder / "memory.toml"
    path.write_text(
        'name = "memory"\nscenarios = ["highway-obstacle"]\nengines = ["highway-env"]\ncontrollers = ["lpv"]\n'
        f'seeds = "0-{episodes - 1}"\n[axes]\n"duration_s" = [3.0]\n'
    )
    campaign = load_campaign(path)
    out = folder / "memory"
    client = make_client(1, None)
    try:
        (pid,) = client.run(os.getpid).values()
        worker = psutil.Process(pid)
        samples, done = [], threading.Event()

        def sample():
            database = out / "results.sqlite"
            while not done.wait(0.5):
                try:
                    db = sqlite3.connect(f"file:{database}?mode=ro", uri=True)
                    stored = db.execute("SELECT COUNT(*) FROM episodes").fetchone()[0]
                    db.close()
                except sqlite3.Error:
                    continue
                children = worker.children(recursive=True)
                samples.append((stored, _rss_mb(worker), sum(_rss_mb(child) for child in children)))

        sampler = threading.Thread(target=sample, daemon=True)
        sampler.start()
        start = time.perf_counter()
        report = sweep(campaign, out, videos="none", progress=False, client=client)
        elapsed = time.perf_counter() - start
        done.set()
        sampler.join()
    finally:
        cluster = client.cluster
        client.close()
        if cluster is not None:
            cluster.close()
    print(f"{report.line()} in {elapsed:.0f} s; the sandbox is replaced every {RECYCLE_AFTER} episodes")
    print("episodes stored | worker RSS [MB] | sandbox RSS [MB] | both [MB]")
    step = max(1, episodes // 10)
    shown = set()
    for stored, worker_mb, sandbox_mb in samples:
        mark = stored // step
        if mark not in shown and stored:
            shown.add(mark)
            print(f"{stored:15d} | {worker_mb:15.1f} | {sandbox_mb:16.1f} | {worker_mb + sandbox_mb:9.1f}")
    data = np.array([s for s in samples if s[0] >= min(50, episodes // 2) and np.isfinite(s[2])])
    if len(data) >= 3:
        slope = np.polyfit(data[:, 0], data[:, 1], 1)[0]
        print(f"growth, worker: {slope:+.3f} MB/episode (target <= 0.1)")
    # the sandbox's growth within each of its lives (its first 20 episodes aside: start-up and first loads)
    lives = {}
    for stored, _, sandbox_mb in samples:
        if np.isfinite(sandbox_mb) and stored % RECYCLE_AFTER >= min(20, episodes // 2):
            lives.setdefault(stored // RECYCLE_AFTER, []).append((stored, sandbox_mb))
    slopes = [np.polyfit(*np.array(life).T, 1)[0] for life in lives.values() if len({s for s, _ in life}) >= 3]
    if slopes:
        print(
            f"growth, sandbox, within each of its {len(slopes)} lives: at most {max(slopes):+.3f} MB/episode "
            "(target <= 0.1)"
        )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument(
        "--speeds", type=int, default=8, help="entry speeds: the campaign has twice as many episodes (8)"
    )
    parser.add_argument("--skip-shell", action="store_true", help="skip the swerve run loop (the slowest part)")
    parser.add_argument("--smoke", action="store_true", help="every part at tiny sizes, in seconds (CI)")
    parser.add_argument("--memory", type=int, metavar="N", help="measure one worker's memory over N episodes instead")
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp)
        if args.memory is not None or args.smoke:
            worker_memory(folder, 3 if args.smoke else args.memory)
            if not args.smoke:
                return
        if args.smoke:
            args.skip_shell = False
        if args.smoke:
            print("smoke: tiny sizes (one episode of 4 s), the figures mean nothing")
            campaign = load_campaign(campaign_file(folder, 1, 4.0, distances=(50,)))
        else:
            campaign = load_campaign(campaign_file(folder, args.speeds))
        n = campaign.count
        print(f"campaign: {n} episodes of highway-obstacle on highway-env; {os.cpu_count()} cores", flush=True)
        one = timed_sweep(campaign, folder / "w1", 1)
        two = timed_sweep(campaign, folder / "w2", 2)
        print(f"sweep, 1 worker : {one:7.2f} s ({one / n:.2f} s/episode)")
        print(f"sweep, 2 workers: {two:7.2f} s ({two / n:.2f} s/episode)")
        print(f"throughput ratio 2 vs 1 workers: {one / two:.2f} (target >= 1.7)", flush=True)
        alone = sequential(campaign)
        print(
            f"run_episode loop in one process: {alone:7.2f} s; sweep (1 worker) overhead over it: "
            f"{100 * (one / alone - 1):+.1f} % (target <= 5 %)",
            flush=True,
        )
        startup = cluster_start(1)
        tasks = task_seconds(folder / "w1")
        print(
            f"  of which: cluster start and stop {startup:.2f} s; the tasks themselves {tasks:.2f} s "
            f"(episode + feasibility, in the worker); the rest (scheduling, transfer, SQLite commits) "
            f"{one - startup - tasks:.2f} s = {1e3 * (one - startup - tasks) / n:.0f} ms/episode"
        )
        print(
            f"  sweep overhead over the run_episode loop without the cluster start: "
            f"{100 * ((one - startup) / alone - 1):+.1f} %",
            flush=True,
        )
        if not args.skip_shell:
            loop = shell_loop(campaign, folder)
            print(
                f"swerve run --no-video, one command per episode: {loop:7.2f} s; sweep (1 worker) over it: "
                f"{100 * (one / loop - 1):+.1f} % ({loop / n - one / n:+.2f} s/episode saved)"
            )


if __name__ == "__main__":
    main()
