"""Scenario specs: TOML data loaded into validated, frozen dataclasses.

A spec is engine-neutral: lanes count from 0 = the rightmost lane, positions
are metres along and across the road, speeds in km/h or m/s as their names
say. Unknown keys and bad values raise `SpecError` naming the key and what is
valid. Road users other than the traffic are `[[actors]]` tables; the older
`[obstacle]` table is shorthand for the first actor (`swerve.scenarios.world.loader`).
"""

from __future__ import annotations

import dataclasses
import math

from swerve.control.controllers import CONTROLLERS, ControllerRef, resolve_controller

from swerve.vehicle import VehicleParams

from swerve.scenarios.world.actors import ACTORS
from swerve.scenarios.world.tracks import lateral_extent_m, track_for

EGO_START_X_M = 200.0  # where the ego starts along the road: room for traffic behind it
ROAD_END_MARGIN_M = 200.0
MAX_OFFSET_M = 12.0  # the reference generator's limit (control.reference.ManeuverSpec)


class SpecError(ValueError):
    """A scenario spec that cannot be used; the message names the key."""


def _number(low, high, integer=False, open_low=False):
    return {"kind": int if integer else float, "low": low, "high": high, "open_low": open_low}


def _choice(*values):
    return {"kind": str, "choices": values}


def _limit(low, high, integer=False, open_low=False, words=("off",)):
    """An acceptance criterion's limit: a number in [low, high] ((low, high] if `open_low`), or one of `words`."""
    return {"kind": "limit", "low": low, "high": high, "integer": integer, "open_low": open_low, "words": words}


def _spec_field(default, rule, doc):
    return dataclasses.field(default=default, metadata={"rule": rule, "doc": doc})


@dataclasses.dataclass(frozen=True)
class RoadSpec:
    lanes: int = _spec_field(3, _number(2, 6, integer=True), "number of lanes")
    lane_width_m: float = _spec_field(4.0, _number(2.5, 5.0), "lane width [m]")
    mu: float = _spec_field(1.0, _number(0.1, 1.5), "tire-road friction coefficient")
    length_m: float = _spec_field(2000.0, _number(200.0, 20000.0), "road length [m]")


@dataclasses.dataclass(frozen=True)
class EgoSpec:
    lane: int = _spec_field(1, _number(0, 5, integer=True), "starting lane, 0 = rightmost")
    speed_kmh: float = _spec_field(70.0, _number(30.0, 130.0), "cruise speed [km/h]")
    dv0_mps: float = _spec_field(0.0, _number(-5.0, 5.0), "longitudinal speed perturbation at the trigger [m/s]")
    du0_mps: float = _spec_field(0.0, _number(-5.0, 5.0), "lateral speed perturbation at the trigger [m/s]")
    follow: bool = _spec_field(True, {"kind": bool}, "follow the moving car ahead in its lane (IDM-like ACC)")
    time_gap_s: float = _spec_field(1.5, _number(0.5, 4.0), "the following law's time gap [s]")


@dataclasses.dataclass(frozen=True)
class TrafficSpec:
    vehicles: int = _spec_field(20, _number(0, 200, integer=True), "number of traffic vehicles")
    density: float = _spec_field(1.0, _number(0.1, 5.0), "spawn density (highway-env vehicles_density)")
    seed: int = _spec_field(0, _number(0, 2**31 - 1, integer=True), "traffic seed (overridden by --seed)")
    speed_min_kmh: float = _spec_field(60.0, _number(20.0, 150.0), "slowest traffic target speed [km/h]")
    speed_max_kmh: float = _spec_field(85.0, _number(20.0, 150.0), "fastest traffic target speed [km/h]")
    beside: str = _spec_field(
        "none", _choice("none", "left", "right"), "a car driving alongside the ego in that lane at the ego's speed"
    )
    free_lane: str = _spec_field(
        "none", _choice("none", "left", "right"), "keep the lane beside the ego on this side empty around it at spawn"
    )
    clear_ahead_m: float = _spec_field(
        120.0, _number(0.0, 500.0), "no traffic spawned this far ahead of the ego in its own lane [m]"
    )


