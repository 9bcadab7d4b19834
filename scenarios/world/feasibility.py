"""Physical feasibility of an episode: could any controller avoid its obstacle, by braking or by steering?

Computed from the spec alone, independently of any controller, so that a
campaign can store per episode whether it was avoidable at all and report
success rates over all episodes and over the feasible ones (tracker issue 14).

The model: the ego drives straight at `ego.speed_kmh` in its lane when the
obstacle appears, `gap` ahead (ego front to obstacle rear: `distance_m`, or
`ttc_s` times the closing speed when `ttc_s` > 0, as the actors place
themselves). It reacts after t_r = `avoidance.reaction_s` (the runner decides
in the traffic step an actor appears; a lead's braking that begins between two
steps is seen at the next one, which adds that wait), then uses the full
friction mu g (`road.mu`, g from `VehicleParams`) in one direction:

- braking: the ego stops, or falls behind the lead, before the gap closes;
  for a standing obstacle the stopping distance v t_r + v^2 / (2 mu g);
  for a moving lead the largest shrinkage of the gap under the relative
  kinematics (`relative_stopping_distance_m`).
- steering: a point mass that moves sideways at a_y = mu g from straight
  driving reaches the offset h in t = sqrt(2 h / (mu g)); it clears when it
  gets there before the gap closes, v (t_r + t) for a standing obstacle.
- braking while steering: the same with the acceleration at a constant
  angle theta on the friction circle (a_x = -mu g sin theta, a_y = mu g
  cos theta), theta chosen best, which is the point-mass optimum
  (`combined_clear_distance_m`). Some braking always helps a little (the
  distance's slope in theta is -h at theta = 0): 0.42 m less than steering
  alone at 70 km/h for h = 2.3 m, mu = 1, with the best theta about 21 deg.

Both are optimistic bounds, which is what "avoidable at all" needs: instant
full friction (no brake build-up, no tire lag, no yaw dynamics: the body
translates sideways without turning, so its front corner on the obstacle's
side moves exactly as its centre does, and clearing means the corner reaching
the offset h = half widths + clearance - lateral distance of the centres).
Not modelled: the traffic (there is none here: "free lane" means a lane
exists on that side and no `blocking` actor, nor the `traffic.beside` car,
holds it beside the ego), the ego's speed changes before the obstacle appears
(following, `dv0_mps`), and the lead's brake ramp other than as a step at its
middle (docs/feasibility.md).

Covered actor kinds: those whose class gives a `lead_motion` (standing, at a
constant speed, then braking at a constant deceleration after a while): in
the library stopped-car, debris (standing), slow-lead (constant speed),
braking-lead (constant speed, then braking at `decel_mps2` after
`brake_after_s`). Others (cut-in, cut-out) are `applicable=False`. A kind
that keeps beside the ego (`Actor.beside_ego_m`: blocking) only closes the
side it stands on. Each kind says so itself (`swerve.scenarios.world.actors.base`):
nothing here names a kind.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from swerve.scenarios.world.actors import ACTORS
from swerve.scenarios.world.geometry import body_centre_offset, lane_centre
from swerve.scenarios.world.spec import ActorSpec, ScenarioSpec
from swerve.vehicle import VehicleParams

SIDES = ("left", "right")


def covered_kinds() -> tuple[str, ...]:
    """The actor kinds the bound assesses as obstacles, in registry order: those with a `lead_motion`."""
    return tuple(name for name in ACTORS.names() if ACTORS.get(name).lead_motion(ActorSpec(kind=name)) is not None)


def _out(value):
    """A 0-d array as a float, any other array unchanged."""
    value = np.asarray(value, dtype=float)
    return float(value) if value.ndim == 0 else value


def stopping_distance_m(speed_mps, mu, g, reaction_s):
    """Distance to a stop from `speed_mps` at the friction limit after a reaction time [m].

    d = v t_r + v^2 / (2 mu g), with v = `speed_mps` [m/s], t_r = `reaction_s`
    [s], friction coefficient `mu` and gravity `g` [m/s^2]. Broadcasts over
    numpy arrays.
    """
    return braking_distance_m(speed_mps, np.asarray(mu, dtype=float) * g, reaction_s)


def braking_distance_m(speed_mps, decel_mps2, reaction_s):
    """Distance to a stop from `speed_mps` at a constant deceleration after a reaction time [m].

    d = v t_r + v^2 / (2 a), with v = `speed_mps` [m/s], a = `decel_mps2`
    [m/s^2] (> 0), t_r = `reaction_s` [s]. Broadcasts over numpy arrays.
    """
    v = np.asarray(speed_mps, dtype=float)
    return _out(v * reaction_s + v**2 / (2.0 * np.asarray(decel_mps2, dtype=float)))


def lateral_time_s(offset_m, mu, g):
    """Shortest time to move sideways by `offset_m` from straight driving at |a_y| <= mu g [s].

    t = sqrt(2 h / (mu g)) for h = `offset_m` [m] (0 for h <= 0), friction
    coefficient `mu`, gravity `g` [m/s^2]: full lateral acceleration all the
    way (a point mass; no need to end the move straight, only to get there).
    Broadcasts over numpy arrays.
    """
    h = np.maximum(np.asarray(offset_m, dtype=float), 0.0)
    return _out(np.sqrt(2.0 * h / (np.asarray(mu, dtype=float) * g)))


def _lead_x(t, lead_speed, lead_decel, lead_brake_after):
    """The lead's travel [m] by time t [s]: constant speed, then braking to a stop."""
    stop = np.where(lead_decel > 0, lead_speed / np.where(lead_decel > 0, lead_decel, 1.0), np.inf)
    tau = np.clip(t - lead_brake_after, 0.0, stop)
    return lead_speed * np.minimum(t, lead_brake_after) + lead_speed * tau - 0.5 * lead_decel * tau**2


