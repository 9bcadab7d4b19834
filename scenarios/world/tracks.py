"""ISO 3888 test tracks: lanes marked by cones, cone hits and missed gates.

Track frame: x [m] from the start of section 1 along the road, y [m] from the
centre of lane 1 towards the side of the first lane change. Sections 1, 3
and 5 (and 6) are lanes ("gates") of the widths the standard sets from the
car's width b; the cones stand outside their limits, tangent to them, at each
gate's ends and every `CONE_SPACING_M` or less between. The numbers, the
sources they were checked against and where the sources disagree are in
docs/scenario-sources.md ("ISO 3888"). The out-and-back reference fitted to a
track is `swerve.scenarios.drive.track_drive`'s.

A run fails when the ego's body touches a cone's base circle (a cone hit) or
when its centre of gravity passes a row of cones outside the pair (a missed
gate: a car that skips a lane touches no cone).
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from swerve.scenarios.world.geometry import body_centre_offset, front_ahead_m
from swerve.vehicle.params import VehicleParams
from swerve.vehicle.state import PSI, V, X, Y

CONE_SPACING_M = 3.0  # the standard's Figure 3 was not available: no more than 3 m between cones of a row


@dataclasses.dataclass(frozen=True)
class Gate:
    """A lane of the track: from x_start_m to x_end_m, between y_low_m and y_high_m (track frame) [m]."""

    x_start_m: float
    x_end_m: float
    y_low_m: float
    y_high_m: float


@dataclasses.dataclass(frozen=True)
class Track:
    """A cone track (module docstring).

    Attributes
    ----------
    name : "iso3888-1" or "iso3888-2"
    gates : tuple of Gate, in order along the track
    offset_m : float, lateral shift of the middle gate's centre from lane 1's [m]
    release_m : float, where the throttle is released, from the start of section 1 [m] (-inf: never)
    cone_radius_m : float, radius of a cone's base [m]
    """

    name: str
    gates: tuple
    offset_m: float
    release_m: float
    cone_radius_m: float

    @property
    def length_m(self) -> float:
        return self.gates[-1].x_end_m

    def cone_rows(self) -> np.ndarray:
        """(K, 3) rows of cone pairs: x, y of the right-hand cone, y of the left-hand one (track frame) [m]."""
        rows = []
        for gate in self.gates:
            count = math.ceil((gate.x_end_m - gate.x_start_m) / CONE_SPACING_M) + 1
            for x in np.linspace(gate.x_start_m, gate.x_end_m, count):
                rows.append((x, gate.y_low_m - self.cone_radius_m, gate.y_high_m + self.cone_radius_m))
        return np.array(rows)

    def cones(self) -> np.ndarray:
        """(2K, 2) cone centres (track frame) [m]."""
        rows = self.cone_rows()
        return np.vstack([rows[:, [0, 1]], rows[:, [0, 2]]])


def iso3888_1(car_width_m: float, offset_reference="same-side", cone_diameter_m=0.3) -> Track:
    """ISO 3888-1 double lane change: sections 15, 30, 25, 25, 15 + 15 m; lanes 1.1 b, 1.2 b, 1.3 b + 0.25 m.

    b is `car_width_m`; cones of base `cone_diameter_m`.

    `offset_reference`: what the standard's 3.5 m lateral offset is measured
    between, "same-side" (the right-hand limits of lanes 1 and 3 for a left
    change) or "centre" (the lane centres). The exit lane's right-hand limit
    is lane 1's. The throttle is held (the speed is kept).
    """
    b = car_width_m
    w1, w3, w5 = 1.1 * b + 0.25, 1.2 * b + 0.25, 1.3 * b + 0.25
    low3 = -w1 / 2 + 3.5 if offset_reference == "same-side" else 3.5 - w3 / 2
    gates = (
        Gate(0.0, 15.0, -w1 / 2, w1 / 2),
        Gate(45.0, 70.0, low3, low3 + w3),
        Gate(95.0, 125.0, -w1 / 2, -w1 / 2 + w5),
    )
    return Track("iso3888-1", gates, low3 + w3 / 2, -math.inf, cone_diameter_m / 2)


def iso3888_2(car_width_m: float, exit_width="at-least-3", exit_alignment="same-side", cone_diameter_m=0.3) -> Track:
    """ISO 3888-2 obstacle avoidance: sections 12, 13.5, 11, 12.5, 12 m; lanes 1.1 b + 0.25, b + 1 and the exit lane.

    b is `car_width_m`; cones of base `cone_diameter_m`.

    Lane 3 lies 1 m beyond lane 1's left-hand limit. `exit_width`: the exit
    lane's width, "at-least-3" max(1.3 b + 0.25, 3), "3" (3 m), "formula"
    (1.3 b + 0.25) or "at-most-3" min(1.3 b + 0.25, 3). `exit_alignment`:
    "same-side" (its right-hand limit is lane 1's) or "centre". The throttle is
    released 2 m into section 1.
    """
    b = car_width_m
    w1, w3 = 1.1 * b + 0.25, b + 1.0
    formula = 1.3 * b + 0.25
    w5 = {"at-least-3": max(formula, 3.0), "3": 3.0, "formula": formula, "at-most-3": min(formula, 3.0)}[exit_width]
    low5 = -w1 / 2 if exit_alignment == "same-side" else -w5 / 2
    gates = (
        Gate(0.0, 12.0, -w1 / 2, w1 / 2),
        Gate(25.5, 36.5, w1 / 2 + 1.0, w1 / 2 + 1.0 + w3),
        Gate(49.0, 61.0, low5, low5 + w5),
    )
    return Track("iso3888-2", gates, w1 / 2 + 1.0 + w3 / 2, 2.0, cone_diameter_m / 2)


def corners(states: np.ndarray, params: VehicleParams) -> np.ndarray:
    """(N, 4, 2) body corners for model states (N, 8), in the states' frame."""
    offset = body_centre_offset(params)
    c, s = np.cos(states[:, PSI]), np.sin(states[:, PSI])
    centre = np.stack([states[:, X] - offset * c, states[:, Y] - offset * s], axis=1)
    half = np.array([[1, 1], [1, -1], [-1, -1], [-1, 1]]) * [params.length / 2, params.width / 2]
    along, across = half[:, 0], half[:, 1]
    return np.stack(
        [
            centre[:, None, 0] + along * c[:, None] - across * s[:, None],
            centre[:, None, 1] + along * s[:, None] + across * c[:, None],
        ],
        axis=2,
    )


def gate_margin(track_corners: np.ndarray, gates) -> float:
    """The least distance [m] of a body corner inside a gate's length to that gate's limits (< 0: outside).

    `track_corners` (..., 2): corners in the track frame; `gates`: the `Gate`s to check.
    """
    margin = math.inf
    x, y = track_corners[..., 0], track_corners[..., 1]
    for gate in gates:
        inside = (x >= gate.x_start_m) & (x <= gate.x_end_m)
        if inside.any():
            margin = min(margin, float(np.min(np.minimum(y - gate.y_low_m, gate.y_high_m - y)[inside])))
    return margin


def track_for(track_spec, params: VehicleParams) -> Track:
    """The `Track` a spec's `[track]` table (`track_spec`) describes, for the car `params` (its width b)."""
    if track_spec.kind == "iso3888-1":
        return iso3888_1(params.width, track_spec.offset_reference, track_spec.cone_diameter_m)
    return iso3888_2(params.width, track_spec.exit_width, track_spec.exit_alignment, track_spec.cone_diameter_m)


def lateral_extent_m(track: Track) -> tuple[float, float]:
    """(lowest, highest) y of the track's cones' outer edges (track frame) [m]."""
    rows = track.cone_rows()
    return float(rows[:, 1].min() - track.cone_radius_m), float(rows[:, 2].max() + track.cone_radius_m)


def point_to_body_m(points: np.ndarray, states: np.ndarray, params: VehicleParams) -> np.ndarray:
    """(N, K) distances [m] from points (K, 2) to the ego's body (a rectangle) in states (N, 8); 0 inside."""
    offset = body_centre_offset(params)
    c, s = np.cos(states[:, PSI])[:, None], np.sin(states[:, PSI])[:, None]
    dx = points[None, :, 0] - (states[:, X, None] - offset * c)
    dy = points[None, :, 1] - (states[:, Y, None] - offset * s)
    along, across = np.abs(dx * c + dy * s), np.abs(-dx * s + dy * c)
    return np.hypot(np.maximum(along - params.length / 2, 0.0), np.maximum(across - params.width / 2, 0.0))


class CourseMonitor:
    """Cone hits, missed gates and the corners' margin to the lanes over the ego's log (module docstring).

    The track is placed in the road frame: section 1 starts at `origin_x_m`,
    lane 1's centre is `centre_y_m`, and `side` turns the track frame's y to
    the road's. Every control tick of the log is checked (about 15 cm apart at
    65 km/h, against cones 30 cm wide); `observe` reads what is new.
    """

    def __init__(self, track: Track, origin_x_m: float, centre_y_m: float, side: str, params: VehicleParams):
        self.track, self.params = track, params
        self.sign = 1.0 if side == "left" else -1.0
        self.origin = np.array([origin_x_m, centre_y_m])
        self.cones = track.cones() * [1.0, self.sign] + self.origin
        rows = track.cone_rows()
        low, high = np.sort(np.stack([rows[:, 1], rows[:, 2]]) * self.sign, axis=0) + centre_y_m
        self.rows = np.stack([rows[:, 0] + origin_x_m, low, high], axis=1)  # x, lower y, upper y (road frame)
        self.hit = np.zeros(len(self.cones), dtype=bool)
        self.row_passed = np.zeros(len(self.rows), dtype=bool)
        self.row_missed = np.zeros(len(self.rows), dtype=bool)
        self.margin = math.inf
        self.read = 0
        self.last_state = None

    def to_track(self, points: np.ndarray) -> np.ndarray:
        """Road-frame points (..., 2) in the track frame."""
        return (points - self.origin) * [1.0, self.sign]

    def observe(self, ego) -> None:
        """Check the log entries since the last call (`EgoModel.log_since`) and the state now."""
        entries = ego.log_since(self.read)
        self.read += len(entries)
        states = np.array([entry[1] for entry in entries] + [ego.state])
        near = (
            np.abs(states[:, X] - self.origin[0] - self.track.length_m / 2)
            < self.track.length_m / 2 + self.params.length
        )
        if self.last_state is not None:
            states = np.vstack([self.last_state[None], states])
            near = np.concatenate([[near[0]], near])
        self.last_state = states[-1]
        if not near.any():
            return
        states = states[near]
        self.hit |= np.any(point_to_body_m(self.cones, states, self.params) <= self.track.cone_radius_m, axis=0)
        self.margin = min(self.margin, gate_margin(self.to_track(corners(states, self.params)), self.track.gates))
        for k, (x_row, low, high) in enumerate(self.rows):
            crossing = np.flatnonzero((states[:-1, X] < x_row) & (states[1:, X] >= x_row))
            for i in crossing:  # the centre of gravity's y where it crosses the row, interpolated
                share = (x_row - states[i, X]) / (states[i + 1, X] - states[i, X])
                y = states[i, Y] + share * (states[i + 1, Y] - states[i, Y])
                self.row_passed[k] = True
                self.row_missed[k] |= not (low < y < high)

    def summary(self, record: dict) -> dict:
        """The summary fields of the track (README, "ISO 3888 tracks")."""
        states = record["states"]
        section_end = self.origin[0] + self.track.gates[0].x_end_m - front_ahead_m(self.params)
        passed_end = np.flatnonzero(states[:, X] >= section_end)
        return {
            "track": self.track.name,
            "cone_hits": int(self.hit.sum()),
            "cones": int(len(self.cones)),
            "gates_missed": int(self.row_missed.sum()),
            "gates_not_reached": int((~self.row_passed).sum()),
            "track_margin_m": None if math.isinf(self.margin) else float(self.margin),
            "entry_speed_kmh": float(states[passed_end[0], V] * 3.6) if passed_end.size else None,
        }
