"""Actors that drive: a scripted motion, the same on every engine, that the engine's traffic reacts to.

A moving actor's motion is computed here, one traffic step at a time, and the
engine only places it there (`Engine.move_actor`), as it places the ego. Its
traffic sees it and reacts: IDM on highway-env, SUMO's car following. So the
motion is exactly what the spec says on both engines: the speed, and for
braking-lead the deceleration. Along the lane a step moves the actor by the
mean of its speeds at the step's two ends, which is exact for the piecewise
linear speed profiles here.

- `slow-lead`: appears `distance_m` ahead of the ego's front in its lane,
  driving at `speed_kmh`.
- `braking-lead`: the same, then `brake_after_s` after appearing it brakes
  at `decel_mps2` to a stop. The deceleration builds up linearly over
  BRAKE_RAMP_S: Euro NCAP CCRb asks for the target deceleration within 1.0 s
  (docs/scenario-sources.md). It brakes to a standstill (CCRb's target
  ends at 2 km/h).
"""

from __future__ import annotations

import dataclasses

from swerve.vehicle import VehicleParams
from swerve.vehicle.state import V

from ..geometry import Body, front_x
from .base import Actor

BRAKE_RAMP_S = 0.5  # [s] from no deceleration to the spec's, linear; within CCRb's 1.0 s


class MovingActor(Actor):
    """An actor that drives along its lane at a scripted speed (module docstring)."""

    length_m, width_m = 4.5, 1.8

    def __init__(self, spec, index: int, scenario):
        super().__init__(spec, index, scenario)
        self.step_s = 1.0 / scenario.rates.traffic_hz
        self.appeared_at: float | None = None
        self.scripted: Body | None = None  # where the script has it; `body` is what the engine reports

    def placement(self, ego_state, params: VehicleParams) -> Body:
        gap = self.spec.ttc_s * max(ego_state[V] - self.spec.speed_kmh / 3.6, 0.0) if self.spec.ttc_s > 0 else self.spec.distance_m
        x = front_x(ego_state, params) + gap + self.length_m / 2
        return Body(x, self.lane_y, self.spec.speed_kmh / 3.6, self.length_m, self.width_m)

    def appear(self, engine, ego_state, params: VehicleParams) -> Body:
        body = super().appear(engine, ego_state, params)
        self.scripted = body
        return body

    def acceleration(self, since_appear_s: float, speed_mps: float) -> float:
        """Its acceleration [m/s^2] `since_appear_s` after appearing, at `speed_mps`: none for a steady car."""
        return 0.0

    def act(self, now_s: float, engine) -> None:
        """Move to where the script has it at the end of this step, and tell the engine."""
        if not self.appeared:
            return
        if self.appeared_at is None:
            self.appeared_at = now_s
        since = now_s - self.appeared_at
        start = self.scripted
        accel = self.acceleration(since + self.step_s / 2, start.speed)
        speed = max(start.speed + accel * self.step_s, 0.0)
        self.scripted = dataclasses.replace(
            start, x=start.x + 0.5 * (start.speed + speed) * self.step_s, speed=speed, accel=accel if speed > 0 else 0.0
        )
        engine.move_actor(self.name, self.scripted)

    def observe(self, engine) -> None:
        if self.appeared:
            self.body = dataclasses.replace(engine.actor_body(self.name), accel=self.scripted.accel)


class SlowLead(MovingActor):
    """A car ahead in its lane at a steady `speed_kmh`."""

    kind = "slow-lead"


class BrakingLead(MovingActor):
    """A car ahead that brakes at `decel_mps2` from `brake_after_s` after appearing, to a stop."""

    kind = "braking-lead"

    def acceleration(self, since_appear_s: float, speed_mps: float) -> float:
        braking_for = since_appear_s - self.spec.brake_after_s
        if braking_for <= 0.0 or speed_mps <= 0.0:
            return 0.0
        return -self.spec.decel_mps2 * min(braking_for / BRAKE_RAMP_S, 1.0)
