"""Avoidance planning: when to trigger, which side, and the plans handed to the ego.

Every law the episode can need is designed before it starts (`Planner.prepare`):
the cruise gain at the ego's speed, the lane change to each side the road
allows with the law the scenario's controller designs for it, the cruise gains
at the speeds a maneuver ends with, and the one that holds a stopped car. The
episode only looks them up.

Trigger: only an actor in the ego's path (ahead of its front, overlapping its
width) counts. Side choice ("auto"): the lane `lanes` over is free when, over
the maneuver's duration T (steering period plus settling), no vehicle in it or
in a lane crossed on the way, the actors included, comes closer to the ego than
`min_gap_m` bumper to bumper, both moving at their current speeds (the smallest
|x_o(t) - x_e(t)| over t in [0, T] of two uniform motions). Of the free lanes
the one whose closest approach is largest wins; left wins a tie (the overtaking
side). No free lane: brake in lane at `brake_mps2`, reported as side "brake".
"""

from __future__ import annotations

import math

import numpy as np

from swerve.control.actuators import ActuatorLimits
from swerve.control.controllers import Controller
from swerve.control.controllers.lpv import LpvController
from swerve.control.design import CRUISE_REFERENCE_S
from swerve.control.laws import StaticGainLaw
from swerve.control.reference import ManeuverSpec, cruise_inputs, reference_maneuver, straight_reference
from swerve.vehicle import VehicleParams
from swerve.vehicle.state import OMEGA_F, OMEGA_R, U, V, X, Y

from .ego import EgoModel, Plan
from .geometry import Body, front_x, lane_centre, lane_of
from .spec import EGO_START_X_M, ScenarioSpec

CRUISE_HORIZON_S = 3.0  # a cruise plan is renewed before it runs out
SLOWEST_CRUISE_DESIGN_MPS = 5.0  # below this the cruise gain of 5 m/s is used (a stopped car)
SIDES = {"left": 1, "right": -1}


def in_path(state, params, body: Body, margin_m=0.3) -> bool:
    """The body is ahead of the ego's front and overlaps its width (plus a margin)."""
    ahead = body.x + body.length / 2 > front_x(state, params)
    return ahead and abs(body.y - state[Y]) < (params.width + body.width) / 2 + margin_m


def time_to_collision(state, params, body: Body) -> float:
    """Gap from the ego's front to the body's rear over the closing speed [s] (inf if opening)."""
    gap = body.x - body.length / 2 - front_x(state, params)
    closing = state[V] - body.speed
    if gap <= 0.0:
        return 0.0
    return gap / closing if closing > 1e-9 else float("inf")


def closest_approach(ego_x, ego_speed, other: Body, horizon_s: float) -> float:
    """Smallest centre distance along x between the ego and `other` over [0, horizon_s]."""
    gap0 = other.x - ego_x
    rate = other.speed - ego_speed
    gap_end = gap0 + rate * horizon_s
    if gap0 * gap_end <= 0.0:
        return 0.0
    return min(abs(gap0), abs(gap_end))


def target_lane(spec: ScenarioSpec, lane: int, side: str) -> int | None:
    """The lane `avoidance.lanes` over to `side`, None when the road has no such lane."""
    target = lane + SIDES[side] * spec.avoidance.lanes
    return target if 0 <= target < spec.road.lanes else None


def choose_side(spec: ScenarioSpec, ego_x, ego_speed, ego_length, lane, others, maneuver_s) -> str:
    """'left', 'right' or 'brake' (module docstring); spec.avoidance.side restricts the candidates.

    `others` includes the actors; every lane the maneuver crosses must be free.
    """
    wanted = spec.avoidance.side
    width, lanes = spec.road.lane_width_m, spec.road.lanes
    clearance = {}
    for side, sign in SIDES.items():
        if target_lane(spec, lane, side) is None or (wanted != "auto" and side != wanted):
            continue
        crossed = {lane + sign * k for k in range(1, spec.avoidance.lanes + 1)}
        worst = np.inf
        for other in others:
            if lane_of(other.y, width, lanes) in crossed:
                bodies = (ego_length + other.length) / 2
                worst = min(worst, closest_approach(ego_x, ego_speed, other, maneuver_s) - bodies)
        if worst >= spec.avoidance.min_gap_m:
            clearance[side] = worst
    if not clearance:
        return "brake"
    return max(clearance, key=lambda side: (clearance[side], side == "left"))