def _lead_v(t, lead_speed, lead_decel, lead_brake_after):
    return np.maximum(lead_speed - lead_decel * np.maximum(t - lead_brake_after, 0.0), 0.0)


def lateral_clear_distance_m(
    speed_mps, offset_m, mu, g, reaction_s, lead_speed_mps=0.0, lead_decel_mps2=0.0, lead_brake_after_s=0.0
):
    """Gap the ego needs to clear an obstacle sideways by `offset_m` at the friction limit [m].

    The ego keeps its speed v and moves sideways at a_y = mu g after the
    reaction time t_r, so its offset reaches h at t_c = t_r + sqrt(2 h / (mu g)).
    The gap must not close before: d > v t_c - x_o(t_c), x_o being the lead's
    travel (0 for a standing obstacle, so d > v (t_r + sqrt(2 h / (mu g)))).
    The gap's shrinkage v t - x_o(t) is convex (the lead only slows), so its
    maximum over [0, t_c] is at an end: the result is max(0, v t_c - x_o(t_c)).

    Parameters
    ----------
    speed_mps : float or array
        Ego speed v [m/s].
    offset_m : float or array
        Lateral offset h to clear [m].
    mu, g : float or array
        Friction coefficient and gravity [m/s^2].
    reaction_s : float or array
        Time t_r before the ego acts, from the obstacle's appearance [s].
    lead_speed_mps, lead_decel_mps2, lead_brake_after_s : float or array
        A moving lead's speed v_o [m/s], its deceleration a_o [m/s^2] (0: it
        keeps its speed) from `lead_brake_after_s` [s] after it appears, to a stop.
    """
    v, vo, ao, tb = (
        np.asarray(x, dtype=float) for x in (speed_mps, lead_speed_mps, lead_decel_mps2, lead_brake_after_s)
    )
    t_c = np.asarray(reaction_s, dtype=float) + lateral_time_s(offset_m, mu, g)
    return _out(np.maximum(v * t_c - _lead_x(t_c, vo, ao, tb), 0.0))