@dataclasses.dataclass(frozen=True)
class ActorSpec:
    kind: str = _spec_field(
        "stopped-car", _choice(*ACTORS.names(), "none"), "what appears ('none': nothing); see swerve.scenarios.world.actors"
    )
    lane: str = _spec_field("ego", {"kind": "lane"}, "lane of the actor: 'ego' (the ego's lane) or a lane number")
    appear_s: float = _spec_field(2.0, _number(0.0, 600.0), "time at which it appears [s]")
    distance_m: float = _spec_field(
        50.0, _number(5.0, 500.0), "gap from the ego's front to the obstacle's rear when it appears [m]"
    )
    ttc_s: float = _spec_field(
        0.0, _number(0.0, 30.0), "if > 0, place it at this time-to-collision instead of distance_m [s]"
    )
    speed_kmh: float = _spec_field(
        0.0, _number(0.0, 200.0), "speed when it appears [km/h] (slow-lead, braking-lead; 0 for standing kinds)"
    )
    decel_mps2: float = _spec_field(6.0, _number(0.5, 10.0), "braking-lead: its deceleration [m/s^2]")
    brake_after_s: float = _spec_field(2.0, _number(0.0, 600.0), "braking-lead: braking starts this long after it appears [s]")
    lateral_speed_mps: float = _spec_field(
        1.5, _number(0.2, 4.0), "cut-in, cut-out: peak lateral speed of its lane change [m/s] (UN R157: 0.5-3.0)"
    )
    change_gap_m: float = _spec_field(
        20.0,
        _number(0.0, 300.0),
        "cut-in: it changes lane when its rear is this far ahead of the ego's front; cut-out: when its front is "
        "this far behind the next actor ahead in its lane [m]",
    )
    to_lane: str = _spec_field("ego", {"kind": "lane"}, "cut-in, cut-out: the lane it changes to ('ego' or a number)")
    offset_m: float = _spec_field(
        0.0, _number(-60.0, 60.0), "blocking: where it keeps itself along the road, from the ego's centre to its own [m]"
    )


@dataclasses.dataclass(frozen=True)
class AvoidanceSpec:
    trigger: str = _spec_field(
        "ttc",
        _choice("ttc", "immediate", "time"),
        "ttc: when the time-to-collision drops to ttc_s; immediate: when the obstacle appears; time: at at_s",
    )
    at_s: float = _spec_field(1.0, _number(0.0, 600.0), "trigger time for 'time' [s]")
    lanes: int = _spec_field(1, _number(1, 3, integer=True), "how many lanes the maneuver moves over")
    ttc_s: float = _spec_field(2.6, _number(0.5, 10.0, open_low=True), "trigger threshold for 'ttc' [s]")
    reaction_s: float = _spec_field(0.0, _number(0.0, 2.0), "delay from the trigger rule first holding to the maneuver [s]")
    side: str = _spec_field("auto", _choice("auto", "left", "right"), "avoidance side")
    min_gap_m: float = _spec_field(15.0, _number(0.0, 200.0), "free gap a target lane needs behind and ahead [m]")
    period_s: float | str = _spec_field(
        "auto",
        {"kind": "period", "low": 1.5, "high": 6.0},
        "steering period of the lane change [s], or 'auto': the gentlest of the maneuver library's that clears",
    )
    clearance_m: float = _spec_field(
        0.5, _number(0.0, 5.0), "gap an 'auto' lane change must keep from the actors' predicted bodies [m]"
    )
    settle_s: float = _spec_field(2.0, _number(0.5, 10.0), "reference length after the steering ends [s]")
    brake_mps2: float = _spec_field(6.0, _number(1.0, 9.0), "deceleration when no lane is free [m/s^2]")
    recheck: bool = _spec_field(
        True, {"kind": bool}, "re-check the lane change every step and abort to braking when it would no longer clear"
    )
    steer_and_brake: bool = _spec_field(
        True, {"kind": bool},
        "when no lane change alone clears, try the library's lane changes that brake during the steering before "
        "braking in lane",
    )  # fmt: skip


