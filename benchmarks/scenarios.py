"""Scenario benchmark (run by hand): real-time factor of a 10 s highway-obstacle episode.

    python benchmarks/scenarios.py           # the full run, a few minutes
    python benchmarks/scenarios.py --smoke   # every part once, 1 s episodes: checks that it runs, times nothing
    python benchmarks/scenarios.py --only start-up   # one part (start-up, highway-env or sumo); --smoke too

highway-env, 50 vehicles: our nonlinear ego through the full runner
(avoidance, metrics), without and with video; the baseline, in the same run, is
the same road, traffic and obstacle with highway-env's stock kinematic ego
stepped by env.step. Target: at most 5 % over the stock ego without video.

SUMO, 60 vehicles: the same rows on the SUMO backend; the baseline is SUMO
alone on the same network and routes, the ego replaced by an ordinary SUMO
car. Targets: the stepping loop at most 15 % over SUMO alone's, at least 20x
real time without video. Both loops are timed over `SUMO_ROUNDS` rounds of the
same seeds, in turns, best of each (a SUMO episode is short and this machine
noisy). Where the loop's time goes is shown per traffic step: SUMO's own step
inside our loop, the ego's integration, the traffic read, the monitor, the
rest (actors, trigger rule, the following law, placing the ego, the runner);
each timer adds about 1 us.

Start-up: the default `swerve run` (12 s highway-obstacle, with video, as the
README runs it) as a fresh machine's first run, in a subprocess with empty numba and design caches
(the kernels compile, the laws come from the shipped maneuver library), then
the same command warm. Target: at most 15 s for the first run. Beside each
wall time, the CPU time (user + sys) of its process tree (the run, its
warm-up helper, ffmpeg), less sensitive to a loaded machine. The trigger's
decision time (look-ups, clearance predictions, plan) is read from the
summary. Target: a few milliseconds.

Video, on both engines: the same seeds with and without video (best of
`repeats` each, run in turns), the ratio of the two, and the video's cost
per frame, (with - without) / frames, per video frame (30 fps) and per
rendered frame (one per traffic step); the time spent drawing (the engine's
`render`) and handing frames to the encoder (`VideoRecorder`) is measured
apart, the rest is waiting for ffmpeg. Target: at most 3 ms per frame.
"""

import atexit
import contextlib
import math
import os
import resource
import shutil
import tempfile
import time
from pathlib import Path
from typing import NamedTuple

import numpy as np

if "SWERVE_CACHE_DIR" not in os.environ:  # a fresh cache, removed at the end: a benchmark leaves nothing
    os.environ["SWERVE_CACHE_DIR"] = tempfile.mkdtemp(prefix="swerve-bench-")
    atexit.register(shutil.rmtree, os.environ["SWERVE_CACHE_DIR"], ignore_errors=True)

from highway_env.vehicle.kinematics import Vehicle  # noqa: E402

from swerve.scenarios import load_scenario  # noqa: E402
from swerve.scenarios.engines.highway_env import SwerveHighwayEnv  # noqa: E402
from swerve.scenarios.engines.sumo import LATERAL_RESOLUTION_M, _routes_file, build_network  # noqa: E402
from swerve.scenarios.episode.runner import run_episode  # noqa: E402
from swerve.scenarios.world.actors.static import StoppedCar  # noqa: E402
from swerve.scenarios.world.geometry import Body, lane_centre  # noqa: E402
from swerve.scenarios.world.spec import EGO_START_X_M as EGO_X0_M  # noqa: E402


class StockEgoEnv(SwerveHighwayEnv):
    """The same world with highway-env's own kinematic vehicle as the ego."""

    def _create_ego(self, spec):
        super()._create_ego(spec)
        ours = self.controlled_vehicles[0]
        stock = Vehicle(self.road, ours.position.copy(), heading=0.0, speed=ours.speed)
        self.road.vehicles[self.road.vehicles.index(ours)] = stock
        self.controlled_vehicles = [stock]

    def _is_terminated(self) -> bool:
        return False


def stock_episode(spec, seed):
    env = StockEgoEnv(config={"scenario": spec})
    env.reset(seed=seed)
    steps = int(spec.duration_s * spec.rates.traffic_hz)
    appear = int(spec.obstacle.appear_s * spec.rates.traffic_hz)
    started = time.perf_counter()
    for k in range(steps):
        if k == appear:
            x, lane_y = env.vehicle.position[0] + 55.0, lane_centre(spec.ego.lane, spec.road.lane_width_m)
            env.add_actor("actor0", StoppedCar, Body(x, lane_y, 0.0, 5.0, 2.0))
        env.step(np.zeros(2))
    elapsed = time.perf_counter() - started
    env.close()
    return elapsed


