"""Scenario benchmark (run by hand): real-time factor of a 10 s highway-obstacle episode.

    python benchmarks/scenarios.py

highway-env, 50 vehicles: our nonlinear ego through the full runner
(avoidance, metrics), without and with video; the baseline, in the same run, is
the same road, traffic and obstacle with highway-env's stock kinematic ego
stepped by env.step. Target: at most 15 % over the stock ego without video.

SUMO, 60 vehicles: the same rows on the SUMO backend; the baseline is SUMO
alone on the same network and routes, the ego replaced by an ordinary SUMO
car. Targets: at most 10 % over SUMO alone, at least 20x real time without video.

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
import shutil
import tempfile
import time
from pathlib import Path

import numpy as np

if "SWERVE_CACHE_DIR" not in os.environ:  # a fresh cache, removed at the end: a benchmark leaves nothing
    os.environ["SWERVE_CACHE_DIR"] = tempfile.mkdtemp(prefix="swerve-bench-")
    atexit.register(shutil.rmtree, os.environ["SWERVE_CACHE_DIR"], ignore_errors=True)

from highway_env.vehicle.kinematics import Vehicle  # noqa: E402

from swerve.scenarios.engines.highway_env import SwerveHighwayEnv  # noqa: E402
from swerve.scenarios.geometry import Body, lane_centre  # noqa: E402
from swerve.scenarios.spec import EGO_START_X_M as EGO_X0_M  # noqa: E402
from swerve.scenarios.engines.sumo import LATERAL_RESOLUTION_M, _routes_file, build_network  # noqa: E402
from swerve.scenarios.runner import run_episode  # noqa: E402
from swerve.scenarios import load_scenario  # noqa: E402

OVERRIDES = ["traffic.vehicles=50", "duration_s=10"]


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
            env.add_actor("actor0", "stopped-car", Body(x, lane_y, 0.0, 5.0, 2.0))
        env.step(np.zeros(2))
    elapsed = time.perf_counter() - started
    env.close()
    return elapsed


def sumo_alone(spec, seed):
    import libsumo

    routes, desired = _routes_file(spec, seed, EGO_X0_M)
    step = 1.0 / spec.rates.traffic_hz
    libsumo.start(
        ["sumo", "-n", str(build_network(spec)), "-r", str(routes), "--step-length", f"{step:.10g}",
         "--lateral-resolution", str(LATERAL_RESOLUTION_M), "--collision.action", "warn", "--seed", str(seed),
         "--eager-insert", "true", "--no-step-log", "true", "--no-warnings", "true"]
    )  # fmt: skip
    speed = spec.ego.speed_kmh / 3.6
    libsumo.vehicle.add("ego", "along", typeID="car", depart="now", departLane=str(spec.ego.lane),
                        departPos=str(EGO_X0_M + 2.5), departSpeed=str(speed))  # fmt: skip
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
            libsumo.vehicle.add("obstacle", "along", typeID="car", depart="now", departLane=str(spec.ego.lane), departSpeed="0")
            libsumo.vehicle.setSpeedMode("obstacle", 0)
            libsumo.vehicle.moveTo("obstacle", f"road_{spec.ego.lane}", front + 55.0)
            libsumo.vehicle.setSpeed("obstacle", 0.0)
        libsumo.simulationStep()
    elapsed = time.perf_counter() - started
    libsumo.close()
    return elapsed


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


def video_rows(spec, backend, repeats):
    """Best wall times without and with video over the same seeds, the drawing and hand-over times, frame counts."""
    from swerve.scenarios import runner
    from swerve.scenarios.engines import ENGINES

    engine, recorder = ENGINES.get(backend), runner.VideoRecorder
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
    print(f"  video cost per video frame (30 fps, {video_frames})   {extra / video_frames * 1e3:6.2f} ms  (target <= 3)")
    print(f"  video cost per rendered frame ({rendered})       {extra / rendered * 1e3:6.2f} ms")
    print(f"    drawing (engine render) per rendered frame  {parts.get('render', 0.0) / rendered * 1e3:6.2f} ms")
    print(f"    handing to the encoder (add, close)         {handing / rendered * 1e3:6.2f} ms"
          f"  (close alone {parts.get('close', 0.0) * 1e3:.0f} ms)")  # fmt: skip


def main():
    spec = load_scenario("highway-obstacle", OVERRIDES)
    ours(spec, 0, False)  # compile and fill the design cache
    stock_episode(spec, 0)
    repeats = 3
    stock = min(stock_episode(spec, s) for s in range(repeats))
    no_video = min(ours(spec, s, False) for s in range(repeats))
    ours(spec, 0, True)  # first video: fonts, encoder binary
    highway_video = video_rows(spec, "highway-env", repeats)
    with_video = highway_video[1]
    duration = spec.duration_s
    print(f"stock kinematic ego, env.step          {stock:6.2f} s  ({duration / stock:5.1f}x real time)")
    print(f"nonlinear ego + runner, no video       {no_video:6.2f} s  ({duration / no_video:5.1f}x real time)")
    print(f"nonlinear ego + runner, with video     {with_video:6.2f} s  ({duration / with_video:5.1f}x real time)")
    print(f"ratio ours / stock without video       {no_video / stock:6.3f}  (target <= 1.15)")

    spec = load_scenario("highway-obstacle", ["traffic.vehicles=60", "duration_s=10"])
    ours(spec, 0, False, "sumo")
    alone = min(sumo_alone(spec, s) for s in range(repeats))
    sumo_no_video = min(ours(spec, s, False, "sumo") for s in range(repeats))
    sumo_loop = min(ours(spec, s, False, "sumo", "loop_time_s") for s in range(repeats))
    sumo_rows = video_rows(spec, "sumo", repeats)
    sumo_video = sumo_rows[1]
    print(f"SUMO alone, ordinary car as ego        {alone:6.2f} s  ({duration / alone:5.1f}x real time)")
    print(f"SUMO + nonlinear ego + runner          {sumo_no_video:6.2f} s  ({duration / sumo_no_video:5.1f}x real time; target >= 20x)")
    print(f"  of which the stepping loop           {sumo_loop:6.2f} s  (the rest: start-up, designs from cache)")
    print(f"SUMO + nonlinear ego, with video       {sumo_video:6.2f} s  ({duration / sumo_video:5.1f}x real time)")
    print(f"ratio ours / SUMO alone, loops only    {sumo_loop / alone:6.3f}  (target <= 1.10)")
    print()
    print_video_rows("video on highway-env", highway_video)
    print_video_rows("video on SUMO", sumo_rows)


if __name__ == "__main__":
    main()
