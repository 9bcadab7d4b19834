"""What a video frame shows on top of the engine's drawing: the plan ahead, the path behind, a HUD."""

from __future__ import annotations

import numpy as np

from swerve.vehicle.state import STEER, TAU_F, TAU_R, V, X, Y

from .ego import EgoModel
from .engines.render import Overlay

PATH_POINTS = 60  # points of the reference path drawn ahead


def episode_overlay(ego: EgoModel, now_s: float) -> Overlay:
    """The reference path from now on, the driven path so far, and time, plan, speed, commands, lateral error."""
    plan = ego.plan
    row = max(ego.plan_row(), 0)
    reference = plan.states[row :: max(1, len(plan.states) // PATH_POINTS)][:, [X, Y]]
    state, command = ego.state, ego.actuator
    lateral_error = state[Y] - plan.state_at(ego.time_s)[Y]
    hud = [
        f"t {now_s:5.2f} s   {plan.kind}",
        f"speed {state[V] * 3.6:5.1f} km/h",
        f"steer {np.degrees(command[STEER]):+5.2f} deg",
        f"tau_f {command[TAU_F]:+6.0f} N m  tau_r {command[TAU_R]:+6.0f} N m",
        f"lateral error {lateral_error * 100:+6.1f} cm",
    ]
    return Overlay(reference, ego.driven_path(), hud)