def relative_stopping_distance_m(
    speed_mps, decel_mps2, reaction_s, lead_speed_mps=0.0, lead_decel_mps2=0.0, lead_brake_after_s=0.0
):
    """Gap the ego needs to avoid a lead (or a standing obstacle) by braking alone [m].

    The ego drives at v for t_r, then brakes at a to a stop; the lead drives at
    v_o, and from t_b brakes at a_o to a stop (a_o = 0: never). The gap
    shrinks by D(t) = x_e(t) - x_o(t); the ego avoids the lead when the
    initial gap exceeds max over t >= 0 of D(t). Both speeds are piecewise
    linear in t with breaks at 0, t_r, t_r + v / a, t_b, t_b + v_o / a_o, so
    D is piecewise quadratic and its maximum is at a break or where the
    relative speed v_e - v_o changes sign between two breaks (a linear root):
    closed form, evaluated at those few times. For v_o = 0 this is the stopping
    distance v t_r + v^2 / (2 a). Broadcasts over numpy arrays.

    Parameters
    ----------
    speed_mps : float or array
        Ego speed v [m/s].
    decel_mps2 : float or array
        Ego deceleration a [m/s^2] (> 0): mu g at the friction limit.
    reaction_s : float or array
        Time t_r from the lead's appearance to the ego's braking [s].
    lead_speed_mps, lead_decel_mps2, lead_brake_after_s : float or array
        The lead's speed v_o [m/s], deceleration a_o [m/s^2] and the time t_b
        [s] after its appearance at which it starts braking.
    """
    return _out(_max_shrink(speed_mps, decel_mps2, reaction_s, lead_speed_mps, lead_decel_mps2, lead_brake_after_s))


def _max_shrink(speed, decel, reaction, lead_speed, lead_decel, lead_brake_after, until=np.inf):
    """max over 0 <= t <= until of x_e(t) - x_o(t), at least 0 (`relative_stopping_distance_m`'s method)."""
    v, a, tr, vo, ao, tb, until = np.broadcast_arrays(
        *(np.asarray(x, dtype=float) for x in (speed, decel, reaction, lead_speed, lead_decel, lead_brake_after, until))
    )
    ego_stop = np.where(a > 0, tr + v / np.where(a > 0, a, 1.0), np.inf)
    lead_stop = np.where(ao > 0, tb + vo / np.where(ao > 0, ao, 1.0), np.inf)
    finite = np.maximum(
        np.where(np.isfinite(ego_stop), ego_stop, 0.0), np.where(np.isfinite(lead_stop), lead_stop, 0.0)
    )
    end = np.where(np.isfinite(until), until, np.maximum(np.maximum(finite, tr), tb))
    breaks = np.stack([np.zeros_like(v), tr, ego_stop, tb, lead_stop, end], axis=-1)
    breaks = np.sort(np.minimum(breaks, end[..., None]), axis=-1)
    v, a, tr, vo, ao, tb = (x[..., None] for x in (v, a, tr, vo, ao, tb))

    def ego_x(t):
        tau = np.clip(t - tr, 0.0, np.where(a > 0, v / np.where(a > 0, a, 1.0), np.inf))
        return v * np.minimum(t, tr) + v * tau - 0.5 * a * tau**2

    def relative_v(t):
        return np.maximum(v - a * np.maximum(t - tr, 0.0), 0.0) - _lead_v(t, vo, ao, tb)

    r = relative_v(breaks)
    t0, t1, r0, r1 = breaks[..., :-1], breaks[..., 1:], r[..., :-1], r[..., 1:]
    crossing = (r0 > 0) & (r1 <= 0)
    roots = np.where(crossing, t0 + r0 * (t1 - t0) / np.where(crossing, r0 - r1, 1.0), t0)
    times = np.concatenate([breaks, roots], axis=-1)
    shrink = ego_x(times) - _lead_x(times, vo, ao, tb)
    return np.maximum(shrink.max(axis=-1), 0.0)