def sumo_alone(spec, seed):
    import libsumo

    routes, desired = _routes_file(spec, seed, EGO_X0_M)
    step = 1.0 / spec.rates.traffic_hz
    libsumo.start(
        [
            "sumo",
            "-n",
            str(build_network(spec)),
            "-r",
            str(routes),
            "--step-length",
            f"{step:.10g}",
            "--lateral-resolution",
            str(LATERAL_RESOLUTION_M),
            "--collision.action",
            "warn",
            "--seed",
            str(seed),
            "--eager-insert",
            "true",
            "--no-step-log",
            "true",
            "--no-warnings",
            "true",
        ]
    )
    speed = spec.ego.speed_kmh / 3.6
    libsumo.vehicle.add(
        "ego",
        "along",
        typeID="car",
        depart="now",
        departLane=str(spec.ego.lane),
        departPos=str(EGO_X0_M + 2.5),
        departSpeed=str(speed),
    )
    libsumo.simulationStep()  # the ego on the road, then the traffic (it departs one step later), as SumoEngine does
    libsumo.simulationStep()
    for vehicle, target in desired.items():
        libsumo.vehicle.setMaxSpeed(vehicle, target)
    libsumo.vehicle.setMaxSpeed("ego", speed)
    steps = int(spec.duration_s * spec.rates.traffic_hz)
    appear = int(spec.obstacle.appear_s * spec.rates.traffic_hz)
    started = time.perf_counter()
    for k in range(steps):
        if k == appear:
            front = libsumo.vehicle.getLanePosition("ego")
            libsumo.vehicle.add(
                "obstacle", "along", typeID="car", depart="now", departLane=str(spec.ego.lane), departSpeed="0"
            )
            libsumo.vehicle.setSpeedMode("obstacle", 0)
            libsumo.vehicle.moveTo("obstacle", f"road_{spec.ego.lane}", front + 55.0)
            libsumo.vehicle.setSpeed("obstacle", 0.0)
        libsumo.simulationStep()
    elapsed = time.perf_counter() - started
    libsumo.close()
    return elapsed


SUMO_ROUNDS = 3


def ours(spec, seed, video, backend="highway-env", part="wall_time_s"):
    """Wall time of the whole episode, or ("loop_time_s") of its stepping loop alone."""
    with tempfile.TemporaryDirectory() as folder:
        summary = run_episode(spec, backend, seed=seed, out_dir=Path(folder) if video else None, video=video).summary
    return summary[part]


@contextlib.contextmanager
def timed(owner, name, totals):
    """Adds the time spent in `owner.name` (a method) to totals[name] while inside."""
    original = getattr(owner, name)

    def wrapper(*args, **kwargs):
        started = time.perf_counter()
        try:
            return original(*args, **kwargs)
        finally:
            totals[name] = totals.get(name, 0.0) + time.perf_counter() - started

    setattr(owner, name, wrapper)
    try:
        yield totals
    finally:
        setattr(owner, name, original)


def sumo_loop_parts(spec, repeats):
    """Per traffic step of the best of `repeats` SUMO episodes [s]: the loop and its parts (module docstring)."""
    import libsumo

    from swerve.scenarios.drive.ego import EgoModel
    from swerve.scenarios.engines.sumo import SumoEngine
    from swerve.scenarios.episode.metrics import EpisodeMonitor

    steps = round(spec.duration_s * spec.rates.traffic_hz)
    best = None
    for seed in range(repeats):
        totals = {}
        with (
            timed(libsumo, "simulationStep", totals),  # SumoEngine looks it up on the module at each call
            timed(EgoModel, "advance", totals),
            timed(SumoEngine, "traffic", totals),
            timed(EpisodeMonitor, "observe", totals),
        ):
            loop = ours(spec, seed, False, "sumo", "loop_time_s")
        if best is None or loop < best["loop"]:
            best = {"loop": loop, **totals}
    # The two steps of SumoEngine.reset (placing the ego, then inserting the traffic) are not the loop's.
    best["simulationStep"] *= steps / (steps + 2)
    best["rest"] = best["loop"] - sum(best[name] for name in ("simulationStep", "advance", "traffic", "observe"))
    return {name: value / steps for name, value in best.items()}


