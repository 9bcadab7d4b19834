"""Avoidance logic: when to trigger, which side, and the plans handed to the ego.

Trigger: only an obstacle in the ego's path (ahead of its front, overlapping
its width) counts. Side choice ("auto"). The lane `lanes` over is free when,
over the maneuver's duration T (steering period plus settling), no vehicle in
it or in a lane crossed on the way, the obstacle included, comes closer to the
ego than `min_gap_m` bumper to bumper, both moving at their current speeds (the
smallest |x_o(t) - x_e(t)| over t in [0, T] of two uniform motions). Of the free
lanes the one whose closest approach is largest wins; left wins a tie (the
overtaking side). No free lane: brake in lane at `brake_mps2`, reported as
side "brake".
"""

from __future__ import annotations

import numpy as np

from control.design import DEFAULT_DESIGN, design_controller, design_for_cruise
from control.feedback import ActuatorLimits
from control.reference import ManeuverSpec, cruise_inputs, reference_maneuver
from vehicle import VehicleParams

from .backend import Other
from .ego import EgoModel, Plan
from .spec import EGO_START_X_M, ScenarioSpec

CRUISE_HORIZON_S = 3.0  # a cruise plan is renewed before it runs out


def lane_centre(lane: int, spec: ScenarioSpec) -> float:
    return (lane + 0.5) * spec.road.lane_width_m


def lane_of(y: float, spec: ScenarioSpec) -> int:
    return int(np.clip(np.floor(y / spec.road.lane_width_m), 0, spec.road.lanes - 1))


def ego_front_x(state, params) -> float:
    """x of the ego's front bumper: the body is centred on the wheelbase, (l_r - l_f)/2 behind the CG."""
    return float(state[5] + params.lf + 0.5 * (params.length - params.wheelbase))


def in_path(state, params, obstacle: Other, margin_m=0.3) -> bool:
    """The obstacle is ahead of the ego's front and overlaps its width (plus a margin)."""
    ahead = obstacle.x + obstacle.length / 2 > ego_front_x(state, params)
    return ahead and abs(obstacle.y - state[6]) < (params.width + obstacle.width) / 2 + margin_m


def time_to_collision(state, params, obstacle: Other) -> float:
    """Gap from the ego's front to the obstacle's rear over the closing speed [s] (inf if opening)."""
    gap = obstacle.x - obstacle.length / 2 - ego_front_x(state, params)
    closing = state[0] - obstacle.speed
    if gap <= 0.0:
        return 0.0
    return gap / closing if closing > 1e-9 else float("inf")


def closest_approach(ego_x, ego_speed, other: Other, horizon_s: float) -> float:
    """Smallest centre distance along x between the ego and `other` over [0, horizon_s]."""
    gap0 = other.x - ego_x
    rate = other.speed - ego_speed
    gap_end = gap0 + rate * horizon_s
    if gap0 * gap_end <= 0.0:
        return 0.0
    return min(abs(gap0), abs(gap_end))


def choose_side(spec: ScenarioSpec, ego_x, ego_speed, ego_length, lane, others, maneuver_s) -> str:
    """'left', 'right' or 'brake' (module docstring); spec.avoidance.side restricts the candidates.

    `others` includes the obstacle; every lane the maneuver crosses must be free.
    """
    wanted = spec.avoidance.side
    step = spec.avoidance.lanes
    clearance = {}
    for side, sign in (("left", 1), ("right", -1)):
        target = lane + sign * step
        if not 0 <= target < spec.road.lanes or (wanted != "auto" and side != wanted):
            continue
        crossed = {lane + sign * k for k in range(1, step + 1)}
        worst = np.inf
        for other in others:
            if lane_of(other.y, spec) in crossed:
                bodies = (ego_length + other.length) / 2
                worst = min(worst, closest_approach(ego_x, ego_speed, other, maneuver_s) - bodies)
        if worst >= spec.avoidance.min_gap_m:
            clearance[side] = worst
    if not clearance:
        return "brake"
    return max(clearance, key=lambda side: (clearance[side], side == "left"))


