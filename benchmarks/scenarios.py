"""Scenario benchmark (run by hand): real-time factor of a 10 s highway-obstacle episode, 50 vehicles.

    python benchmarks/scenarios.py

Rows: our nonlinear ego through the full runner (avoidance, metrics), without
and with video; and, as the baseline in the same run, the same road, traffic
and obstacle with highway-env's stock kinematic ego stepped by env.step.
Target: our ego costs at most 15 % over the stock ego without video.
"""

import os
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
os.environ.setdefault("SWERVE_CACHE_DIR", tempfile.mkdtemp(prefix="swerve-bench-"))

from highway_env.vehicle.kinematics import Vehicle  # noqa: E402

from scenarios.highway import SwerveHighwayEnv  # noqa: E402
from scenarios.runner import run_episode  # noqa: E402
from scenarios.spec import load_scenario  # noqa: E402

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
            env.add_obstacle(env.vehicle.position[0] + 55.0, spec.ego.lane, "stopped-car")
        env.step(np.zeros(2))
    elapsed = time.perf_counter() - started
    env.close()
    return elapsed


def ours(spec, seed, video):
    with tempfile.TemporaryDirectory() as folder:
        summary = run_episode(spec, seed=seed, out_dir=Path(folder) if video else None, video=video).summary
    return summary["wall_time_s"]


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


if __name__ == "__main__":
    main()