ANGLES_RAD = np.radians(np.linspace(0.0, 89.9, 900))  # braking share of the friction circle, for the search


def combined_clear_distance_m(
    speed_mps, offset_m, mu, g, reaction_s, lead_speed_mps=0.0, lead_decel_mps2=0.0, lead_brake_after_s=0.0
):
    """Gap the ego needs to clear sideways by `offset_m` while also braking, on the friction circle [m].

    A point mass with |a| <= mu g that must reach the offset h before the gap
    closes does best with a constant acceleration direction (Pontryagin: the
    velocity costates are (T - t) times constant ones, so the optimal
    direction does not turn): a_y = mu g cos theta sideways, a_x = mu g sin
    theta braking, after the reaction time t_r. It reaches h at
    t_c = t_r + sqrt(2 h / (mu g cos theta)); the gap needed is the largest
    shrinkage x_e(t) - x_o(t) for t <= t_c, minimised over theta (searched on
    0.1 degree steps from 0 to 89.9; a direction that stops the ego before it
    gets there does not count: that is braking). theta = 0 is
    `lateral_clear_distance_m`; so the result is never larger. For a
    standing obstacle and no reaction time, v sqrt(2 h / (mu g cos theta)) -
    h tan theta. Broadcasts over numpy arrays.

    Parameters
    ----------
    speed_mps : float or array
        Ego speed v [m/s].
    offset_m : float or array
        Lateral offset h to clear [m].
    mu, g : float or array
        Friction coefficient and gravity [m/s^2].
    reaction_s : float or array
        Time t_r before the ego acts, from the obstacle's appearance [s].
    lead_speed_mps, lead_decel_mps2, lead_brake_after_s : float or array
        A moving lead's speed v_o [m/s], its deceleration a_o [m/s^2] (0: it
        keeps its speed) from `lead_brake_after_s` [s] after it appears, to a stop.
    """
    inputs = (speed_mps, offset_m, mu, g, reaction_s, lead_speed_mps, lead_decel_mps2, lead_brake_after_s)
    args = np.broadcast_arrays(*(np.asarray(x, dtype=float) for x in inputs))
    v, h, mu, g, tr, vo, ao, tb = (x[..., None] for x in args)
    friction = mu * g
    along, across = friction * np.sin(ANGLES_RAD), friction * np.cos(ANGLES_RAD)
    t_h = np.sqrt(2.0 * np.maximum(h, 0.0) / across)
    shrink = _max_shrink(v, along, tr, vo, ao, tb, until=tr + t_h)
    stops_first = along * t_h >= v
    return _out(np.where(stops_first, np.inf, shrink).min(axis=-1))


@dataclasses.dataclass(frozen=True)
class SideFeasibility:
    """Steering to one side: whether it is free, the offset to clear [m], the gap it needs [m] and the margin [m].

    `distance_m`, `margin_m`: steering alone (`lateral_clear_distance_m`);
    `combined_distance_m`, `combined_margin_m`: steering while braking on the
    friction circle (`combined_clear_distance_m`).
    """

    side: str
    free: bool
    reason: str
    offset_m: float
    distance_m: float
    margin_m: float
    combined_distance_m: float
    combined_margin_m: float

    def to_dict(self) -> dict:
        """The fields as a JSON-ready dict."""
        return dataclasses.asdict(self)


