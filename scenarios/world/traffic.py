"""Where the traffic starts: one layout from the spec and the seed, used by every backend.

Vehicles are spread over a window around the ego (a third behind, two thirds
ahead) whose length grows with their number and falls with `traffic.density`,
at least 20 m apart within a lane; the ego's lane is kept clear from 15 m
behind to `clear_ahead_m` ahead, and so is `free_lane` (from 60 m behind);
`beside` puts one car alongside the ego at its speed. Target speeds are uniform
in [speed_min_kmh, speed_max_kmh].
"""

from __future__ import annotations

import dataclasses

import numpy as np

from swerve.scenarios.world.spec import ScenarioSpec

MIN_SPACING_M = 20.0
SPAN_PER_VEHICLE_M = 45.0


@dataclasses.dataclass(frozen=True)
class Spawn:
    """A traffic vehicle's start: centre x along the road [m], lane (0 = rightmost), speed [m/s]."""

    x: float
    lane: int
    speed: float


def layout(spec: ScenarioSpec, seed: int, ego_x: float) -> list[Spawn]:
    t = spec.traffic
    rng = np.random.default_rng(seed)
    span = max(t.vehicles / spec.road.lanes, 1.0) * SPAN_PER_VEHICLE_M / t.density
    ego_lane = spec.ego.lane
    occupied = {lane: [] for lane in range(spec.road.lanes)}
    occupied[ego_lane].append(ego_x)
    spawns = []
    if t.beside != "none":
        lane = ego_lane + (1 if t.beside == "left" else -1)
        if 0 <= lane < spec.road.lanes:
            spawns.append(Spawn(ego_x, lane, spec.ego.speed_kmh / 3.6))
            occupied[lane].append(ego_x)
    free = None if t.free_lane == "none" else ego_lane + (1 if t.free_lane == "left" else -1)
    placed = attempts = 0
    while placed < t.vehicles and attempts < 50 * max(t.vehicles, 1):
        attempts += 1
        lane = int(rng.integers(spec.road.lanes))
        x = ego_x + rng.uniform(-span / 3, 2 * span / 3)
        if lane == ego_lane and -15.0 < x - ego_x < t.clear_ahead_m:
            continue
        if lane == free and -60.0 < x - ego_x < t.clear_ahead_m:
            continue
        if x < 10.0 or any(abs(x - other) < MIN_SPACING_M for other in occupied[lane]):
            continue
        speed = rng.uniform(t.speed_min_kmh, t.speed_max_kmh) / 3.6
        spawns.append(Spawn(float(x), lane, float(speed)))
        occupied[lane].append(x)
        placed += 1
    return spawns
