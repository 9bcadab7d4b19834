"""Scenario benchmark (run by hand): real-time factor of a 10 s highway-obstacle episode.

    python benchmarks/scenarios.py

highway-env, 50 vehicles: our nonlinear ego through the full runner
(avoidance, metrics), without and with video; the baseline, in the same run, is
the same road, traffic and obstacle with highway-env's stock kinematic ego
stepped by env.step. Target: at most 15 % over the stock ego without video.

SUMO, 60 vehicles: the same rows on the SUMO backend; the baseline is SUMO
alone on the same network and routes, the ego replaced by an ordinary SUMO
car. Targets: at most 10 % over SUMO alone, at least 20x real time without video.
"""

import os
import tempfile
import time
from pathlib import Path

import numpy as np

os.environ.setdefault("SWERVE_CACHE_DIR", tempfile.mkdtemp(prefix="swerve-bench-"))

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


def main():
    spec = load_scenario("highway-obstacle", OVERRIDES)
    ours(spec, 0, False)  # compile and fill the design cache
    stock_episode(spec, 0)
    repeats = 3
    stock = min(stock_episode(spec, s) for s in range(repeats))
    no_video = min(ours(spec, s, False) for s in range(repeats))
    with_video = ours(spec, 0, True)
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
    sumo_video = ours(spec, 0, True, "sumo")
    print(f"SUMO alone, ordinary car as ego        {alone:6.2f} s  ({duration / alone:5.1f}x real time)")
    print(f"SUMO + nonlinear ego + runner          {sumo_no_video:6.2f} s  ({duration / sumo_no_video:5.1f}x real time; target >= 20x)")
    print(f"  of which the stepping loop           {sumo_loop:6.2f} s  (the rest: start-up, designs from cache)")
    print(f"SUMO + nonlinear ego, with video       {sumo_video:6.2f} s  ({duration / sumo_video:5.1f}x real time)")
    print(f"ratio ours / SUMO alone, loops only    {sumo_loop / alone:6.3f}  (target <= 1.10)")


if __name__ == "__main__":
    main()
