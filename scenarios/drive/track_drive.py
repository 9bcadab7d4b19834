"""The out-and-back reference fitted to an ISO 3888 track, and an episode's drive along it.

The track's geometry, cone hits and gates are `swerve.scenarios.world.tracks`'s
(its module docstring has the track frame); here the reference is fitted to
its gates within the tires and the steering limits (docs/model-notes.md M26),
cached, and the scenario's controller designs its law for it before the episode.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import math
from pathlib import Path

import numpy as np

from swerve.control import cache
from swerve.control.actuators import ActuatorLimits
from swerve.control.controllers.lpv import LpvController
from swerve.control.design import DEFAULT_DESIGN, plant_family
from swerve.control.double_lane_change import DoubleLaneChangeSpec, build, shoot
from swerve.control.library import DRY_ROAD_DESIGN
from swerve.control.reference import ManeuverSpec, cruise_inputs, reference_maneuver
from swerve.control.synthesis import SynthesisInfeasible
from swerve.scenarios.world.geometry import front_ahead_m, lane_centre
from swerve.scenarios.world.tracks import CourseMonitor, Track, corners, gate_margin, track_for
from swerve.vehicle import VehicleParams
from swerve.vehicle.state import STEER, U, V, X

#: The fitting's search grid: where in its free section (share of the section's length) each lane change's
#: steering is centred, and its period as a multiple of the friction-limited estimate `shortest_period_s`.
CENTRE_SHARES = (0.35, 0.5, 0.65, 0.8)


PERIOD_FACTORS = (0.9, 1.0, 1.15, 1.3)


@dataclasses.dataclass(frozen=True)
class TrackFit:
    """The reference fitted to a track at one entry speed, or why there is none.

    `spec` starts with the front bumper at `start_x_m` of the track (where the
    throttle is released, or section 1's start), `amplitudes_rad` its four
    steering lobes (`swerve.control.double_lane_change`); `margin_m` is the least
    corner-to-limit distance of the reference itself; `reason` is None when a
    reference was found.
    """

    spec: DoubleLaneChangeSpec | None
    amplitudes_rad: tuple | None
    start_x_m: float
    margin_m: float
    reason: str | None


def _steering_fits(reference, limits) -> bool:
    steer = reference.inputs[:, STEER]
    rate = np.abs(np.diff(steer)) / reference.spec.dt_s
    return bool(np.max(np.abs(steer)) <= limits.steer_max_rad and np.max(rate) <= limits.steer_rate_max_radps)


def fit_reference(track: Track, speed_kmh: float, side: str, params: VehicleParams, dt_s: float, limits) -> TrackFit:
    """The out-and-back reference whose body keeps farthest inside the gates, within the steering limits.

    For `track` at entry speed `speed_kmh` [km/h], first lane change to `side`,
    on the car `params`, integrated every `dt_s` [s], within the actuator `limits`.

    A search over where each lane change is centred in its free section and
    how long its steering lasts (`CENTRE_SHARES`, `PERIOD_FACTORS`), the first
    lane change on its own, then the way back with the first fixed; each
    candidate is shot on the nonlinear model (`swerve.control.double_lane_change`).
    The result is cached on disk, keyed by the track, the speed, the car,
    the limits and this file's source. Coasting after the release point, else
    the cruise torque of the entry speed held.
    """
    # the cache key hashes vehicle/ and control/; the search is this file's: its source is part of the key too
    source = hashlib.sha256(Path(__file__).read_bytes()).hexdigest()[:16]
    key = cache.cache_key(
        "track-fit",
        track=track,
        speed_kmh=speed_kmh,
        side=side,
        params=params,
        dt_s=dt_s,
        limits=limits,
        grid=(CENTRE_SHARES, PERIOD_FACTORS),
        source=source,
    )
    stored = cache.load(
        key,
        {
            "fit": cache.Field(
                shape=(), kind="json", json_keys=("spec", "amplitudes_rad", "start_x_m", "margin_m", "reason")
            )
        },
    )
    if stored is not None:
        return _fit_from_json(str(stored["fit"]))
    fit = _search(track, speed_kmh, side, params, dt_s, limits)
    cache.store(key, {"fit": np.array(_fit_to_json(fit))})
    return fit


def shortest_period_s(offset_m: float, params: VehicleParams) -> float:
    """About the shortest steering period of a lane change of `offset_m` [m] the tires allow [s].

    A sine period of lateral acceleration of peak a moves the car a T^2 / (2 pi)
    sideways; with a at 85 % of mu g, T = sqrt(2 pi offset / (0.85 mu g)). A
    search grid's scale, not a limit: the shooting decides what is feasible.
    """
    return math.sqrt(2.0 * math.pi * offset_m / (0.85 * params.mu * params.g))


def _reference_start(track: Track, speed_mps: float, params: VehicleParams) -> tuple[float, float, float]:
    """(track x of the front bumper, track x of the centre of gravity, front torque [N m]) where the reference begins.

    It begins where the throttle is released (else at section 1) and coasts
    from there, or holds the entry speed's cruise torque when the throttle is held.
    """
    start_x = max(track.release_m, 0.0)
    torque = 0.0 if math.isfinite(track.release_m) else float(cruise_inputs(speed_mps, params)[1][1])
    return start_x, start_x - front_ahead_m(params), torque


def _search(track: Track, speed_kmh, side, params, dt_s, limits) -> TrackFit:
    v = speed_kmh / 3.6
    start_x, cg_start, torque = _reference_start(track, v, params)  # cg_start: the centre of gravity at t = 0
    first, middle, last = track.gates
    periods = [factor * shortest_period_s(track.offset_m, params) for factor in PERIOD_FACTORS]
    to_track = np.array([1.0, 1.0 if side == "left" else -1.0])

    def margin(reference, gates):
        return gate_margin(corners(reference.states, params) * to_track + [cg_start, 0.0], gates)

    def timings(after, before, earliest_s):
        """(start, period) of lane changes centred between gates `after` and
        `before`, starting at earliest_s or later.
        """
        gap = before.x_start_m - after.x_end_m
        for centre in CENTRE_SHARES:
            for period in periods:
                start = (after.x_end_m + centre * gap - cg_start) / v - period / 2
                if start >= earliest_s:
                    yield start, period

    best = (-math.inf, None)
    for start, period in timings(first, middle, 0.0):
        spec = ManeuverSpec(
            speed_kmh=speed_kmh,
            offset_m=track.offset_m,
            side=side,
            start_s=start,
            period_s=period,
            duration_s=max((middle.x_end_m + params.length - cg_start) / v, start + period),
            dt_s=dt_s,
        )
        try:
            reference = reference_maneuver(spec, params, use_cache=False)
        except RuntimeError:
            continue
        if _steering_fits(reference, limits):
            best = max(best, (margin(reference, (first, middle)), reference), key=lambda b: b[0])
    if best[1] is None:
        return TrackFit(
            None,
            None,
            start_x,
            -math.inf,
            f"no lane change into the middle lane within the tires and the steering limits at {speed_kmh:g} km/h",
        )
    out = best[1]
    guess = np.concatenate([out.amplitudes_rad, -out.amplitudes_rad])
    best = (-math.inf, None)
    for back, period in timings(middle, last, out.spec.start_s + out.spec.period_s):
        spec = DoubleLaneChangeSpec(
            speed_kmh,
            track.offset_m,
            side,
            out.spec.start_s,
            out.spec.period_s,
            back,
            period,
            max((track.length_m + params.length - cg_start) / v, back + period),
            torque,
            dt_s,
        )
        try:
            amplitudes = shoot(spec, params, guess)
        except RuntimeError:
            continue
        reference = build(spec, params, amplitudes)
        if _steering_fits(reference, limits):
            best = max(best, (margin(reference, track.gates), (spec, amplitudes)), key=lambda b: b[0])
    if best[1] is None:
        return TrackFit(
            None,
            None,
            start_x,
            -math.inf,
            f"no lane change back within the tires and the steering limits at {speed_kmh:g} km/h",
        )
    return TrackFit(best[1][0], tuple(float(a) for a in best[1][1]), start_x, best[0], None)


def _fit_to_json(fit: TrackFit) -> str:
    return json.dumps(
        {
            "spec": None if fit.spec is None else dataclasses.asdict(fit.spec),
            "amplitudes_rad": fit.amplitudes_rad,
            "start_x_m": fit.start_x_m,
            "margin_m": fit.margin_m if math.isfinite(fit.margin_m) else None,
            "reason": fit.reason,
        }
    )


def _fit_from_json(text: str) -> TrackFit:
    data = json.loads(text)
    spec = None if data["spec"] is None else DoubleLaneChangeSpec(**data["spec"])
    amplitudes = None if data["amplitudes_rad"] is None else tuple(data["amplitudes_rad"])
    margin = -math.inf if data["margin_m"] is None else data["margin_m"]
    return TrackFit(spec, amplitudes, data["start_x_m"], margin, data["reason"])


def fixed_reference(
    track: Track, speed_kmh: float, side: str, params: VehicleParams, dt_s: float, period_s: float
) -> TrackFit:
    """Both lane changes with steering period `period_s` [s], meeting in the middle of the middle gate (no search).

    For `track` at `speed_kmh` [km/h], first to `side`, on the car `params`, integrated every `dt_s` [s].

    The first lane change ends, and the way back begins, as the centre of
    gravity passes the middle of section 3: the gentlest out-and-back through
    that gate's centre for this period, for comparison with the fitted one.
    """
    v = speed_kmh / 3.6
    start_x, cg_start, torque = _reference_start(track, v, params)
    middle = track.gates[1]
    turn_s = ((middle.x_start_m + middle.x_end_m) / 2 - cg_start) / v
    try:
        if turn_s < period_s:
            raise ValueError(f"at {speed_kmh:g} km/h its first lane change would start before the track")
        spec = DoubleLaneChangeSpec(
            speed_kmh,
            track.offset_m,
            side,
            turn_s - period_s,
            period_s,
            turn_s,
            period_s,
            max((track.length_m + params.length - cg_start) / v, turn_s + period_s),
            torque,
            dt_s,
        )
        amplitudes = shoot(spec, params)
    except (ValueError, RuntimeError) as error:
        return TrackFit(None, None, start_x, -math.inf, f"no {period_s:g} s lane changes on this track: {error}")
    to_track = np.array([1.0, 1.0 if side == "left" else -1.0])
    placed = corners(build(spec, params, amplitudes).states, params) * to_track + [cg_start, 0.0]
    return TrackFit(spec, tuple(float(a) for a in amplitudes), start_x, gate_margin(placed, track.gates), None)


def track_fit(spec, track: Track, params: VehicleParams) -> TrackFit:
    """The reference fit of the scenario `spec`'s track `track` for the car `params`: searched (`fit_reference`)
    when its `track.steer_period_s` is "auto", else with that period (`fixed_reference`)."""
    t, speed, dt = spec.track, spec.ego.speed_kmh, spec.integration_dt_s
    if t.steer_period_s == "auto":
        return fit_reference(track, speed, t.side, params, dt, ActuatorLimits())
    return fixed_reference(track, speed, t.side, params, dt, float(t.steer_period_s))


def track_reference(spec, params: VehicleParams):
    """(the reference an episode of the track scenario `spec` drives, None) or (None, why there is none).

    The same fit as the episode's (`TrackDrive`), from the same cache: what a
    comparison verifies a controller's law on (`swerve.scenarios.suite.compare`).
    """
    fit = track_fit(spec, track_for(spec.track, params), params)
    if fit.spec is None:
        return None, fit.reason
    return build(fit.spec, params, fit.amplitudes_rad), None


class TrackDrive:
    """An episode's track: its reference and law made before the episode, its start, its monitor.

    The track is placed so that the reference begins on a traffic step: the
    ego's front reaches its start point (where the throttle is released, or
    section 1) `spec.track.start_m` after the start, rounded up to the next
    step. A controller that does not avoid ("none") drives on in lane.
    """

    def __init__(self, spec, planner, params: VehicleParams, ego):
        self.spec, self.params = spec, params
        t = spec.track
        self.track = track_for(t, params)
        self.fit = track_fit(spec, self.track, params)
        self.maneuver, self.design_reason, self.design_tier = None, None, None
        if self.fit.spec is not None and planner.controller.avoids:
            self._design(planner.controller, build(self.fit.spec, params, self.fit.amplitudes_rad))
        hz, v = spec.rates.traffic_hz, spec.ego.speed_kmh / 3.6
        self.start_s = math.ceil((t.start_m + self.fit.start_x_m) / v * hz - 1e-9) / hz
        front = float(ego.state[X]) + front_ahead_m(params)
        lane_y = lane_centre(spec.ego.lane, spec.road.lane_width_m)
        self.monitor = CourseMonitor(self.track, front + v * self.start_s - self.fit.start_x_m, lane_y, t.side, params)
        self.started = False

    def _design(self, controller, reference) -> None:
        """The controller's law for the track's reference; an LPV design for dry roads when the robust one fails.

        A track is driven near the friction limit of its road: a gain robust
        down to mu 0.6 may not exist for it, as for the library's fastest lane
        changes (`swerve.control.library.DESIGN_TIERS`, the same fallback).
        """
        tiers = [controller]
        if isinstance(controller, LpvController) and controller.options == DEFAULT_DESIGN:
            tiers.append(LpvController(DRY_ROAD_DESIGN))
        reasons = []
        for tier in tiers:
            try:
                self.maneuver = (reference, tier.design(reference, self.params))
            except SynthesisInfeasible as error:
                checks = str(error).split("; ")  # a verification names every failed check: the first two tell
                reasons.append("; ".join(checks[:2]) + (f" and {len(checks) - 2} more" if len(checks) > 2 else ""))
                continue
            if isinstance(tier, LpvController):  # the tier is the friction its gain is robust down to
                # the family is friction-aware: the cars the reference's peak leaves out do not count
                family = plant_family(self.params, tier.options, reference.peak_accel_mps2)
                self.design_tier = f"mu down to {min(plant.mu for _, plant in family):g}"
            return
        self.design_reason = "; ".join(reasons)

    def update(self, now: float, ego, planner) -> dict | None:
        """At the start time, hand the ego the track's plan (with the spec's perturbation); return the event."""
        if self.started or now < self.start_s - 1e-9:
            return None
        self.started = True
        if self.maneuver is None:
            reason = self.fit.reason or self.design_reason or f"controller {planner.controller.name} does not steer"
            return {"event": "track", "plan": None, "reason": reason}
        reference = ego.plan.state_at(now)
        ego.state[V] += self.spec.ego.dv0_mps
        ego.state[U] += self.spec.ego.du0_mps
        ego.set_plan(planner.avoid(now, reference[X], self.spec.ego.lane, self.maneuver))
        return {"event": "track", "plan": "out and back", "reference_margin_m": self.fit.margin_m}

    def summary(self, record: dict) -> dict:
        """The track's summary fields: the monitor's, and the reference's timing or why there is none."""
        fit = self.fit
        timing = (
            None
            if fit.spec is None
            else {
                key: getattr(fit.spec, key) for key in ("out_start_s", "out_period_s", "back_start_s", "back_period_s")
            }
        )
        margin = None if math.isinf(fit.margin_m) else fit.margin_m
        reference = {
            "timing_s": timing,
            "margin_m": margin,
            "design": self.design_tier,
            "reason": fit.reason or self.design_reason,
        }
        return {**self.monitor.summary(record), "track_reference": reference}