@dataclasses.dataclass(frozen=True)
class TrackSpec:
    kind: str = _spec_field(
        "none", _choice("none", "iso3888-1", "iso3888-2"), "a cone track on the road ahead (swerve.scenarios.world.tracks)"
    )
    start_m: float = _spec_field(
        30.0, _number(5.0, 500.0), "from the ego's front at the start to the track's section 1, about (to a traffic step) [m]"
    )
    side: str = _spec_field("left", _choice("left", "right"), "side of the track's first lane change")
    offset_reference: str = _spec_field(
        "same-side", _choice("same-side", "centre"), "iso3888-1: what its 3.5 m offset is measured between"
    )
    exit_width: str = _spec_field(
        "at-least-3", _choice("at-least-3", "3", "formula", "at-most-3"),
        "iso3888-2: exit lane width, max(1.3 b + 0.25, 3), 3, 1.3 b + 0.25 or min(1.3 b + 0.25, 3) [m]",
    )  # fmt: skip
    exit_alignment: str = _spec_field(
        "same-side", _choice("same-side", "centre"), "iso3888-2: exit lane's right-hand limit at lane 1's, or centred"
    )
    cone_diameter_m: float = _spec_field(0.3, _number(0.1, 0.6), "base diameter of a cone [m]")
    steer_period_s: float | str = _spec_field(
        "auto",
        {"kind": "period", "low": 0.5, "high": 6.0},
        "both lane changes' steering period [s], meeting in the middle of section 3, or 'auto': fitted to the track",
    )


@dataclasses.dataclass(frozen=True)
class ControllerSpec:
    """The `[controller]` section: `kind` names the controller; `ref` is what it resolves to, resolved once.

    The validation that reads `kind` resolves it (or takes the `ControllerRef`
    a caller resolved already, `loader.load_scenario(controller=...)`) and
    keeps the result beside the fields: it is not part of the spec's data
    (`dataclasses.asdict`, equality), which holds the name only.
    """

    kind: str = _spec_field(
        "lpv",
        {"kind": "controller", "registry": CONTROLLERS},
        "the controller that tracks the avoidance maneuver (swerve.control.controllers): lpv, the paper's "
        "gain; lqr, time-varying LQR; stanley, Stanley steering with a PI speed loop; mpc, linear time-varying "
        "MPC; open-loop, the reference inputs without feedback; none, no avoidance; an installed plug-in's "
        "name (entry-point group swerve.controllers); or a module:Class path (docs/controller-api.md)",
    )

    @property
    def ref(self) -> ControllerRef:
        """The controller `kind` names: the one its validation resolved; a section made in code resolves it now, once.

        Raises
        ------
        ValueError
            `kind` does not resolve (only for a section made in code: a
            validated one was refused with a `SpecError` already).
        """
        ref = self.__dict__.get("_ref")
        if ref is None:
            ref = resolve_controller(self.kind)
            object.__setattr__(self, "_ref", ref)  # frozen: memoised beside the fields, as `with_ref` does
        return ref

    def with_ref(self, ref: ControllerRef) -> ControllerSpec:
        """A copy naming the resolved controller `ref` (its `kind` is `ref.name`; `ref` is not resolved again)."""
        section = dataclasses.replace(self, kind=ref.name)
        object.__setattr__(section, "_ref", ref)
        return section


@dataclasses.dataclass(frozen=True)
class RatesSpec:
    traffic_hz: int = _spec_field(15, _number(5, 60, integer=True), "traffic (engine) step rate [Hz]")
    control_hz: int = _spec_field(120, _number(10, 2000, integer=True), "control law rate [Hz]")
    integration_hz: int = _spec_field(960, _number(100, 10000, integer=True), "RK4 step rate of the ego [Hz]")


