"""Predicted clearance of a planned maneuver: the ego along its plan, the others at their speeds and accelerations.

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

from swerve.vehicle import VehicleParams
from swerve.vehicle.state import PSI, X, Y

from swerve.scenarios.world.geometry import Body, body_centre_offset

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
    """(T,) largest gap [m] between rectangles a, b (T, 4, 2) over their four edge normals (< 0: they overlap)."""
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
    """True when `predicted_clearance` against `body` alone cannot be below `margin_m` (a broad phase).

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
    ego = rectangles(rows[:, X] + lead - offset * np.cos(psi), rows[:, Y] - offset * np.sin(psi), psi,
                     params.length, params.width)  # fmt: skip
    smallest = np.inf
    for body in bodies:
        heading = np.full_like(t, body.heading)
        across = body.y + body.lateral_speed * np.minimum(t, LATERAL_HORIZON_S)
        other = rectangles(body.x + travelled(body, t), across, heading, body.length, body.width)
        smallest = min(smallest, float(separation(ego, psi, other, heading).min()))
    return smallest
