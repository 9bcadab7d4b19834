"""The compiled per-step geometry gives the polygon code's answers: overlap, distance, first overlap, the monitor.

Each fast function is checked three ways on random rectangles: against the
numpy polygon functions it replaces (`polygons_overlap`, `polygon_distance`),
against a brute force derived independently of both (support functions over
densely sampled directions), and, for the episode monitor, against the
monitor as it was before (kept below as `ReferenceMonitor`).
"""

import math

import numpy as np
import pytest

from swerve.scenarios.episode.metrics import EpisodeMonitor
from swerve.scenarios.world.geometry import Body, ego_body, ego_reach, polygon_distance, polygons_overlap, rectangle
from swerve.scenarios.world.overlap import bodies_overlap, body_distance, first_overlap
from swerve.vehicle import VehicleParams
from swerve.vehicle.state import PSI, X, Y

DIRECTIONS = 20000  # sampled directions of the brute force; its distance error is below 1e-6 m here
ROUNDING_M = 1e-12


def _random_bodies(rng, count, spread_m=6.0):
    """Pairs of bodies of car-like sizes and any heading, close enough that about half of them overlap."""

    def body():
        x, y = rng.uniform(-spread_m, spread_m, 2)
        length, width = rng.uniform([1.0, 0.5], [6.0, 3.0])
        return Body(x, y, 0.0, length, width, rng.uniform(-np.pi, np.pi))

    return [(body(), body()) for _ in range(count)]


def _largest_gap(a: np.ndarray, b: np.ndarray) -> float:
    """max over directions u of (min of b along u - max of a along u): the distance of two convex sets when > 0.

    By the separating hyperplane theorem, the distance between disjoint convex
    polygons is the largest gap between their projections over all directions,
    and no direction has a positive gap when they overlap. The directions are
    sampled densely, plus the polygons' edge normals, where the gap has a kink
    when the nearest points are a corner and an edge (elsewhere, between two
    corners, a sampled direction misses the best by 1e-7 m at most). It uses
    nothing of the code under test.
    """
    angles = np.linspace(0.0, 2.0 * np.pi, DIRECTIONS, endpoint=False)
    sampled = np.stack([np.cos(angles), np.sin(angles)], axis=1)
    edges = np.concatenate([np.roll(a, -1, axis=0) - a, np.roll(b, -1, axis=0) - b])
    normals = np.stack([edges[:, 1], -edges[:, 0]], axis=1) / np.hypot(edges[:, 0], edges[:, 1])[:, None]
    directions = np.concatenate([sampled, normals, -normals])
    return float(np.max((b @ directions.T).min(axis=0) - (a @ directions.T).max(axis=0)))


def test_rectangles_agree_with_the_polygon_code_and_a_brute_force():
    rng = np.random.default_rng(11)
    overlapping = 0
    for a, b in _random_bodies(rng, 400):
        corners_a, corners_b = a.corners(), b.corners()
        fast, reference = body_distance(a, b), polygon_distance(corners_a, corners_b)
        assert bodies_overlap(a, b) == polygons_overlap(corners_a, corners_b) == (fast == 0.0)
        assert abs(fast - reference) <= ROUNDING_M
        gap = _largest_gap(corners_a, corners_b)  # < 0 when they overlap
        if abs(gap) < 1e-6:
            continue  # touching to within the brute force's resolution: only exact arithmetic decides
        assert (fast == 0.0) == (gap < 0.0), (a, b, fast, gap)
        assert max(gap, 0.0) <= fast + ROUNDING_M and fast - max(gap, 0.0) < 1e-6, (a, b, fast, gap)
        overlapping += fast == 0.0
    assert 40 < overlapping < 360  # both outcomes are well represented


def test_touching_counts_as_overlap_in_both_implementations():
    unit = Body(0.0, 0.0, 0.0, 2.0, 2.0)
    for other in (Body(2.0, 0.0, 0.0, 2.0, 2.0), Body(2.0, 2.0, 0.0, 2.0, 2.0), Body(0.0, -2.0, 0.0, 2.0, 2.0)):
        assert bodies_overlap(unit, other) and polygons_overlap(unit.corners(), other.corners())
        assert body_distance(unit, other) == 0.0
    apart = Body(5.0, 0.0, 0.0, 2.0, 2.0)
    assert not bodies_overlap(unit, apart)
    assert body_distance(unit, apart) == polygon_distance(unit.corners(), apart.corners()) == 3.0
    assert np.array_equal(rectangle(1.0, 2.0, 0.0, 4.0, 2.0), Body(1.0, 2.0, 0.0, 4.0, 2.0).corners())