class Planner:
    """Builds the ego's plans from laws designed before the episode (module docstring).

    The scenario's controller tracks the avoidance maneuver; lane keeping and
    braking in lane use the nominal LPV cruise gain, whatever the controller.
    """

    def __init__(self, spec: ScenarioSpec, params: VehicleParams, controller: Controller):
        self.spec = spec
        self.params = params
        self.dt_s = spec.integration_dt_s
        self.controller = controller
        self.nominal = LpvController()
        self._cruise_laws: dict[float, object] = {}
        self._cruise_trims: dict[float, tuple] = {}
        self._maneuvers: dict[str, tuple] = {}  # side -> (reference, law)

    # -- before the episode -------------------------------------------------------------------
    def prepare(self) -> None:
        """Design every law the episode may need (module docstring); the episode only looks them up."""
        speed = self.spec.ego.speed_kmh / 3.6
        self._prepare_cruise(speed)
        if not self.controller.avoids:
            return
        self._prepare_cruise(0.0)  # holding the car after a stop
        steps_per_traffic_step = self.spec.rates.integration_hz // self.spec.rates.traffic_hz
        for side in self._possible_sides():
            maneuver = self.maneuver_spec(speed, side)
            reference = reference_maneuver(maneuver, self.params)
            self._maneuvers[side] = (reference, self.controller.design(reference, self.params))
            # The cruise that follows starts at the reference speed of one of its last rows.
            for end_speed in reference.states[-steps_per_traffic_step - 2 :, V]:
                self._prepare_cruise(float(end_speed))

    def _possible_sides(self) -> list[str]:
        wanted = self.spec.avoidance.side
        return [
            side
            for side in SIDES
            if target_lane(self.spec, self.spec.ego.lane, side) is not None and wanted in ("auto", side)
        ]

    @staticmethod
    def _cruise_key(speed_mps: float) -> float:
        return round(speed_mps, 1)

    def _prepare_cruise(self, speed_mps: float) -> None:
        key = self._cruise_key(speed_mps)
        if key not in self._cruise_laws:
            design_speed = max(key, SLOWEST_CRUISE_DESIGN_MPS)
            reference = straight_reference(design_speed, self.params, duration_s=CRUISE_REFERENCE_S, dt_s=self.dt_s)
            self._cruise_laws[key] = self.nominal.design(reference, self.params)

    def new_ego(self) -> EgoModel:
        """The ego of the spec cruising in its lane at its speed from x = EGO_START_X_M."""
        plan = self.cruise(0.0, EGO_START_X_M, self.spec.ego.lane, self.spec.ego.speed_kmh / 3.6)
        per_tick = self.spec.rates.integration_hz // self.spec.rates.control_hz
        ego = EgoModel(plan.states[0], self.params, self.dt_s, per_tick, ActuatorLimits())
        ego.set_plan(plan)
        ego.renew = self.continuation
        return ego

    def designs(self) -> list[dict]:
        """What designed each prepared law (`Law.identity`), with the use it was prepared for; JSON-ready."""
        cruise = [{"use": f"cruise at {key:g} m/s", **law.identity} for key, law in sorted(self._cruise_laws.items())]
        return cruise + [{"use": f"avoid {side}", **law.identity} for side, (_, law) in sorted(self._maneuvers.items())]

    # -- during the episode: look-ups only ----------------------------------------------------
    def _cruise_law(self, speed_mps: float):
        try:
            return self._cruise_laws[self._cruise_key(speed_mps)]
        except KeyError:
            raise RuntimeError(f"no cruise law was prepared for {speed_mps:.2f} m/s before the episode") from None

    def cruise(self, start_s, x_ref, lane, speed_mps) -> Plan:
        """Keep `lane` at `speed_mps` from reference position x_ref at `start_s`."""
        if speed_mps not in self._cruise_trims:  # renewals reuse the speed: solve its trim once
            self._cruise_trims[speed_mps] = cruise_inputs(speed_mps, self.params)
        state, inputs = self._cruise_trims[speed_mps]
        rows = int(round(CRUISE_HORIZON_S / self.dt_s)) + 1
        t = self.dt_s * np.arange(rows)
        states = np.repeat(state[None], rows, axis=0)
        states[:, X] = x_ref + speed_mps * t
        states[:, Y] = lane_centre(lane, self.spec.road.lane_width_m)
        law = self._cruise_law(speed_mps)
        return Plan("cruise", start_s, self.dt_s, states, np.repeat(inputs[None], rows, axis=0), law)

    def maneuver_spec(self, speed_mps, side) -> ManeuverSpec:
        """The lane change the spec asks for at `speed_mps` (designed at the speed rounded to 1 km/h)."""
        a = self.spec.avoidance
        return ManeuverSpec(
            speed_kmh=round(speed_mps * 3.6),
            offset_m=a.lanes * self.spec.road.lane_width_m,
            side=side,
            start_s=0.0,
            period_s=a.period_s,
            duration_s=a.period_s + a.settle_s,
            dt_s=self.dt_s,
        )

    def avoid(self, start_s, x_ref, lane, side) -> Plan:
        """The prepared lane change to `side`, placed at (x_ref, centre of `lane`) at `start_s`."""
        try:
            reference, law = self._maneuvers[side]
        except KeyError:
            raise RuntimeError(f"no {side} lane change was prepared before the episode") from None
        states = reference.states.copy()
        states[:, X] += x_ref
        states[:, Y] += lane_centre(lane, self.spec.road.lane_width_m)
        return Plan("avoid", start_s, self.dt_s, states, reference.inputs.copy(), law)

    def continuation(self, plan: Plan, time_s: float) -> Plan:
        """What follows `plan` from `time_s`: keep braking (or stand) after a brake, else cruise on.

        The new plan starts where the old reference is at `time_s`, so the
        tracking errors carry over unchanged; after an open-loop maneuver the
        nominal feedback resumes.
        """
        ref = plan.state_at(time_s)
        lane = lane_of(ref[Y], self.spec.road.lane_width_m, self.spec.road.lanes)
        if plan.kind == "brake":
            return self.brake(time_s, ref[X], lane, ref[V])
        return self.cruise(time_s, ref[X], lane, ref[V])

    def brake(self, start_s, x_ref, lane, speed_mps) -> Plan:
        """Brake in lane at avoidance.brake_mps2 to a stop, holding the lane.

        Position along the lane is not tracked while braking (its gain column is
        zeroed): the car should stop as soon as it can, not at a planned point.
        """
        decel = self.spec.avoidance.brake_mps2
        rows = int(round((speed_mps / decel + CRUISE_HORIZON_S) / self.dt_s)) + 1
        t = self.dt_s * np.arange(rows)
        speed = np.maximum(speed_mps - decel * t, 0.0)
        distance = np.where(speed > 0, speed_mps * t - 0.5 * decel * t**2, speed_mps**2 / (2 * decel))
        states = np.zeros((rows, 8))
        states[:, V] = speed
        states[:, OMEGA_F] = states[:, OMEGA_R] = speed / self.params.wheel_radius
        states[:, X] = x_ref + distance
        states[:, Y] = lane_centre(lane, self.spec.road.lane_width_m)
        # Brake torque for the deceleration, split by the static load share (front lr / L).
        total = -self.params.mass * decel * self.params.wheel_radius
        front = self.params.lr / self.params.wheelbase
        inputs = np.zeros((rows, 3))
        inputs[:, 1] = np.where(speed > 0, front * total, 0.0)
        inputs[:, 2] = np.where(speed > 0, (1 - front) * total, 0.0)
        cruise_law = self._cruise_law(speed_mps)
        gain = cruise_law.static_gain.copy()
        gain[:, X] = 0.0
        identity = {**cruise_law.identity, "modified": "position-along-lane column zeroed"}
        return Plan("brake", start_s, self.dt_s, states, inputs, StaticGainLaw(gain, identity))


