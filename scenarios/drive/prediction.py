"""Predicted clearance of a planned maneuver: the ego along its plan, the others at their speeds and accelerations.

Also the kinematics of the ego against one body that the decision's trigger
and any summary metric share: whether the body is in the ego's path
(`in_path`) and when the ego would reach it (`time_to_collision`). They live
here, below both, so that a metric needs no import of the decision.

Used at the trigger to size the maneuver (`decision.AvoidanceDecision`): a
lane change clears when the ego's body, placed on the plan's reference at
each instant, keeps at least the spec's margin from every actor's body.

The ego's position is predicted conservatively for a speed error at the
trigger. Take a car faster than its reference by dv. The tracking pulls the
error to zero, so the car leads its reference by at most dv t: the
prediction puts it that far ahead, where it has moved less to the side for
its x. A slower car lags: it reaches an obstacle later, when the reference
has moved further aside. Ignoring that lag underestimates the clearance.

Separation is measured on the separating axes of the two rectangles (the
largest gap between their projections on the four edge normals). Projection
does not lengthen distances, so this gap is a lower bound of the Euclidean
distance: a plan that keeps it above the margin keeps the bodies at least
that far apart.
"""

from __future__ import annotations

import math

import numpy as np

from swerve.scenarios.world.geometry import Body, body_centre_offset, front_x
from swerve.vehicle import VehicleParams
from swerve.vehicle.state import PSI, V, X, Y

LATERAL_HORIZON_S = 1.0  # [s] how long a body's speed across the road is extrapolated (a lane change lasts 2-10 s)
PREDICTION_STEP_S = 0.02  # [s] the ego moves at most 0.8 m between checks at 40 m/s; the margin covers it
_HALF = np.array([[1.0, 1.0], [1.0, -1.0], [-1.0, -1.0], [-1.0, 1.0]])


def rectangles(cx, cy, heading, length, width) -> np.ndarray:
    """(T, 4, 2) corners of rectangles of `length` x `width` [m] centred at (cx, cy) (T,), turned by `heading` (T,)."""
    c, s = np.cos(heading)[:, None], np.sin(heading)[:, None]
    hx, hy = _HALF[:, 0] * length / 2, _HALF[:, 1] * width / 2
    return np.stack([cx[:, None] + hx * c - hy * s, cy[:, None] + hx * s + hy * c], axis=-1)


def _axes(heading) -> np.ndarray:
    c, s = np.cos(heading), np.sin(heading)
    return np.stack([np.stack([c, s], -1), np.stack([-s, c], -1)], axis=1)  # (T, 2, 2)


def separation(a: np.ndarray, a_heading, b: np.ndarray, b_heading) -> np.ndarray:
    """(T,) largest gap [m] between rectangles a, b (T, 4, 2) over their four edge normals (< 0: they overlap).

    `a_heading`, `b_heading` (T,) are the rectangles' headings [rad].
    """
    axes = np.concatenate([_axes(a_heading), _axes(b_heading)], axis=1)  # (T, 4, 2)
    pa = np.einsum("tkd,tad->tka", a, axes)
    pb = np.einsum("tkd,tad->tka", b, axes)
    gaps = np.maximum(pb.min(axis=1) - pa.max(axis=1), pa.min(axis=1) - pb.max(axis=1))
    return gaps.max(axis=1)


def travelled(body: Body, t) -> np.ndarray:
    """How far [m] `body` moves along x in times `t` [s] at its speed and acceleration (standing once stopped)."""
    t = np.asarray(t, dtype=np.float64)
    if body.accel >= 0.0 or body.speed <= 0.0:
        return body.speed * t + 0.5 * body.accel * t**2
    moving = np.minimum(t, body.speed / -body.accel)
    return body.speed * moving + 0.5 * body.accel * moving**2


