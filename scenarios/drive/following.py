"""The ego's nominal speed law in traffic: it follows the car ahead in its lane (an IDM-like ACC).

Between avoidances the ego keeps its lane and adapts the speed of its cruise
reference once per traffic step with the Intelligent Driver Model (Treiber,
Hennecke and Helbing 2000), an acceleration of

    a = a_max [1 - (v / v0)^4 - (s* / s)^2],   s* = s0 + v T + v dv / (2 sqrt(a_max b)),

with v0 the spec's speed, s the bumper-to-bumper gap to the leader, dv the
closing speed, T the time gap (`ego.time_gap_s`), s0 the standstill gap and b
the comfortable deceleration. It is clipped to [-d_max, a_max], with d_max the
smaller of MAX_DECEL_MPS2 and the deceleration at which the first axle, under the
car's fixed brake balance, uses FRICTION_USE of its grip (`max_decel`,
`axle_limited_decel`): the maneuver library's friction budget
(`swerve.control.library.FRICTION_USE`) per axle, 5.5 m/s^2 on a dry road and
4.3 on mu 0.7 for the default car, whose rear axle, braked at its static load
share, reaches its grip first. The rest of each axle's grip is left to the lane
keeping: the ego may still be settling from a lane change when it brakes, and a
rear axle braked to its grip has no lateral force left (docs/model-notes.md M31).
The model keeps its gap only if it may brake that hard when a car cuts in close ahead, and
the avoidance only reacts to the scenario's actors, never to the traffic. Like most
production ACCs, it follows moving cars only: a road user slower than
STATIONARY_MPS that it has never seen moving is an obstacle for the avoidance,
not a leader. The LPV cruise gain tracks the adapted reference
(`planning.Planner.follow`).
"""

from __future__ import annotations

import math

from swerve.control.actuators import ActuatorLimits, brake_front_share
from swerve.control.library import FRICTION_USE
from swerve.scenarios.world.geometry import Body, front_x
from swerve.vehicle import VehicleParams
from swerve.vehicle.state import Y

MAX_ACCEL_MPS2 = 1.5
COMFORT_DECEL_MPS2 = 2.0
MAX_DECEL_MPS2 = 8.0
STANDSTILL_GAP_M = 2.0
STATIONARY_MPS = 1.0
FOLLOW_RANGE_M = 150.0  # leaders farther than this ahead are not looked for


def leader(ego_state, params: VehicleParams, lane_width_m: float, bodies: list[Body]) -> tuple[Body, float] | None:
    """The nearest moving body ahead that overlaps the ego's lane, with its gap [m] from the ego's front; or None."""
    front = front_x(ego_state, params)
    nearest = None
    for body in bodies:
        gap = body.x - body.length / 2 - front
        in_lane = abs(body.y - ego_state[Y]) < (lane_width_m + body.width) / 2 - 0.3
        if in_lane and can_lead(body, gap) and (nearest is None or gap < nearest[1]):
            nearest = (body, gap)
    return nearest


def can_lead(body: Body, gap_m: float) -> bool:
    """Whether `body`, in the ego's lane with the bumper gap `gap_m` [m] (negative: overlapping), is one the law
    follows: moving (a standing one is an obstacle), not wholly behind the ego's front, within FOLLOW_RANGE_M."""
    return gap_m > -body.length and body.speed >= STATIONARY_MPS and gap_m < FOLLOW_RANGE_M


def max_decel(params: VehicleParams) -> float:
    """The following law's largest deceleration [m/s^2] on the car's road: MAX_DECEL_MPS2 at most, and no more
    than lets each axle brake within FRICTION_USE of its grip under the brake balance (`axle_limited_decel`)."""
    return min(MAX_DECEL_MPS2, axle_limited_decel(params, FRICTION_USE))


def axle_limited_decel(params: VehicleParams, friction_use: float = 1.0) -> float:
    """The deceleration a [m/s^2] at which the first axle's brake force reaches `friction_use` of its grip.

    The brake balance (`swerve.control.actuators.brake_front_share`, s of a braking torque on the front axle)
    is fixed; braking moves load to the front, m a h / L, so the rear's force (1 - s) m a meets k mu of its
    load m (g l_f - a h) / L at a = k mu g l_f / ((1 - s) L + k mu h), and the front's s m a meets k mu
    m (g l_r + a h) / L at a = k mu g l_r / (s L - k mu h) (never, when s L <= k mu h), k = `friction_use`.
    The default car's balance is its static load share (s = l_r / L = 0.6): the rear axle reaches its grip
    first, at 0.66 g on a dry road and 0.51 g on mu 0.7, and a rear that braked past it would have no
    lateral grip left (docs/model-notes.md M31). Drag, rolling resistance and the wheels' inertia are left
    out, which errs on the safe side: they take part of the deceleration, so at `max_decel` the model's rear
    force is 0.68-0.76 of mu times its load (130 down to 54 km/h; tests/scenarios/drive/test_following.py).
    """
    share = brake_front_share(ActuatorLimits(), params)
    wheelbase, height, grip = params.lf + params.lr, params.cg_height, friction_use * params.mu
    limits = [grip * params.g * params.lf / ((1.0 - share) * wheelbase + grip * height)]
    if share * wheelbase > grip * height:
        limits.append(grip * params.g * params.lr / (share * wheelbase - grip * height))
    return min(limits)


def following_accel(
    speed_mps: float,
    desired_mps: float,
    time_gap_s: float,
    ahead: tuple[Body, float] | None,
    max_decel_mps2: float = MAX_DECEL_MPS2,
) -> float:
    """The IDM acceleration [m/s^2] (module docstring), clipped to [-max_decel_mps2, a_max] (`max_decel` gives the
    road's); `ahead` is `leader`'s answer."""
    free = 1.0 - (speed_mps / max(desired_mps, 0.1)) ** 4
    interaction = 0.0
    if ahead is not None:
        body, gap = ahead
        closing = speed_mps - body.speed
        wanted = STANDSTILL_GAP_M + max(
            speed_mps * time_gap_s + speed_mps * closing / (2 * math.sqrt(MAX_ACCEL_MPS2 * COMFORT_DECEL_MPS2)), 0.0
        )
        interaction = (wanted / max(gap, 0.1)) ** 2
    return min(max(MAX_ACCEL_MPS2 * (free - interaction), -max_decel_mps2), MAX_ACCEL_MPS2)
