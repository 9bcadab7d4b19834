"""The SUMO backend (libsumo): SUMO's car-following and sublane traffic around our nonlinear ego.

Network: one straight edge of `road.lanes` lanes built by the `netconvert` of the
eclipse-sumo wheel with spreadType "center", so lane i's centre is at
y = (i - (n - 1)/2) w with lane 0 the rightmost, as in the spec: road frame ->
SUMO is x = x, y_sumo = y - n w / 2. SUMO angles are navigational (degrees
clockwise from north): angle = 90 - deg(psi). Positions to and from SUMO are
front bumpers. Generated files are cached by a hash of what determines them.

Options that matter (engines.md): the sublane model (`--lateral-resolution`),
so that SUMO cars keep clear of an ego straddling two lanes, and
`--collision.action warn`, without which collisions with a vehicle moved by
moveToXY are never reported. libsumo runs one simulation per process: `reset`
closes any previous one first.
"""

from __future__ import annotations

import hashlib
import math
import os
import subprocess
import tempfile
from pathlib import Path

import numpy as np
import pygame

from control.cache import cache_dir

from .avoidance import lane_centre
from .backend import BackendError, Other, Overlay, polygons_overlap
from .ego import EgoModel, body_centre_offset, body_corners
from .recording import draw_overlay
from .spec import ScenarioSpec
from .traffic import layout

EGO_ID, OBSTACLE_ID = "ego", "obstacle"
CAR_LENGTH_M, CAR_WIDTH_M = 5.0, 2.0
LATERAL_RESOLUTION_M = 0.8


class SumoError(BackendError):
    """SUMO refused something; the message is one line."""


def _write_atomic(path: Path, text: str) -> None:
    handle, temporary = tempfile.mkstemp(dir=path.parent, suffix=".tmp")
    with os.fdopen(handle, "w") as stream:
        stream.write(text)
    os.replace(temporary, path)


def build_network(spec: ScenarioSpec) -> Path:
    """The .net.xml of the spec's road, from the cache or built with netconvert."""
    import sumolib

    road = spec.road
    key = hashlib.sha256(f"net-v1-{road.lanes}-{road.lane_width_m}-{road.length_m}".encode()).hexdigest()[:16]
    folder = cache_dir() / "sumo"
    folder.mkdir(parents=True, exist_ok=True)
    network = folder / f"road-{key}.net.xml"
    if network.exists():
        return network
    nodes, edges = folder / f"road-{key}.nod.xml", folder / f"road-{key}.edg.xml"
    _write_atomic(
        nodes,
        f'<nodes>\n  <node id="start" x="0" y="0"/>\n  <node id="end" x="{road.length_m}" y="0"/>\n</nodes>\n',
    )
    _write_atomic(
        edges,
        f'<edges>\n  <edge id="road" from="start" to="end" numLanes="{road.lanes}" width="{road.lane_width_m}" '
        f'speed="40" spreadType="center"/>\n</edges>\n',
    )
    partial = folder / f"road-{key}.{os.getpid()}.net.xml"
    command = [
        sumolib.checkBinary("netconvert"),
        "--node-files", str(nodes), "--edge-files", str(edges),
        "--no-turnarounds", "true", "--output-file", str(partial), "--no-warnings", "true",
    ]  # fmt: skip
    done = subprocess.run(command, capture_output=True, text=True)
    if done.returncode != 0:
        raise SumoError(f"netconvert failed: {done.stderr.strip().splitlines()[-1] if done.stderr else done.returncode}")
    os.replace(partial, network)
    return network


def _routes_file(spec: ScenarioSpec, seed: int, ego_x: float) -> tuple[Path, dict]:
    """Vehicle types and the traffic of `scenarios.traffic.layout`, all departing at t = 0.

    Each car departs at its place with the largest speed SUMO deems safe there
    ("max"), so that none waits for insertion; its desired speed is the layout's.
    Returns the file and {vehicle id: desired speed [m/s]}.
    """
    spawns = sorted(layout(spec, seed, ego_x), key=lambda s: -s.x)  # downstream first: none blocks the next
    lines = [
        "<routes>",
        f'  <vType id="car" length="{CAR_LENGTH_M}" width="{CAR_WIDTH_M}" minGap="2.5" latAlignment="center"/>',
        '  <route id="along" edges="road"/>',
    ]
    for i, spawn in enumerate(spawns):
        lines.append(
            f'  <vehicle id="car{i}" type="car" route="along" depart="0" departLane="{spawn.lane}" '
            f'departPos="{spawn.x + CAR_LENGTH_M / 2:.3f}" departSpeed="max"/>'
        )
    lines.append("</routes>")
    text = "\n".join(lines) + "\n"
    folder = cache_dir() / "sumo"
    path = folder / f"routes-{hashlib.sha256(text.encode()).hexdigest()[:16]}.rou.xml"
    if not path.exists():
        _write_atomic(path, text)
    return path, {f"car{i}": spawn.speed for i, spawn in enumerate(spawns)}