@dataclasses.dataclass(frozen=True)
class Feasibility:
    """Whether an episode's obstacle can be avoided at all, by braking or by steering (module docstring).

    Attributes
    ----------
    applicable : bool
        False when the spec's obstacle is of a kind not covered (cut-in,
        cut-out) or nothing stands in the ego's path; then the numbers are
        NaN and `feasible` is None.
    feasible : bool or None
        can_brake or can_steer or can_combine.
    reason : str
        One sentence saying why.
    actor_index, actor_kind
        The actor assessed (its index in `spec.actors`).
    speed_mps, lead_speed_mps, gap_m, reaction_s, detection_s
        Ego speed, the lead's speed, the gap at appearance, the total reaction
        time t_r (spec reaction plus the detection latency) and that latency: 0 for
        an actor's appearance (the runner decides in the step it appears), up to one
        traffic step for a lead's braking that begins between steps.
    stopping_distance_m, brake_margin_m, can_brake
        The gap braking at mu g needs, the gap minus it, and whether positive.
    spec_brake_mps2, spec_stopping_distance_m, spec_brake_margin_m
        The same at the spec's `avoidance.brake_mps2` (capped at mu g).
    sides : tuple of SideFeasibility
        Left and right.
    can_steer : bool
        Some free side has a positive steering-alone margin.
    can_combine : bool
        Some free side has a positive braking-while-steering margin (implied
        by can_steer: that is its theta = 0; it needs a few tenths of a metre less).
    """

    applicable: bool
    feasible: bool | None
    reason: str
    actor_index: int | None = None
    actor_kind: str | None = None
    speed_mps: float = float("nan")
    lead_speed_mps: float = float("nan")
    gap_m: float = float("nan")
    reaction_s: float = float("nan")
    detection_s: float = float("nan")
    mu: float = float("nan")
    stopping_distance_m: float = float("nan")
    brake_margin_m: float = float("nan")
    can_brake: bool = False
    spec_brake_mps2: float = float("nan")
    spec_stopping_distance_m: float = float("nan")
    spec_brake_margin_m: float = float("nan")
    sides: tuple[SideFeasibility, ...] = ()
    can_steer: bool = False
    can_combine: bool = False

    def side(self, name: str) -> SideFeasibility:
        """The `SideFeasibility` of side `name` ("left" or "right")."""
        return next(s for s in self.sides if s.side == name)

    def to_dict(self) -> dict:
        """JSON-ready: NaN becomes None, the sides a dict by name."""
        out = {}
        for field in dataclasses.fields(self):
            value = getattr(self, field.name)
            if field.name == "sides":
                value = {s.side: s.to_dict() for s in value}
            elif isinstance(value, float) and value != value:
                value = None
            out[field.name] = value
        return out


def _size(kind: str) -> tuple[float, float]:
    actor = ACTORS.get(kind)
    return actor.length_m, actor.width_m


def _beside(actor: ActorSpec) -> float | None:
    """Where `actor` keeps itself beside the ego along the road [m] (`Actor.beside_ego_m`), None if it does not."""
    return ACTORS.get(actor.kind).beside_ego_m(actor)


def _lateral_overlap_m(spec: ScenarioSpec, actor: ActorSpec, params: VehicleParams) -> float:
    """Half widths of ego and actor minus the distance of their lane centres [m]; > 0: in the ego's path."""
    w = spec.road.lane_width_m
    dy = abs(lane_centre(spec.actor_lane(actor), w) - lane_centre(spec.ego.lane, w))
    return 0.5 * params.width + 0.5 * _size(actor.kind)[1] - dy


def _side_blockers(spec: ScenarioSpec, params: VehicleParams, side: str) -> list[int]:
    """Indices of the actors kept beside the ego on `side` (blocking ones): in
    the next lane, overlapping it along the road.
    """
    lane = spec.ego.lane + (1 if side == "left" else -1)
    found = []
    for i, actor in enumerate(spec.actors):
        offset = _beside(actor)
        if offset is None or spec.actor_lane(actor) != lane:
            continue
        along = abs(offset + body_centre_offset(params))  # its centre from the ego body's centre
        if along < 0.5 * (params.length + _size(actor.kind)[0]) + spec.avoidance.clearance_m:
            found.append(i)
    return found


def _not_applicable(reason: str, index=None, kind=None) -> Feasibility:
    return Feasibility(applicable=False, feasible=None, reason=reason, actor_index=index, actor_kind=kind)


