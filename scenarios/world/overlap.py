"""The episode's per-step body checks on rectangles, compiled: overlap, distance, the first body hit.

The same tests as `swerve.scenarios.world.geometry`'s `polygons_overlap` and
`polygon_distance`, on rectangles through compiled kernels with the same
formulas, about 200 times faster (0.4 us against 80 us a pair, corners
included). They agree to rounding, 1e-15 m: numpy's matrix product in
`geometry.rectangle` rounds through a fused multiply-add where the CPU has one,
the kernels' scalar products do not (tests/scenarios/world/test_overlap.py
checks both against each other and against a brute force). The kernels call
nothing outside this file, so numba's own check of this file's stamp keeps
their cache valid (vehicle/jit.py explains why kernels that call other files'
kernels need more).
"""

from __future__ import annotations

import math

import numpy as np

from swerve.scenarios.world.geometry import Body
from swerve.vehicle.jit import numba


@numba.njit(cache=True, error_model="numpy")
def _rectangle_into(x, y, heading, length, width, out):
    """`rectangle` written into `out` (4, 2): the same corners in the same order."""
    c, s = math.cos(heading), math.sin(heading)
    half_length, half_width = 0.5 * length, 0.5 * width
    for k in range(4):
        along = half_length if k < 2 else -half_length  # corner order (+,+), (+,-), (-,-), (-,+)
        across = half_width if k == 0 or k == 3 else -half_width
        out[k, 0] = x + (along * c - across * s)
        out[k, 1] = y + (along * s + across * c)


@numba.njit(cache=True, error_model="numpy")
def _separated(a, b) -> bool:
    """True if an edge normal of `a` or `b` ((4, 2) each) separates their projections (`polygons_overlap`)."""
    for poly in (a, b):
        for k in range(4):
            following = (k + 1) % 4
            normal_x, normal_y = -(poly[following, 1] - poly[k, 1]), poly[following, 0] - poly[k, 0]
            a_min = b_min = math.inf
            a_max = b_max = -math.inf
            for i in range(4):
                on_a = a[i, 0] * normal_x + a[i, 1] * normal_y
                on_b = b[i, 0] * normal_x + b[i, 1] * normal_y
                a_min, a_max = min(a_min, on_a), max(a_max, on_a)
                b_min, b_max = min(b_min, on_b), max(b_max, on_b)
            if a_max < b_min or b_max < a_min:
                return True
    return False


@numba.njit(cache=True, error_model="numpy")
def _points_to_edges_kernel(points, poly) -> float:
    """Smallest distance from a corner of `points` to an edge of `poly` ((4, 2) each; `_points_to_edges`)."""
    nearest_squared = math.inf
    for k in range(4):
        following = (k + 1) % 4
        edge_x, edge_y = poly[following, 0] - poly[k, 0], poly[following, 1] - poly[k, 1]
        edge_squared = edge_x * edge_x + edge_y * edge_y
        for i in range(4):
            rel_x, rel_y = points[i, 0] - poly[k, 0], points[i, 1] - poly[k, 1]
            t = min(max((rel_x * edge_x + rel_y * edge_y) / edge_squared, 0.0), 1.0)
            dx, dy = points[i, 0] - (poly[k, 0] + t * edge_x), points[i, 1] - (poly[k, 1] + t * edge_y)
            nearest_squared = min(nearest_squared, dx * dx + dy * dy)
    return math.sqrt(nearest_squared)


@numba.njit(cache=True, error_model="numpy")
def _two_rectangles(ax, ay, a_heading, a_length, a_width, bx, by, b_heading, b_length, b_width):
    """The corners (4, 2) of rectangles a and b, given as in `rectangles_overlap`."""
    a, b = np.empty((4, 2)), np.empty((4, 2))
    _rectangle_into(ax, ay, a_heading, a_length, a_width, a)
    _rectangle_into(bx, by, b_heading, b_length, b_width, b)
    return a, b


@numba.njit(cache=True, error_model="numpy")
def rectangles_overlap(ax, ay, a_heading, a_length, a_width, bx, by, b_heading, b_length, b_width) -> bool:
    """`polygons_overlap` of two rectangles given as in `rectangle`, compiled.

    Rectangle a is centred at (ax, ay) [m], turned by a_heading [rad], a_length
    x a_width [m]; rectangle b likewise (bx, by, b_heading, b_length, b_width).
    """
    a, b = _two_rectangles(ax, ay, a_heading, a_length, a_width, bx, by, b_heading, b_length, b_width)
    return not _separated(a, b)


@numba.njit(cache=True, error_model="numpy")
def rectangles_distance(ax, ay, a_heading, a_length, a_width, bx, by, b_heading, b_length, b_width) -> float:
    """`polygon_distance` [m] of two rectangles given as in `rectangle`, compiled; 0 if they overlap.

    Rectangle a is centred at (ax, ay) [m], turned by a_heading [rad], a_length
    x a_width [m]; rectangle b likewise (bx, by, b_heading, b_length, b_width).
    """
    a, b = _two_rectangles(ax, ay, a_heading, a_length, a_width, bx, by, b_heading, b_length, b_width)
    if not _separated(a, b):
        return 0.0
    return min(_points_to_edges_kernel(a, b), _points_to_edges_kernel(b, a))


def bodies_overlap(a: Body, b: Body) -> bool:
    """The rectangles of bodies `a` and `b` overlap (touching counts), as `polygons_overlap` of their corners."""
    return rectangles_overlap(a.x, a.y, a.heading, a.length, a.width, b.x, b.y, b.heading, b.length, b.width)


def body_distance(a: Body, b: Body) -> float:
    """Distance [m] between the rectangles of bodies `a` and `b`, 0 if they overlap (`polygon_distance`)."""
    return rectangles_distance(a.x, a.y, a.heading, a.length, a.width, b.x, b.y, b.heading, b.length, b.width)


def load_kernels() -> None:
    """Compile the rectangle kernels, or load them from numba's cache (3 to 170 ms), now rather than at their first use.

    The episode monitor calls this before the episode, so that no traffic step pays it.
    """
    rectangles_overlap(0.0, 0.0, 0.0, 1.0, 1.0, 2.0, 0.0, 0.0, 1.0, 1.0)
    rectangles_distance(0.0, 0.0, 0.0, 1.0, 1.0, 2.0, 0.0, 0.0, 1.0, 1.0)


def first_overlap(mine: Body, bodies) -> Body | None:
    """The first of `bodies` whose rectangle overlaps `mine` (bounding circles tested first), or None."""
    reach = mine.radius
    for body in bodies:
        if math.hypot(body.x - mine.x, body.y - mine.y) > reach + body.radius:
            continue  # the bounding circles are apart: the rectangles cannot touch
        if bodies_overlap(mine, body):
            return body
    return None