class AvoidanceDecision:
    """The trigger rule and the choice of plan at the trigger, over the episode."""

    def __init__(self, spec: ScenarioSpec, params: VehicleParams, planner: Planner):
        self.spec = spec
        self.params = params
        self.planner = planner
        self.rule_since: float | None = None  # when the rule first held; the maneuver starts reaction_s later
        self.triggered = False
        self.outcome = {"side": None, "trigger_time_s": None, "ttc_at_trigger_s": None}

    def _rule_holds(self, now, ego: EgoModel, hazards: list[Body]) -> bool:
        a = self.spec.avoidance
        if a.trigger == "time":
            return now >= a.at_s - 1e-9
        in_the_way = [body for body in hazards if in_path(ego.state, self.params, body)]
        if not in_the_way:
            return False
        return a.trigger == "immediate" or min(
            time_to_collision(ego.state, self.params, body) for body in in_the_way
        ) <= a.ttc_s

    def update(self, now, ego: EgoModel, hazards: list[Body], traffic) -> dict | None:
        """Check the rule at `now`; at the trigger, give the ego its new plan and return the outcome.

        `hazards` are the actors' bodies, `traffic()` the engine's traffic bodies (asked for at the trigger only).
        """
        if self.triggered or not self.planner.controller.avoids:
            return None
        if self.rule_since is None and self._rule_holds(now, ego, hazards):
            self.rule_since = now
        if self.rule_since is None or now < self.rule_since + self.spec.avoidance.reaction_s - 1e-9:
            return None
        self.triggered = True
        self.outcome = self._trigger(now, ego, hazards, traffic())
        return self.outcome

    def _trigger(self, now, ego: EgoModel, hazards, traffic) -> dict:
        spec, params = self.spec, self.params
        reference = ego.plan.state_at(now)
        lane = lane_of(reference[Y], spec.road.lane_width_m, spec.road.lanes)
        speed = float(reference[V])
        ttcs = [time_to_collision(ego.state, params, body) for body in hazards]
        ttc = min(ttcs) if ttcs else None
        horizon = spec.avoidance.period_s + spec.avoidance.settle_s
        if spec.avoidance.side == "auto":
            side = choose_side(spec, ego.state[X], ego.state[V], params.length, lane, traffic + hazards, horizon)
        else:  # a forced side is taken as long as the road has the lane (the spec checked it at the start)
            side = spec.avoidance.side if target_lane(spec, lane, spec.avoidance.side) is not None else "brake"
        if side == "brake":
            plan = self.planner.brake(now, reference[X], lane, speed)
        else:
            plan = self.planner.avoid(now, reference[X], lane, side)
        ego.state[V] += spec.ego.dv0_mps
        ego.state[U] += spec.ego.du0_mps
        ego.set_plan(plan)
        ttc = None if ttc is None or math.isinf(ttc) else ttc
        return {"side": side, "trigger_time_s": now, "ttc_at_trigger_s": ttc}


def cruising_ego(spec: ScenarioSpec, params: VehicleParams, controller: Controller | None = None):
    """A prepared planner for `spec` (every law designed) and a fresh ego cruising in its lane."""
    planner = Planner(spec, params, controller or LpvController())
    planner.prepare()
    return planner.new_ego(), planner