class SumoBackend:
    """`scenarios.backend.Backend` on SUMO through libsumo."""

    name = "sumo"

    def __init__(self, render: bool = False):
        self.render_enabled = render
        self._running = False

    def reset(self, spec: ScenarioSpec, seed: int, ego: EgoModel) -> None:
        import libsumo

        self.close()
        self.traci = libsumo
        self.spec, self.ego = spec, ego
        self.offset_y = spec.road.lanes * spec.road.lane_width_m / 2
        self.centre_offset = body_centre_offset(ego.params)
        network = build_network(spec)
        routes, desired = _routes_file(spec, seed, float(ego.state[5]))
        step = 1.0 / spec.rates.traffic_hz
        options = [
            "-n", str(network), "-r", str(routes),
            "--step-length", f"{step:.10g}", "--lateral-resolution", str(LATERAL_RESOLUTION_M),
            "--collision.action", "warn", "--collision.mingap-factor", "0", "--collision.check-junctions", "true",
            "--seed", str(seed), "--eager-insert", "true", "--no-step-log", "true", "--no-warnings", "true", "--duration-log.disable", "true",
        ]  # fmt: skip
        try:
            libsumo.start(["sumo", *options])
        except Exception as error:  # libsumo raises its own TraCIException
            raise SumoError(f"SUMO did not start: {error}") from None
        self._running = True
        self._hit = None
        self._obstacles: list[Other] = []
        try:
            self._insert(spec, ego, desired)
        except libsumo.TraCIException as error:
            raise SumoError(f"SUMO refused the set-up: {error}") from None

    def _insert(self, spec, ego, desired) -> None:
        libsumo = self.traci
        libsumo.vehicletype.copy("car", "egoType")
        libsumo.vehicletype.setLength("egoType", ego.params.length)
        libsumo.vehicletype.setWidth("egoType", ego.params.width)
        libsumo.vehicle.add(EGO_ID, "along", typeID="egoType", depart="now", departLane=str(spec.ego.lane))
        libsumo.vehicle.setSpeedMode(EGO_ID, 0)
        libsumo.vehicle.setLaneChangeMode(EGO_ID, 0)
        self._place_ego()
        libsumo.simulationStep()  # inserts the traffic and the ego
        missing = set(desired) - set(libsumo.vehicle.getIDList())
        if missing:
            raise SumoError(f"SUMO could not insert {len(missing)} of {len(desired)} traffic vehicles")
        for vehicle, speed in desired.items():
            libsumo.vehicle.setMaxSpeed(vehicle, speed)
        self._place_ego()

    def _front(self, x, y, psi):
        return x + (self.ego.params.length / 2 - self.centre_offset) * math.cos(psi), y + (
            self.ego.params.length / 2 - self.centre_offset
        ) * math.sin(psi)

    def _place_ego(self) -> None:
        v, _, _, _, _, x, y, psi = self.ego.state
        front_x, front_y = self._front(x, y, psi)
        angle = 90.0 - math.degrees(psi)
        self.traci.vehicle.moveToXY(EGO_ID, "", -1, front_x, front_y - self.offset_y, angle, keepRoute=2)
        self.traci.vehicle.setSpeed(EGO_ID, max(float(v), 0.0))

    def add_obstacle(self, x: float, lane: int, kind: str) -> Other:
        try:
            return self._add_obstacle(x, lane, kind)
        except self.traci.TraCIException as error:
            raise SumoError(f"SUMO refused the obstacle: {error}") from None

    def _add_obstacle(self, x: float, lane: int, kind: str) -> Other:
        libsumo = self.traci
        length, width = (2.0, 2.0) if kind == "debris" else (CAR_LENGTH_M, CAR_WIDTH_M)
        type_id = f"{kind}Type"
        if type_id not in libsumo.vehicletype.getIDList():
            libsumo.vehicletype.copy("car", type_id)
            libsumo.vehicletype.setLength(type_id, length)
            libsumo.vehicletype.setWidth(type_id, width)
        name = f"{OBSTACLE_ID}{len(self._obstacles)}"
        libsumo.vehicle.add(name, "along", typeID=type_id, depart="now", departLane=str(lane), departSpeed="0")
        libsumo.vehicle.setSpeedMode(name, 0)
        libsumo.vehicle.setLaneChangeMode(name, 0)
        libsumo.vehicle.moveTo(name, f"road_{lane}", x + length / 2)
        libsumo.vehicle.setSpeed(name, 0.0)
        obstacle = Other(x, lane_centre(lane, self.spec), 0.0, length, width)
        self._obstacles.append(obstacle)
        return obstacle

    def step(self) -> None:
        self.ego.advance(self.spec.rates.integration_hz // self.spec.rates.traffic_hz)
        self._place_ego()
        try:
            self.traci.simulationStep()
        except self.traci.TraCIException as error:
            raise SumoError(f"SUMO step failed: {error}") from None
        if self._hit is None:
            self._hit = self._check_collision()

    def _body(self, vehicle) -> Other:
        libsumo = self.traci
        front_x, front_y = libsumo.vehicle.getPosition(vehicle)
        psi = math.radians(90.0 - libsumo.vehicle.getAngle(vehicle))
        length, width = libsumo.vehicle.getLength(vehicle), libsumo.vehicle.getWidth(vehicle)
        x = front_x - length / 2 * math.cos(psi)
        y = front_y - length / 2 * math.sin(psi) + self.offset_y
        return Other(x, y, libsumo.vehicle.getSpeed(vehicle), length, width, psi)

    def _bodies(self, within_m=math.inf):
        """(id, body) of every vehicle but the ego whose front is within `within_m` of the ego's x."""
        ego_x = self.ego.state[5]
        for vehicle in self.traci.vehicle.getIDList():
            if vehicle == EGO_ID:
                continue
            if within_m < math.inf and abs(self.traci.vehicle.getPosition(vehicle)[0] - ego_x) > within_m:
                continue
            yield vehicle, self._body(vehicle)

    def _ego_corners(self):
        return body_corners(self.ego.state, self.ego.params)

    def _check_collision(self):
        mine = self._ego_corners()
        reach = 0.5 * math.hypot(self.ego.params.length, self.ego.params.width)
        for vehicle, body in self._bodies(within_m=15.0):
            if math.hypot(body.x - self.ego.state[5], body.y - self.ego.state[6]) > reach + 0.5 * math.hypot(
                body.length, body.width
            ) + abs(self.centre_offset):
                continue  # bounding circles apart
            if polygons_overlap(mine, body.corners()):
                return "obstacle" if vehicle.startswith(OBSTACLE_ID) else "vehicle"
        colliding = self.traci.simulation.getCollidingVehiclesIDList()
        if EGO_ID in colliding:  # SUMO saw one our geometry did not (it checks gaps, we overlap)
            return "vehicle"
        return None

    def collision(self):
        return self._hit

    def others(self, within_m: float = math.inf) -> list[Other]:
        return [body for vehicle, body in self._bodies(within_m) if not vehicle.startswith(OBSTACLE_ID)]

    def obstacle_corners(self) -> list[np.ndarray]:
        return [self._body(f"{OBSTACLE_ID}{i}").corners() for i in range(len(self._obstacles))]

    def render(self, overlay: Overlay) -> np.ndarray:
        visible = SCREEN[0] / SCALE
        return render_frame(self.spec, self._ego_corners(), list(self._bodies(within_m=visible)), overlay)

    def close(self) -> None:
        if self._running:
            self.traci.close()
            self._running = False


SCREEN = (900, 300)
SCALE = 5.0  # pixels per metre
EGO_SCREEN_X = 0.35


def render_frame(spec: ScenarioSpec, ego_corners, bodies, overlay: Overlay) -> np.ndarray:
    """Our own offscreen drawing (sumo-gui cannot run here): road, vehicles, overlay, HUD."""
    surface = pygame.Surface(SCREEN)
    surface.fill((100, 100, 100))
    centre_x = ego_corners[:, 0].mean()
    road_width = spec.road.lanes * spec.road.lane_width_m
    origin_x = centre_x - EGO_SCREEN_X * SCREEN[0] / SCALE
    origin_y = road_width / 2 + 0.5 * SCREEN[1] / SCALE

    def to_pixel(x, y):
        return int(round((x - origin_x) * SCALE)), int(round((origin_y - y) * SCALE))

    for i in range(spec.road.lanes + 1):
        y = i * spec.road.lane_width_m
        left, right = to_pixel(origin_x, y), to_pixel(origin_x + SCREEN[0] / SCALE, y)
        if i in (0, spec.road.lanes):
            pygame.draw.line(surface, (255, 255, 255), left, right, 2)
        else:
            for start in range(0, SCREEN[0], 30):
                pygame.draw.line(surface, (255, 255, 255), (start, left[1]), (start + 15, left[1]), 1)
    for vehicle, body in bodies:
        color = (230, 40, 40) if vehicle.startswith(OBSTACLE_ID) else (100, 200, 255)
        pygame.draw.polygon(surface, color, [to_pixel(*p) for p in body.corners()])
        if vehicle.startswith(OBSTACLE_ID):
            pygame.draw.circle(surface, (230, 40, 40), to_pixel(body.x, body.y), int(SCALE * body.length), 2)
    pygame.draw.polygon(surface, (50, 200, 0), [to_pixel(*p) for p in ego_corners])
    draw_overlay(surface, to_pixel, overlay)
    return np.ascontiguousarray(np.transpose(pygame.surfarray.array3d(surface), (1, 0, 2)))