class Planner:
    """Builds the ego's plans; gains and references come from the control package's cache."""

    def __init__(self, spec: ScenarioSpec, params: VehicleParams, dt_s: float):
        self.spec = spec
        self.params = params
        self.dt_s = dt_s
        self._cruise_gains: dict[float, np.ndarray] = {}
        self._cruise_trims: dict[float, tuple] = {}

    def _cruise_gain(self, speed_mps: float) -> np.ndarray:
        key = round(speed_mps, 1)
        if key not in self._cruise_gains:
            self._cruise_gains[key] = design_for_cruise(max(key, 5.0), self.params, dt_s=self.dt_s).K
        return self._cruise_gains[key]

    def cruise(self, start_s, x_ref, lane, speed_mps, feedback=True) -> Plan:
        """Keep `lane` at `speed_mps` from reference position x_ref at `start_s`."""
        if speed_mps not in self._cruise_trims:  # renewals reuse the speed: solve its trim once
            self._cruise_trims[speed_mps] = cruise_inputs(speed_mps, self.params)
        state, inputs = self._cruise_trims[speed_mps]
        rows = int(round(CRUISE_HORIZON_S / self.dt_s)) + 1
        t = self.dt_s * np.arange(rows)
        states = np.repeat(state[None], rows, axis=0)
        states[:, 5] = x_ref + speed_mps * t
        states[:, 6] = lane_centre(lane, self.spec)
        gain = self._cruise_gain(speed_mps) if feedback else np.zeros((3, 8))
        return Plan("cruise", start_s, self.dt_s, states, np.repeat(inputs[None], rows, axis=0), gain)

    def maneuver_spec(self, speed_mps, side) -> ManeuverSpec:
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

    def avoid(self, start_s, x_ref, lane, speed_mps, side, feedback=True) -> Plan:
        """The lane change to `side`, placed at (x_ref, centre of `lane`) at `start_s`."""
        maneuver = self.maneuver_spec(speed_mps, side)
        if feedback:
            design = design_controller(maneuver, self.params, DEFAULT_DESIGN, check_paper_case=False)
            reference, gain = design.reference, design.K
        else:
            reference, gain = reference_maneuver(maneuver, self.params), np.zeros((3, 8))
        states = reference.states.copy()
        states[:, 5] += x_ref
        states[:, 6] += lane_centre(lane, self.spec)
        return Plan("avoid", start_s, self.dt_s, states, reference.inputs.copy(), gain)

    def continuation(self, plan: Plan, time_s: float) -> Plan:
        """What follows `plan` from `time_s`: keep braking (or stand) after a brake, else cruise on.

        The new plan starts where the old reference is at `time_s`, so the
        tracking errors carry over unchanged; after an open-loop maneuver the
        nominal feedback resumes.
        """
        ref = plan.state_at(time_s)
        lane = lane_of(ref[6], self.spec)
        if plan.kind == "brake":
            return self.brake(time_s, ref[5], lane, ref[0])
        return self.cruise(time_s, ref[5], lane, ref[0])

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
        states[:, 0] = speed
        states[:, 3] = states[:, 4] = speed / self.params.wheel_radius
        states[:, 5] = x_ref + distance
        states[:, 6] = lane_centre(lane, self.spec)
        # Brake torque for the deceleration, split by the static load share (front lr / L).
        total = -self.params.mass * decel * self.params.wheel_radius
        front = self.params.lr / self.params.wheelbase
        inputs = np.zeros((rows, 3))
        inputs[:, 1] = np.where(speed > 0, front * total, 0.0)
        inputs[:, 2] = np.where(speed > 0, (1 - front) * total, 0.0)
        gain = self._cruise_gain(speed_mps).copy()
        gain[:, 5] = 0.0
        return Plan("brake", start_s, self.dt_s, states, inputs, gain)


def cruising_ego(spec: ScenarioSpec, params: VehicleParams) -> tuple[EgoModel, Planner]:
    """The ego of `spec` cruising in its lane at its speed from x = EGO_START_X_M, and its planner."""
    dt = spec.integration_dt_s
    planner = Planner(spec, params, dt)
    plan = planner.cruise(0.0, EGO_START_X_M, spec.ego.lane, spec.ego.speed_kmh / 3.6)
    ego = EgoModel(plan.states[0], params, dt, spec.rates.integration_hz // spec.rates.control_hz, ActuatorLimits())
    ego.set_plan(plan)
    ego.renew = planner.continuation
    return ego, planner