def video_rows(spec, backend, repeats):
    """Best wall times without and with video over the same seeds, the drawing and hand-over times, frame counts."""
    from swerve.scenarios.engines import ENGINES
    from swerve.scenarios.episode.record import VideoRecorder

    engine, recorder = ENGINES.get(backend), VideoRecorder
    without, with_video, parts = math.inf, math.inf, {}
    for seed in range(repeats):
        without = min(without, ours(spec, seed, False, backend))
        totals = {}
        with timed(engine, "render", totals), timed(recorder, "add", totals), timed(recorder, "close", totals):
            wall = ours(spec, seed, True, backend)
        if wall < with_video:
            with_video, parts = wall, totals
    steps = round(spec.duration_s * spec.rates.traffic_hz)
    return without, with_video, parts, steps + 1, math.floor(spec.duration_s * 30 + 1e-9) + 1


def print_video_rows(name, rows):
    without, with_video, parts, rendered, video_frames = rows
    extra = with_video - without
    print(f"{name}: no video {without:6.2f} s, with video {with_video:6.2f} s, ratio {with_video / without:5.2f}")
    handing = parts.get("add", 0.0) + parts.get("close", 0.0)
    print(
        f"  video cost per video frame (30 fps, {video_frames})   {extra / video_frames * 1e3:6.2f} ms  (target <= 3)"
    )
    print(f"  video cost per rendered frame ({rendered})       {extra / rendered * 1e3:6.2f} ms")
    print(f"    drawing (engine render) per rendered frame  {parts.get('render', 0.0) / rendered * 1e3:6.2f} ms")
    print(
        f"    handing to the encoder (add, close)         {handing / rendered * 1e3:6.2f} ms"
        f"  (close alone {parts.get('close', 0.0) * 1e3:.0f} ms)"
    )


class StartUp(NamedTuple):
    """The start-up part's figures: wall and CPU times (user + sys of the process tree) [s], decision time [ms]."""

    first_s: float
    warm_s: float
    first_cpu_s: float
    warm_cpu_s: float
    decision_ms: float | None


def _children_cpu_s() -> float:
    """User + sys [s] of this process's children that have ended and been waited for (and theirs)."""
    usage = resource.getrusage(resource.RUSAGE_CHILDREN)
    return usage.ru_utime + usage.ru_stime


def start_up(smoke=False) -> StartUp:
    """The default `swerve run` (with video) as a fresh machine's first run, then warm (`StartUp`).

    `smoke`: one 3 s run with this process's caches (nothing compiles afresh), the warm figures the same run.
    """
    import json
    import subprocess
    import sys

    folder = Path(tempfile.mkdtemp(prefix="swerve-bench-start-"))
    environment = dict(os.environ)
    command = [sys.executable, "-m", "swerve", "run", "--out", str(folder / "run"), "--force"]
    if smoke:
        command += ["--set", "duration_s=3"]  # the trigger fires at about 2.5 s: its decision time is read
    else:
        environment.update(NUMBA_CACHE_DIR=str(folder / "numba"), SWERVE_CACHE_DIR=str(folder / "cache"))
    times, cpus = [], []
    try:
        for _ in range(1 if smoke else 2):
            started, cpu = time.perf_counter(), _children_cpu_s()
            subprocess.run(command, env=environment, check=True, capture_output=True)
            times.append(time.perf_counter() - started)
            cpus.append(_children_cpu_s() - cpu)
        run = folder / "run"
        if not (run / "episode.mp4").stat().st_size:
            raise RuntimeError("swerve run wrote an empty video")
        decision_ms = json.loads((run / "summary.json").read_text())["decision_time_ms"]
    finally:
        shutil.rmtree(folder, ignore_errors=True)
    return StartUp(times[0], times[-1], cpus[0], cpus[-1], decision_ms)


PARTS = ("start-up", "highway-env", "sumo")


def main(argv=None):
    import argparse

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument(
        "--smoke",
        action="store_true",
        help="run every part once with 1 s episodes (seconds, timings meaningless): checks that the benchmark runs",
    )
    parser.add_argument(
        "--only",
        choices=PARTS,
        help="run this part alone: the start-up runs, or one engine's rows (its video rows included)",
    )
    args = parser.parse_args(argv)
    smoke, parts = args.smoke, (args.only,) if args.only else PARTS
    duration_s = 1 if smoke else 10  # the episodes' length [s]
    repeats = 1 if smoke else 3  # seeds per row (best of)
    rounds = 1 if smoke else SUMO_ROUNDS

    if "start-up" in parts:
        run = start_up(smoke)
        label = "swerve run, 3 s, warm caches (smoke)" if smoke else "first swerve run, fresh caches"
        print(f"{label:40s} {run.first_s:6.2f} s  (target <= 15, with video; CPU {run.first_cpu_s:6.2f} s)")
        print(
            f"the same, warm                           {run.warm_s:6.2f} s  (ratio first / warm "
            f"{run.first_s / run.warm_s:5.2f}; CPU {run.warm_cpu_s:6.2f} s)"
        )
        decision_ms = run.decision_ms
        print(
            f"trigger decision (look-ups, predictions) {decision_ms:6.2f} ms"
            if decision_ms is not None
            else "no trigger"
        )
        if len(parts) > 1:
            print()
    highway_video = sumo_rows = None
    if "highway-env" in parts:
        highway_video = highway_env_rows(duration_s, repeats)
    if "sumo" in parts:
        sumo_rows = sumo_part(duration_s, repeats, rounds)
    if highway_video is not None or sumo_rows is not None:
        print()
    if highway_video is not None:
        print_video_rows("video on highway-env", highway_video)
    if sumo_rows is not None:
        print_video_rows("video on SUMO", sumo_rows)
    if smoke:
        print(f"\nsmoke run: {'every part' if args.only is None else args.only} ran; its timings mean nothing")