def feasibility(spec: ScenarioSpec, params: VehicleParams, traffic_beside_blocks: bool = True) -> Feasibility:
    """Whether `spec`'s first obstacle in the ego's path can be avoided at all, by braking or steering.

    The first actor that does not keep beside the ego (a `blocking` one) decides:
    a covered kind (`covered_kinds`) in the ego's path is assessed, one beside it
    is skipped, any other kind (cut-in, cut-out) makes the result `applicable=False`.
    Friction `road.mu`; `params` gives the ego's size and g. Other traffic is
    ignored, except that with `traffic_beside_blocks` the car that
    `traffic.beside` puts alongside the ego at its speed closes that side, as a
    blocking actor does.
    """
    assessed = None
    skipped = []
    for index, actor in enumerate(spec.actors):
        if _beside(actor) is not None:
            continue
        if ACTORS.get(actor.kind).lead_motion(actor) is None:
            return _not_applicable(
                f"actor {index} is a {actor.kind}: only {', '.join(covered_kinds())} are covered", index, actor.kind
            )
        if _lateral_overlap_m(spec, actor, params) <= 0:
            skipped.append(index)
            continue
        assessed = index
        break
    if assessed is None and not skipped:
        return _not_applicable("the spec has no obstacle (no actor other than blocking ones)")
    if assessed is None:
        beside = f" (actors {', '.join(map(str, skipped))} stand beside it)" if skipped else ""
        return _not_applicable(f"no actor stands in the ego's path{beside}")
    actor = spec.actors[assessed]
    motion = ACTORS.get(actor.kind).lead_motion(actor)
    mu, g = spec.road.mu, params.g
    v = spec.ego.speed_kmh / 3.6
    vo, ao = motion.speed_mps, motion.decel_mps2  # a standing obstacle: both 0
    # The lead's linear brake ramp as a step at its middle: same speed after it, 0.06 m ahead for a 0.5 s ramp
    # at 6 m/s^2 (a_o T^2 / 24), slightly optimistic for the ego.
    tb = motion.brake_after_s + 0.5 * motion.ramp_s if ao > 0 else 0.0
    gap = actor.ttc_s * max(v - vo, 0.0) if actor.ttc_s > 0 else actor.distance_m  # as the actors place themselves
    # The runner decides in the traffic step an actor appears, placed `gap` ahead then: the first steering
    # command is the next control tick's (measured: 2.0083 s for an obstacle appearing at 2.0 s, 120 Hz ticks).
    # A lead's braking, which begins brake_after_s after that step, is seen at the first traffic step at or after it.
    detection = 0.0
    reaction = spec.avoidance.reaction_s
    if v <= vo and ao > 0:
        step = 1.0 / spec.rates.traffic_hz
        detection = math.ceil(motion.brake_after_s / step - 1e-9) * step - motion.brake_after_s
        reaction += detection + motion.brake_after_s  # nothing to react to until the lead brakes
    lead = dict(lead_speed_mps=vo, lead_decel_mps2=ao, lead_brake_after_s=tb)
    stop = relative_stopping_distance_m(v, mu * g, reaction, **lead)
    spec_brake = min(spec.avoidance.brake_mps2, mu * g)
    spec_stop = relative_stopping_distance_m(v, spec_brake, reaction, **lead)
    can_brake = gap - stop > 0

    w = spec.road.lane_width_m
    y_ego, y_obs = lane_centre(spec.ego.lane, w), lane_centre(spec.actor_lane(actor), w)
    half = 0.5 * params.width + 0.5 * _size(actor.kind)[1] + spec.avoidance.clearance_m
    sides = []
    for side in SIDES:
        sign = 1.0 if side == "left" else -1.0
        offset = half + sign * (y_obs - y_ego)
        lanes_there = spec.road.lanes - 1 - spec.ego.lane if side == "left" else spec.ego.lane
        room = (spec.road.lanes * w - y_ego if side == "left" else y_ego) - 0.5 * params.width
        blockers = _side_blockers(spec, params, side)
        if lanes_there < 1:
            free, why = False, "no lane on that side"
        elif blockers:
            free, why = False, f"blocking actor(s) {', '.join(map(str, blockers))} beside the ego"
        elif traffic_beside_blocks and spec.traffic.beside == side:
            free, why = False, "traffic.beside drives a car alongside the ego there"
        elif offset > room:
            free, why = False, f"the offset {offset:.2f} m leaves the road ({room:.2f} m of room)"
        else:
            free, why = True, "a lane is free"
        distance = lateral_clear_distance_m(v, offset, mu, g, reaction, **lead)
        combined = combined_clear_distance_m(v, offset, mu, g, reaction, **lead)
        sides.append(
            SideFeasibility(
                side,
                free,
                why,
                float(offset),
                float(distance),
                float(gap - distance),
                float(combined),
                float(gap - combined),
            )
        )
    can_steer = any(s.free and s.margin_m > 0 for s in sides)
    can_combine = any(s.free and s.combined_margin_m > 0 for s in sides)
    feasible = bool(can_brake or can_steer or can_combine)
    ways = (("braking", can_brake), ("steering", can_steer), ("braking while steering", can_combine and not can_steer))
    ways = [name for name, ok in ways if ok]
    best = max((s.margin_m for s in sides if s.free), default=float("nan"))
    reason = (
        f"{actor.kind} {gap:.1f} m ahead at {v * 3.6:.0f} km/h: "
        + (f"avoidable by {' and '.join(ways)}" if ways else "unavoidable")
        + f" (brake margin {gap - stop:.2f} m, best free steer margin "
        + (f"{best:.2f} m)" if best == best else "none: no free side)")
    )
    return Feasibility(
        applicable=True,
        feasible=feasible,
        reason=reason,
        actor_index=assessed,
        actor_kind=actor.kind,
        speed_mps=v,
        lead_speed_mps=vo,
        gap_m=float(gap),
        reaction_s=reaction,
        detection_s=detection,
        mu=mu,
        stopping_distance_m=float(stop),
        brake_margin_m=float(gap - stop),
        can_brake=bool(can_brake),
        spec_brake_mps2=spec_brake,
        spec_stopping_distance_m=float(spec_stop),
        spec_brake_margin_m=float(gap - spec_stop),
        sides=tuple(sides),
        can_steer=can_steer,
        can_combine=can_combine,
    )