@dataclasses.dataclass(frozen=True)
class AcceptanceSpec:
    """What an episode must show to pass: one criterion per key (`metrics.episode_verdict`, docs/acceptance.md).

    A boolean key checks its criterion when true. A limit is a number or
    "off" (not checked); minimums pass at their limit (value >= limit) and so
    do maximums (value <= limit). A criterion whose scenario has nothing for it
    to measure (no actors, no cone track) is not checked either: the summary
    lists it in `criteria_not_checked` with the reason, never as passed.
    """

    no_collision: bool = _spec_field(
        True, {"kind": bool}, "no contact of the ego's body with an actor's or a traffic vehicle's"
    )
    in_control: bool = _spec_field(
        True, {"kind": bool}, "the ego's integration stays finite and its control is not lost (|d psi| <= 1 rad, "
        "within 10 m of its reference)",
    )  # fmt: skip
    on_road: bool = _spec_field(True, {"kind": bool}, "no corner of the ego's body beyond an edge line of the road")
    min_clearance_m: float | str = _spec_field(
        0.0, _limit(0.0, 20.0),
        "the smallest gap between the ego's body and any actor's, sampled every traffic step, at least this [m] "
        "(0: no contact); not checked without actors",
    )  # fmt: skip
    max_lateral_accel_mu_g: float | str = _spec_field(
        0.85, _limit(0.0, 2.0, open_low=True),
        "the peak |lateral acceleration| at most this fraction of road.mu x g [-]: 1 is the tires' own bound, 0.85 "
        "where a stability control stops asking for more yaw",
    )  # fmt: skip
    max_sideslip_deg: float | str = _spec_field(
        "auto", _limit(0.0, 90.0, open_low=True, words=("auto", "off")),
        "the peak body sideslip |atan2(u, v)| at 15 km/h or faster at most this [deg]; 'auto': atan(0.02 road.mu g), "
        "the stability limit of the ESC literature (11.1 deg at mu 1, 6.7 at 0.6)",
    )  # fmt: skip
    max_decel_mps2: float | str = _spec_field(
        "off", _limit(0.0, 15.0, open_low=True),
        "the peak longitudinal deceleration of the ego's body at most this [m/s^2]: no hard braking",
    )  # fmt: skip
    max_cone_hits: int | str = _spec_field(0, _limit(0, 1000, integer=True), "cone track: the cones touched at most this")
    gates_passed: bool = _spec_field(
        True, {"kind": bool}, "cone track: the centre of gravity passes every row of cones between its pair"
    )
    end_reached: bool = _spec_field(True, {"kind": bool}, "cone track: the car reaches the track's end")


SECTIONS = {
    "road": RoadSpec,
    "ego": EgoSpec,
    "traffic": TrafficSpec,
    "avoidance": AvoidanceSpec,
    "controller": ControllerSpec,
    "rates": RatesSpec,
    "track": TrackSpec,
    "acceptance": AcceptanceSpec,
}
TOP_LEVEL = {"name": str, "description": str, "duration_s": float}
DURATION_RANGE_S = (1.0, 600.0)


@dataclasses.dataclass(frozen=True)
class ScenarioSpec:
    """A whole scenario. Sections as in `SECTIONS`, actors as `ActorSpec`s; `duration_s` is the episode length.

    A document without actors gets the default one (a stopped car in the ego's
    lane), as the first version's default `[obstacle]` did.
    """

    name: str = "unnamed"
    description: str = ""
    duration_s: float = 12.0
    road: RoadSpec = RoadSpec()
    ego: EgoSpec = EgoSpec()
    traffic: TrafficSpec = TrafficSpec()
    actors: tuple[ActorSpec, ...] = (ActorSpec(),)
    avoidance: AvoidanceSpec = AvoidanceSpec()
    controller: ControllerSpec = ControllerSpec()
    rates: RatesSpec = RatesSpec()
    track: TrackSpec = TrackSpec()
    acceptance: AcceptanceSpec = AcceptanceSpec()

    @property
    def integration_dt_s(self) -> float:
        return 1.0 / self.rates.integration_hz

    @property
    def obstacle(self) -> ActorSpec | None:
        """The first actor (what the `[obstacle]` shorthand sets), None when there is none."""
        return self.actors[0] if self.actors else None

    def actor_lane(self, actor: ActorSpec) -> int:
        """The lane number of `actor` ("ego" resolved to the ego's lane)."""
        return self.ego.lane if actor.lane == "ego" else int(actor.lane)

    def to_dict(self) -> dict:
        return dataclasses.asdict(self)