def highway_env_rows(duration_s, repeats):
    """The highway-env rows (stock ego, ours without and with video), printed; returns its video rows."""
    spec = load_scenario("highway-obstacle", ["traffic.vehicles=50", f"duration_s={duration_s}"])
    ours(spec, 0, False)  # compile and fill the design cache
    stock_episode(spec, 0)
    stock = min(stock_episode(spec, s) for s in range(repeats))
    no_video = min(ours(spec, s, False) for s in range(repeats))
    ours(spec, 0, True)  # first video: fonts, encoder binary
    highway_video = video_rows(spec, "highway-env", repeats)
    with_video = highway_video[1]
    duration = spec.duration_s
    print(f"stock kinematic ego, env.step          {stock:6.2f} s  ({duration / stock:5.1f}x real time)")
    print(f"nonlinear ego + runner, no video       {no_video:6.2f} s  ({duration / no_video:5.1f}x real time)")
    print(f"nonlinear ego + runner, with video     {with_video:6.2f} s  ({duration / with_video:5.1f}x real time)")
    print(f"ratio ours / stock without video       {no_video / stock:6.3f}  (target <= 1.05)")
    return highway_video


def sumo_part(duration_s, repeats, rounds):
    """The SUMO rows (SUMO alone, ours, the loop's parts per traffic step), printed; returns its video rows."""
    spec = load_scenario("highway-obstacle", ["traffic.vehicles=60", f"duration_s={duration_s}"])
    ours(spec, 0, False, "sumo")
    alone = sumo_loop = math.inf
    for _ in range(rounds):  # in turns, so that both see the same spells of a busy machine
        for s in range(repeats):
            alone = min(alone, sumo_alone(spec, s))
            sumo_loop = min(sumo_loop, ours(spec, s, False, "sumo", "loop_time_s"))
    sumo_no_video = min(ours(spec, s, False, "sumo") for s in range(repeats))
    parts = sumo_loop_parts(spec, repeats)
    sumo_rows = video_rows(spec, "sumo", repeats)
    sumo_video = sumo_rows[1]
    duration = spec.duration_s
    print(f"SUMO alone, ordinary car as ego        {alone:6.2f} s  ({duration / alone:5.1f}x real time)")
    print(
        f"SUMO + nonlinear ego + runner          {sumo_no_video:6.2f} s  "
        f"({duration / sumo_no_video:5.1f}x real time; target >= 20x)"
    )
    print(f"  of which the stepping loop           {sumo_loop:6.2f} s  (the rest: start-up, designs from cache)")
    print(f"SUMO + nonlinear ego, with video       {sumo_video:6.2f} s  ({duration / sumo_video:5.1f}x real time)")
    print(f"ratio ours / SUMO alone, loops only    {sumo_loop / alone:6.3f}  (target <= 1.15)")
    steps = round(spec.duration_s * spec.rates.traffic_hz)
    print(
        f"  per traffic step: SUMO alone {alone / steps * 1e3:.3f} ms, our loop {parts['loop'] * 1e3:.3f} ms"
        " (the best timed episode):"
    )
    for name, label in (
        ("simulationStep", "SUMO's step inside our loop"),
        ("advance", f"ego integration ({spec.rates.integration_hz // spec.rates.traffic_hz} RK4 steps)"),
        ("traffic", "traffic read (context subscription)"),
        ("observe", "monitor (collision, clearances)"),
        ("rest", "the rest (actors, trigger, following, runner)"),
    ):
        print(f"    {label:48s} {parts[name] * 1e3:6.3f} ms")
    return sumo_rows


if __name__ == "__main__":
    main()