@dataclasses.dataclass(frozen=True)
class PhysicalLimit:
    """The point-mass friction-circle limit of an episode: the least gap from which any controller could avoid.

    Read from `feasibility` (docs/feasibility.md, "The limit in every
    verdict"): the same optimistic point mass with |a| <= mu g after the
    reaction time, so that no real car can avoid from closer.

    Attributes
    ----------
    applicable : bool
        False when the feasibility bound does not apply (`Feasibility.applicable`); then the numbers are NaN.
    reason : str
        `Feasibility.reason`.
    gap_m : float
        The gap at the obstacle's appearance, ego front to its rear [m].
    brake_m : float
        The least gap braking alone needs [m] (`relative_stopping_distance_m` at mu g).
    steer_m, combined_m : float
        The least gap steering alone and steering while braking need [m], over the free sides (inf: no side is
        free, `lateral_clear_distance_m`, `combined_clear_distance_m`).
    distance_m : float
        The least of the three: the limit [m].
    way : str
        The way that reaches it: "braking", "steering and braking to the left", ...
    margin_m : float
        gap_m - distance_m [m]: > 0, the episode was that far beyond the limit (avoidable); <= 0, inside it.
    latest_trigger_ttc_s : float
        The latest time to collision at which an ideal controller acting at once could still avoid
        (distance_m without the reaction's travel over the closing speed) [s]; NaN for a lead that brakes,
        whose closing is not uniform in time.
    clearance_m : float
        The gap the limit keeps from the obstacle when it steers past (`avoidance.clearance_m`) [m].
    """

    applicable: bool
    reason: str
    gap_m: float = float("nan")
    brake_m: float = float("nan")
    steer_m: float = float("nan")
    combined_m: float = float("nan")
    distance_m: float = float("nan")
    way: str = ""
    margin_m: float = float("nan")
    latest_trigger_ttc_s: float = float("nan")
    clearance_m: float = float("nan")

    def to_dict(self) -> dict:
        """JSON-ready: NaN and infinity become None."""
        return {
            field.name: (
                None if isinstance(value := getattr(self, field.name), float) and not np.isfinite(value) else value
            )
            for field in dataclasses.fields(self)
        }

    def words(self, collided: bool, min_clearance_m: float | None = None) -> str:
        """The episode's outcome against the limit, in words: "avoided 7.4 m from the limit", "hit although 3.2 m
        beyond the limit", "hit 1.5 m inside the limit: no controller could avoid it", or, when it passed
        closer than the limit's `clearance_m`, "missed it by 0.07 m, not the 0.5 m the limit keeps, 1.5 m
        beyond the limit". `collided`: it hit; `min_clearance_m`: its smallest gap to the actors [m] (None:
        not measured)."""
        if not self.applicable:
            return "no limit: " + self.reason
        distance = abs(self.margin_m)
        where = "beyond" if self.margin_m > 0 else "inside"
        if collided:
            if self.margin_m > 0:
                return f"hit although {distance:.1f} m beyond the limit ({self.way} from {self.distance_m:.1f} m)"
            return f"hit {distance:.1f} m inside the limit: no controller could avoid it"
        if min_clearance_m is not None and min_clearance_m < self.clearance_m:
            return (
                f"missed it by {min_clearance_m:.2f} m, not the {self.clearance_m:g} m the limit keeps, "
                f"{distance:.1f} m {where} the limit ({self.way} from {self.distance_m:.1f} m)"
            )
        where = "from" if self.margin_m >= 0 else "inside"
        return f"avoided {distance:.1f} m {where} the limit ({self.way} from {self.distance_m:.1f} m)"