def _check_value(key, value, rule):
    kind = rule["kind"]
    if kind is bool:
        if not isinstance(value, bool):
            raise SpecError(f"{key} must be true or false, got {value!r}")
        return value
    if kind == "period":
        if value == "auto":
            return value
        if isinstance(value, str):
            raise SpecError(f"{key} must be 'auto' or a number of seconds, got {value!r}")
        return _check_value(key, value, _number(rule["low"], rule["high"]))
    if kind == "lane":
        if value == "ego" or (isinstance(value, int) and not isinstance(value, bool) and 0 <= value <= 5):
            return value
        raise SpecError(f"{key} must be 'ego' or a lane number 0-5, got {value!r}")
    if kind == "controller":  # resolved here, once, so that a typo is caught before any run; the ref is kept
        if isinstance(value, ControllerRef):  # resolved by the caller (--controller, a campaign's controllers)
            return value
        registry = rule["registry"]
        if not isinstance(value, str) or value not in registry:
            raise SpecError(f"{key} must be one of {registry.describe()}, got {value!r}")
        try:
            return resolve_controller(value)
        except ValueError as error:
            raise SpecError(f"{key}: {error}") from None
    if kind == "limit":  # an acceptance criterion's limit: a number or a word ("off", "auto")
        if isinstance(value, str):
            if value in rule["words"]:
                return value
            *others, last = ["a number", *(f"'{word}'" for word in rule["words"])]
            raise SpecError(f"{key} must be {', '.join(others)} or {last}, got {value!r}")
        return _check_value(key, value, _number(rule["low"], rule["high"], rule["integer"], rule["open_low"]))
    if kind is str:
        if value not in rule["choices"]:
            raise SpecError(f"{key} must be one of {', '.join(rule['choices'])}, got {value!r}")
        return value
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise SpecError(f"{key} must be a number, got {value!r}")
    if kind is int:
        if not isinstance(value, int):
            raise SpecError(f"{key} must be an integer, got {value!r}")
    else:
        value = float(value)
        if not math.isfinite(value):
            raise SpecError(f"{key} must be finite, got {value!r}")
    low, high = rule["low"], rule["high"]
    below = value <= low if rule.get("open_low") else value < low
    if below or value > high:
        bracket = "(" if rule.get("open_low") else "["
        raise SpecError(f"{key} must lie in {bracket}{low}, {high}], got {value!r}")
    return value


def _section(name, cls, data):
    if not isinstance(data, dict):
        raise SpecError(f"{name} must be a table, got {data!r}")
    fields = {f.name: f for f in dataclasses.fields(cls)}
    values = {}
    for key, value in data.items():
        if key not in fields:
            raise SpecError(f"unknown key {name}.{key} (valid: {', '.join(fields)})")
        values[key] = _check_value(f"{name}.{key}", value, fields[key].metadata["rule"])
    ref = values.get("kind") if cls is ControllerSpec else None
    if isinstance(ref, ControllerRef):  # the section holds the name; the resolved controller goes beside it
        return cls(**{**values, "kind": ref.name}).with_ref(ref)
    return cls(**values)