def cannot_come_within(states, dt_s, speed_error_mps, params: VehicleParams, body: Body, margin_m: float) -> bool:
    """True when `predicted_clearance` against `body` alone cannot be below `margin_m` [m] (a broad phase).

    `states`, `dt_s` [s] and `speed_error_mps` [m/s] are `predicted_clearance`'s.

    Along any of the separating axes the gap is at least |d| / sqrt(2) minus the two
    bounding radii (d the centres' offset; of the four axes two are orthonormal),
    and |d| is at least the distance between the boxes that hold the two centres'
    paths over the horizon.
    """
    states = np.asarray(states)
    horizon = dt_s * (states.shape[0] - 1)
    ego_reach = 0.5 * math.hypot(params.length, params.width) + abs(body_centre_offset(params))
    x_low, x_high = states[:, X].min(), states[:, X].max() + max(float(speed_error_mps), 0.0) * horizon
    y_low, y_high = states[:, Y].min(), states[:, Y].max()
    along = body.x + travelled(body, np.array([0.0, horizon]))
    across = body.y + body.lateral_speed * np.array([0.0, min(horizon, LATERAL_HORIZON_S)])
    dx = max(along.min() - x_high, x_low - along.max(), 0.0)
    dy = max(across.min() - y_high, y_low - across.max(), 0.0)
    return math.hypot(dx, dy) >= math.sqrt(2.0) * (ego_reach + body.radius + margin_m)


def predicted_clearance(states, dt_s, speed_error_mps, params: VehicleParams, bodies: list[Body]) -> float:
    """Smallest predicted gap [m] between the ego following the reference `states` (M, 8) and `bodies`.

    Row k of `states` is k dt_s [s] from now; the ego leads its reference by
    max(speed_error_mps, 0) t (module docstring); each body keeps its
    acceleration along x (`Body.accel`; a braking one until it stops), its
    speed across the road (`Body.lateral_speed`, for LATERAL_HORIZON_S at
    most: a lane change ends) and its heading. inf when there are no bodies.
    """
    if not bodies:
        return float("inf")
    stride = max(1, int(round(PREDICTION_STEP_S / dt_s)))
    rows = np.asarray(states)[::stride]
    t = dt_s * stride * np.arange(rows.shape[0])
    psi = rows[:, PSI]
    offset = body_centre_offset(params)
    lead = max(float(speed_error_mps), 0.0) * t
    ego = rectangles(
        rows[:, X] + lead - offset * np.cos(psi), rows[:, Y] - offset * np.sin(psi), psi, params.length, params.width
    )
    smallest = np.inf
    for body in bodies:
        heading = np.full_like(t, body.heading)
        across = body.y + body.lateral_speed * np.minimum(t, LATERAL_HORIZON_S)
        other = rectangles(body.x + travelled(body, t), across, heading, body.length, body.width)
        smallest = min(smallest, float(separation(ego, psi, other, heading).min()))
    return smallest


def in_path(state, params, body: Body, margin_m=0.3) -> bool:
    """The body is ahead of the front of the ego at `state` (8,) and overlaps its width plus `margin_m` [m]."""
    ahead = body.x + body.length / 2 > front_x(state, params)
    return ahead and abs(body.y - state[Y]) < (params.width + body.width) / 2 + margin_m


def time_to_collision(state, params, body: Body) -> float:
    """When the front of the ego at `state` (8,), at its speed, meets the body's rear, the body keeping its
    acceleration [s] (inf: never).

    The gap g closes as g + (v_o - v_e) t + a_o t^2 / 2, with the body's
    acceleration a_o (a braking lead's, `Body.accel`) until it stands: the
    smallest t > 0 where that is 0. With a_o = 0 it is g / (v_e - v_o), the
    constant-speed time to collision.
    """
    gap = body.x - body.length / 2 - front_x(state, params)
    if gap <= 0.0:
        return 0.0
    ego_speed, speed, accel = float(state[V]), body.speed, min(body.accel, 0.0)  # only braking is extrapolated
    stop_s = speed / -accel if accel < 0.0 and speed > 0.0 else math.inf
    closing, half = ego_speed - speed, -0.5 * accel  # gap(t) = g - closing t - half t^2
    if half > 0.0:
        root = (-closing + math.sqrt(closing**2 + 4.0 * half * gap)) / (2.0 * half)
        if root <= stop_s:
            return root
        gap -= closing * stop_s + half * stop_s**2  # it has stopped: the ego closes at its own speed from there
        return stop_s + gap / ego_speed if ego_speed > 1e-9 else math.inf
    return gap / closing if closing > 1e-9 else math.inf