def _reference_first_overlap(mine: Body, bodies):
    """first_overlap as it was: bounding circles, then the numpy separating-axis test."""
    corners = None
    for body in bodies:
        if math.hypot(body.x - mine.x, body.y - mine.y) > mine.radius + body.radius:
            continue
        corners = mine.corners() if corners is None else corners
        if polygons_overlap(corners, body.corners()):
            return body
    return None


def test_first_overlap_finds_the_same_body():
    rng = np.random.default_rng(12)
    found = 0
    for _ in range(300):
        mine = Body(0.0, 0.0, 0.0, 4.6, 1.8, rng.uniform(-0.5, 0.5))
        others = [Body(*rng.uniform([-8.0, -4.0], [8.0, 4.0]), 0.0, 5.0, 2.0, rng.uniform(-0.3, 0.3)) for _ in range(4)]
        expected = _reference_first_overlap(mine, others)
        assert first_overlap(mine, others) is expected
        found += expected is not None
    assert 50 < found < 250


class ReferenceMonitor:
    """`EpisodeMonitor.observe` as it was before the compiled geometry (numpy polygons throughout)."""

    def __init__(self, params):
        self.params = params
        self.reach = ego_reach(params)
        self.min_clearance_actors = math.inf
        self.min_clearance_traffic = math.inf

    def observe(self, state, traffic, actors):
        me = ego_body(state, self.params)
        hit = None
        if _reference_first_overlap(me, traffic) is not None:
            hit = "vehicle"
        elif _reference_first_overlap(me, actors) is not None:
            hit = "obstacle"
        mine = me.corners()
        for body in actors:
            if abs(body.x - state[X]) - (body.length + self.params.length) < self.min_clearance_actors:
                self.min_clearance_actors = min(self.min_clearance_actors, polygon_distance(mine, body.corners()))
        for body in traffic:
            lower = math.hypot(body.x - state[X], body.y - state[Y]) - self.reach - body.radius
            if lower >= self.min_clearance_traffic:
                continue
            self.min_clearance_traffic = min(self.min_clearance_traffic, polygon_distance(mine, body.corners()))
        return hit


class _Ego:
    """What the monitor reads of an ego: its state."""

    def __init__(self, state):
        self.state = state


@pytest.mark.parametrize("seed", range(4))
def test_the_monitor_reports_what_it_reported_before(seed):
    """Random drives past random traffic and a stopped car: same contacts, same closest approaches, step by step."""
    rng = np.random.default_rng(seed)
    params = VehicleParams()
    fast, reference = EpisodeMonitor(params), ReferenceMonitor(params)
    state = np.zeros(8)
    state[0], state[Y] = 19.4, 6.0
    lanes = 2.0 + 4.0 * rng.integers(3, size=12)
    traffic = [Body(rng.uniform(0.0, 300.0), lane, rng.uniform(15.0, 25.0), 5.0, 2.0) for lane in lanes]
    obstacle = Body(200.0, 4.4, 0.0, 5.0, 2.0)  # where the drive passes at step 154: hit
    hits = 0
    for step in range(300):
        state[X] += 1.3
        state[Y] = 6.0 + 2.5 * math.sin(step / 40.0) + rng.normal(0.0, 0.3)
        state[PSI] = rng.normal(0.0, 0.05)
        traffic = [
            Body(b.x + b.speed / 15.0, b.y + rng.normal(0.0, 0.05), b.speed, b.length, b.width, rng.normal(0.0, 0.03))
            for b in traffic
        ]
        near = [b for b in traffic if abs(b.x - state[X]) <= 30.0]
        actors = [obstacle] if step > 50 else []
        got = fast.observe(_Ego(state), near, actors)
        assert got == reference.observe(state, near, actors)
        hits += got is not None
        for name in ("min_clearance_actors", "min_clearance_traffic"):
            mine, before = getattr(fast, name), getattr(reference, name)
            assert mine == before or abs(mine - before) <= ROUNDING_M  # (inf == inf before the first near body)
    assert math.isfinite(fast.min_clearance_traffic) and hits > 0