def _cross_checks(spec: ScenarioSpec) -> None:
    if spec.ego.lane >= spec.road.lanes:
        raise SpecError(f"ego.lane must be below road.lanes = {spec.road.lanes}, got {spec.ego.lane}")
    for index, actor in enumerate(spec.actors):
        target = spec.ego.lane if actor.to_lane == "ego" else int(actor.to_lane)
        if actor.kind in ("cut-in", "cut-out") and (target >= spec.road.lanes or abs(target - spec.actor_lane(actor)) != 1):
            raise SpecError(
                f"actors.{index}.to_lane must be a lane next to actors.{index}.lane on a {spec.road.lanes}-lane road, "
                f"got {actor.to_lane!r} from lane {spec.actor_lane(actor)}"
            )
        if spec.actor_lane(actor) >= spec.road.lanes:
            raise SpecError(
                f"actors.{index}.lane must be below road.lanes = {spec.road.lanes}, got {spec.actor_lane(actor)}"
            )
    if spec.traffic.speed_min_kmh > spec.traffic.speed_max_kmh:
        raise SpecError("traffic.speed_min_kmh must not exceed traffic.speed_max_kmh")
    rates = spec.rates
    if rates.control_hz % rates.traffic_hz or rates.integration_hz % rates.control_hz:
        raise SpecError(
            "rates must nest: rates.control_hz must be a multiple of rates.traffic_hz and "
            f"rates.integration_hz a multiple of rates.control_hz, got {rates.traffic_hz}, "
            f"{rates.control_hz}, {rates.integration_hz}"
        )
    needed = EGO_START_X_M + (spec.ego.speed_kmh / 3.6 + abs(spec.ego.dv0_mps)) * spec.duration_s + ROAD_END_MARGIN_M
    if needed > spec.road.length_m:
        raise SpecError(
            f"road.length_m = {spec.road.length_m:g} is too short for duration_s = {spec.duration_s:g} at "
            f"ego.speed_kmh = {spec.ego.speed_kmh:g}: needs at least {math.ceil(needed)} m"
        )
    a = spec.avoidance
    if a.lanes * spec.road.lane_width_m > MAX_OFFSET_M:
        raise SpecError(
            f"avoidance.lanes x road.lane_width_m = {a.lanes * spec.road.lane_width_m:g} m exceeds the "
            f"{MAX_OFFSET_M:g} m a reference maneuver can offset"
        )
    lanes_left = spec.road.lanes - 1 - spec.ego.lane
    if a.side == "left" and a.lanes > lanes_left or a.side == "right" and a.lanes > spec.ego.lane:
        raise SpecError(
            f"avoidance.side = {a.side} needs {a.lanes} lane(s) on that side of ego.lane = {spec.ego.lane} "
            f"on a {spec.road.lanes}-lane road"
        )
    if a.side == "auto" and a.lanes > max(lanes_left, spec.ego.lane):
        raise SpecError(f"avoidance.lanes = {a.lanes} leaves no target lane on either side of ego.lane = {spec.ego.lane}")
    if spec.track.kind != "none":
        low, high = lateral_extent_m(track_for(spec.track, VehicleParams()))
        if spec.track.side == "right":
            low, high = -high, -low
        centre = (spec.ego.lane + 0.5) * spec.road.lane_width_m
        if centre + low < 0.0 or centre + high > spec.road.lanes * spec.road.lane_width_m:
            raise SpecError(
                f"track.kind = {spec.track.kind} to the {spec.track.side} of ego.lane = {spec.ego.lane} spans "
                f"{centre + low:.2f} to {centre + high:.2f} m across a road {spec.road.lanes * spec.road.lane_width_m:g} m wide"
            )
    for key in ("beside", "free_lane"):
        side = getattr(spec.traffic, key)
        if side == "left" and lanes_left < 1 or side == "right" and spec.ego.lane < 1:
            raise SpecError(f"traffic.{key} = {side}: there is no lane on that side of ego.lane = {spec.ego.lane}")


def _actors(data) -> tuple[ActorSpec, ...]:
    if not isinstance(data, list):
        raise SpecError(f"actors must be an array of tables ([[actors]]), got {data!r}")
    actors = (_section(f"actors.{i}", ActorSpec, table) for i, table in enumerate(data))
    return tuple(actor for actor in actors if actor.kind != "none")


def spec_from_dict(data: dict) -> ScenarioSpec:
    """Validate a parsed document (the `[obstacle]` shorthand already translated) into a `ScenarioSpec`."""
    values = {}
    for key, value in data.items():
        if key in SECTIONS:
            values[key] = _section(key, SECTIONS[key], value)
        elif key == "actors":
            values[key] = _actors(value)
        elif key in TOP_LEVEL:
            kind = TOP_LEVEL[key]
            if kind is float:
                values[key] = _check_value(key, value, _number(*DURATION_RANGE_S))
            elif not isinstance(value, str):
                raise SpecError(f"{key} must be a string, got {value!r}")
            else:
                values[key] = value
        else:
            raise SpecError(f"unknown key {key} (valid: {', '.join([*TOP_LEVEL, *SECTIONS, 'actors'])})")
    spec = ScenarioSpec(**values)
    _cross_checks(spec)
    return spec