def physical_limit(spec: ScenarioSpec, params: VehicleParams) -> PhysicalLimit:
    """The point-mass friction-circle limit of `spec`'s obstacle for the ego `params` (`PhysicalLimit`).

    The least of the gap braking alone needs and, over the free sides of
    `feasibility` (traffic beside the ego closing its side), the gaps steering
    alone and steering while braking need; its margin is the spec's gap minus
    it. Friction `road.mu` (`params.g`, the ego's size).
    """
    found = feasibility(spec, params)
    if not found.applicable:
        return PhysicalLimit(applicable=False, reason=found.reason)
    free = [side for side in found.sides if side.free]
    ways = {"braking": found.stopping_distance_m}
    for side in free:
        ways[f"steering to the {side.side}"] = side.distance_m
        ways[f"steering and braking to the {side.side}"] = side.combined_distance_m
    way = min(ways, key=ways.get)
    distance = ways[way]
    closing = found.speed_mps - found.lead_speed_mps
    motion = ACTORS.get(found.actor_kind).lead_motion(spec.actors[found.actor_index])
    uniform = motion.decel_mps2 <= 0.0 and closing > 0.0
    return PhysicalLimit(
        applicable=True,
        reason=found.reason,
        gap_m=found.gap_m,
        brake_m=found.stopping_distance_m,
        steer_m=min((side.distance_m for side in free), default=float("inf")),
        combined_m=min((side.combined_distance_m for side in free), default=float("inf")),
        distance_m=float(distance),
        way=way,
        margin_m=float(found.gap_m - distance),
        latest_trigger_ttc_s=(distance - closing * found.reaction_s) / closing if uniform else float("nan"),
        clearance_m=spec.avoidance.clearance_m,
    )
