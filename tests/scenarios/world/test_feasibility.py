"""Physical feasibility of an episode: hand-computed cases, the library, symmetry, monotonicity, a brute force."""

import importlib.util
import json
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from swerve.scenarios import load_scenario
from swerve.scenarios.world import feasibility as module
from swerve.scenarios.world.feasibility import (
    braking_distance_m,
    combined_clear_distance_m,
    feasibility,
    lateral_clear_distance_m,
    lateral_time_s,
    physical_limit,
    relative_stopping_distance_m,
    stopping_distance_m,
)
from swerve.scenarios.world.spec import spec_from_dict
from swerve.vehicle import VehicleParams

V70 = 70 / 3.6  # 19.444 m/s
PARAMS = VehicleParams()  # 4.4 m x 1.8 m, g = 9.81


def debris_spec(gap_m, *, mu=1.0, ego_lane=1, lanes=3, actors=(), traffic=None, **obstacle):
    """Debris (2 m wide) in the ego's lane: with clearance 0.4 m the offset to clear is 0.9 + 1.0 + 0.4 = 2.3 m.

    Reaction 0.4 s plus one traffic step at 10 Hz: t_r = 0.5 s.
    """
    return spec_from_dict(
        {
            "road": {"lanes": lanes, "lane_width_m": 3.75, "mu": mu},
            "ego": {"lane": ego_lane, "speed_kmh": 70.0},
            "traffic": {"vehicles": 0, **(traffic or {})},
            "rates": {"traffic_hz": 10},
            "avoidance": {"reaction_s": 0.4, "clearance_m": 0.4},
            "actors": [*actors, {"kind": "debris", "lane": "ego", "distance_m": gap_m, **obstacle}],
        }
    )


# ---------------------------------------------------------------------------------------------
# The formulas, by hand.


def test_stopping_distance_at_70_kmh_by_hand():
    # 19.44 * 0.5 + 19.44^2 / (2 * 9.81) = 9.72 + 19.27 = 28.99 m
    assert stopping_distance_m(V70, 1.0, 9.81, 0.5) == pytest.approx(28.99, abs=0.01)
    # mu 0.5 doubles the braking term: 9.72 + 38.54 = 48.26 m
    assert stopping_distance_m(V70, 0.5, 9.81, 0.5) == pytest.approx(48.26, abs=0.01)
    # at 6 m/s^2: 9.72 + 378.09 / 12 = 41.23 m
    assert braking_distance_m(V70, 6.0, 0.5) == pytest.approx(41.23, abs=0.01)


def test_lateral_clear_distance_by_hand():
    # t = sqrt(2 * 2.3 / 9.81) = 0.685 s; 19.44 * (0.5 + 0.685) = 23.0 m
    assert lateral_time_s(2.3, 1.0, 9.81) == pytest.approx(0.685, abs=1e-3)
    assert lateral_clear_distance_m(V70, 2.3, 1.0, 9.81, 0.5) == pytest.approx(23.04, abs=0.02)
    # mu 0.5: t = sqrt(2 * 2.3 / 4.905) = 0.968 s; 19.44 * 1.468 = 28.55 m
    assert lateral_clear_distance_m(V70, 2.3, 0.5, 9.81, 0.5) == pytest.approx(28.55, abs=0.02)
    assert lateral_time_s(-1.0, 1.0, 9.81) == 0.0  # no overlap: nothing to do


def test_relative_stopping_by_hand():
    # a standing obstacle: the plain stopping distance
    assert relative_stopping_distance_m(V70, 9.81, 0.5) == pytest.approx(28.99, abs=0.01)
    # ego 30 m/s, lead 20 m/s, ego brakes at 10 m/s^2 at once: speeds meet at 1 s, the gap shrinks
    # by 30 - 5 - 20 = 5 m (dv^2 / 2a); with 0.5 s of reaction 10 * 0.5 more
    assert relative_stopping_distance_m(30.0, 10.0, 0.0, lead_speed_mps=20.0) == pytest.approx(5.0)
    assert relative_stopping_distance_m(30.0, 10.0, 0.5, lead_speed_mps=20.0) == pytest.approx(10.0)
    # both at 20 m/s; the lead brakes at 5 m/s^2 at once, the ego at 10 after 1 s. Both stopping
    # distances are 40 m, but the ego's speed drops below the lead's only at t = 2 s: ego
    # 20 + 20 - 5 = 35 m, lead 40 - 10 = 30 m, 5 m closer
    both = dict(lead_speed_mps=20.0, lead_decel_mps2=5.0, lead_brake_after_s=0.0)
    assert relative_stopping_distance_m(20.0, 10.0, 1.0, **both) == pytest.approx(5.0)
    # a lead faster than the ego that never brakes: nothing to close
    assert relative_stopping_distance_m(20.0, 10.0, 1.0, lead_speed_mps=25.0) == 0.0


def test_lateral_clear_behind_a_moving_lead_by_hand():
    # ego 30 m/s, lead 20 m/s: t_c = 0.5 + sqrt(2 * 2.3 / 9.81) = 1.185 s, the gap closes by 10 * 1.185 m
    assert lateral_clear_distance_m(30.0, 2.3, 1.0, 9.81, 0.5, lead_speed_mps=20.0) == pytest.approx(11.85, abs=0.01)


def test_braking_while_steering_by_hand():
    # No reaction, 70 km/h, h = 2.3 m, mu g = 9.81: the best angle solves (1 - c^2) c = k^2,
    # k = sqrt(2 * 2.3 * 9.81) / 19.444 = 0.3455, so c = cos theta = 0.934 (theta = 20.9 deg);
    # distance 19.444 * sqrt(2 * 2.3 / (9.81 * 0.934)) - 2.3 * tan(20.9 deg) = 13.777 - 0.881 = 12.90 m,
    # against 19.444 * sqrt(2 * 2.3 / 9.81) = 13.31 m steering alone
    assert combined_clear_distance_m(V70, 2.3, 1.0, 9.81, 0.0) == pytest.approx(12.90, abs=0.01)
    assert lateral_clear_distance_m(V70, 2.3, 1.0, 9.81, 0.0) == pytest.approx(13.31, abs=0.01)
    # the reaction adds 19.444 * 0.5 = 9.72 m
    assert combined_clear_distance_m(V70, 2.3, 1.0, 9.81, 0.5) == pytest.approx(22.62, abs=0.01)


@settings(max_examples=40, deadline=None)
@given(
    v=st.floats(5.0, 40.0),
    h=st.floats(0.5, 5.0),
    mu=st.floats(0.2, 1.2),
    tr=st.floats(0.0, 1.5),
    vo=st.floats(0.0, 30.0),
    ao=st.sampled_from([0.0, 4.0, 8.0]),
    tb=st.floats(0.0, 2.0),
)
def test_braking_while_steering_never_needs_more_than_steering_alone(v, h, mu, tr, vo, ao, tb):
    lead = dict(lead_speed_mps=vo, lead_decel_mps2=ao, lead_brake_after_s=tb)
    assert (
        combined_clear_distance_m(v, h, mu, 9.81, tr, **lead)
        <= lateral_clear_distance_m(v, h, mu, 9.81, tr, **lead) + 1e-9
    )


def test_functions_vectorise_over_numpy_arrays():
    speeds = np.array([10.0, V70, 30.0])
    stops = stopping_distance_m(speeds, 1.0, 9.81, 0.5)
    assert stops.shape == (3,) and stops[1] == pytest.approx(28.99, abs=0.01)
    rel = relative_stopping_distance_m(speeds[:, None], 9.81, 0.5, lead_speed_mps=np.array([0.0, 5.0]))
    assert rel.shape == (3, 2) and np.allclose(rel[:, 0], stops)
    lat = lateral_clear_distance_m(speeds, np.array([2.3, 2.3, 2.3]), 1.0, 9.81, 0.5)
    assert lat.shape == (3,) and lat[1] == pytest.approx(23.04, abs=0.02)


def _brute_force_shrink(v, a, tr, vo, ao, tb, dt=1e-4):
    """Largest x_e - x_o by stepping both cars with exact piecewise integration on a fine grid."""
    t = np.arange(0.0, tr + v / a + tb + (vo / ao if ao > 0 else 0.0) + 2.0, dt)
    ve = np.clip(v - a * np.clip(t - tr, 0, None), 0, None)
    vl = np.clip(vo - ao * np.clip(t - tb, 0, None), 0, None)
    rel = ve - vl
    d = np.concatenate([[0.0], np.cumsum(0.5 * (rel[1:] + rel[:-1]) * dt)])
    return max(d.max(), 0.0)


@settings(max_examples=60, deadline=None)
@given(
    v=st.floats(5.0, 40.0),
    a=st.floats(2.0, 10.0),
    tr=st.floats(0.0, 2.0),
    vo=st.floats(0.0, 40.0),
    ao=st.sampled_from([0.0, 2.0, 6.0, 9.0]),
    tb=st.floats(0.0, 3.0),
)
def test_relative_stopping_matches_a_brute_force(v, a, tr, vo, ao, tb):
    closed = relative_stopping_distance_m(v, a, tr, lead_speed_mps=vo, lead_decel_mps2=ao, lead_brake_after_s=tb)
    assert closed == pytest.approx(_brute_force_shrink(v, a, tr, vo, ao, tb), abs=5e-3)


# ---------------------------------------------------------------------------------------------
# Whole specs.


def test_debris_gaps_by_hand():
    # t_r = 0.4 s (the spec's reaction; the runner decides in the step the debris appears), offset 2.3 m, 70 km/h:
    # braking needs 19.444 x 0.4 + 19.444^2 / (2 x 9.81) = 7.78 + 19.27 = 27.05 m; steering 7.78 + 19.444 x
    # sqrt(2 x 2.3 / 9.81) = 7.78 + 13.31 = 21.09 m
    far = feasibility(debris_spec(60.0), PARAMS)
    assert far.applicable and far.feasible and far.can_brake and far.can_steer
    assert far.reaction_s == pytest.approx(0.4) and far.detection_s == 0.0
    assert far.brake_margin_m == pytest.approx(60.0 - 27.05, abs=0.01)
    assert far.side("left").offset_m == pytest.approx(2.3)
    assert far.side("left").margin_m == pytest.approx(60.0 - 21.09, abs=0.02)
    assert far.spec_stopping_distance_m == pytest.approx(7.78 + 31.51, abs=0.01)  # the default brake_mps2 = 6
    mid = feasibility(debris_spec(25.0), PARAMS)
    assert not mid.can_brake and mid.can_steer and mid.feasible
    short = feasibility(debris_spec(20.0), PARAMS)
    assert not short.can_brake and not short.can_steer and short.feasible is False
    assert not feasibility(debris_spec(15.0), PARAMS).feasible
    assert "unavoidable" in short.reason
    # between 20.68 m (braking while steering: 12.90 + 7.78, test_braking_while_steering_by_hand) and 21.09 m
    # (steering alone)
    between = feasibility(debris_spec(20.9), PARAMS)
    assert between.feasible and between.can_combine and not between.can_steer and not between.can_brake


def test_half_the_friction_doubles_the_braking_term():
    spec = debris_spec(60.0, mu=0.5)
    f = feasibility(spec, PARAMS)
    assert f.stopping_distance_m == pytest.approx(7.78 + 38.54, abs=0.01)  # 19.444^2 / (2 x 4.905) = 38.54 m
    assert f.spec_brake_mps2 == pytest.approx(4.905)  # the spec's 6 m/s^2 is capped at mu g
    assert feasibility(debris_spec(45.0, mu=0.5), PARAMS).can_brake is False


def test_ttc_placement_sets_the_gap():
    f = feasibility(debris_spec(50.0, ttc_s=2.0), PARAMS)
    assert f.gap_m == pytest.approx(2.0 * V70)


def test_a_side_without_a_lane_is_not_free():
    right = feasibility(debris_spec(25.0, ego_lane=0), PARAMS)
    assert not right.side("right").free and right.side("left").free and right.can_steer
    left = feasibility(debris_spec(25.0, ego_lane=2), PARAMS)
    assert not left.side("left").free and left.side("right").free
    assert "no lane" in left.side("left").reason


def test_a_blocking_actor_beside_closes_its_side_and_one_far_ahead_does_not():
    beside = {"kind": "blocking", "lane": 2, "appear_s": 0.0, "offset_m": 4.0}
    f = feasibility(debris_spec(25.0, actors=[beside]), PARAMS)
    assert not f.side("left").free and "blocking" in f.side("left").reason and f.side("right").free
    assert f.actor_index == 1 and f.actor_kind == "debris"
    far = feasibility(debris_spec(25.0, actors=[{**beside, "offset_m": 30.0}]), PARAMS)
    assert far.side("left").free
    both = [beside, {**beside, "lane": 0}]
    closed = feasibility(debris_spec(25.0, actors=both), PARAMS)
    assert not closed.can_steer and not closed.feasible  # 25 m: only steering would have done


def test_traffic_beside_closes_its_side_unless_told_otherwise():
    spec = debris_spec(25.0, traffic={"beside": "left"})
    assert not feasibility(spec, PARAMS).side("left").free
    assert feasibility(spec, PARAMS, traffic_beside_blocks=False).side("left").free


def test_the_library():
    params = VehicleParams()
    f = feasibility(load_scenario("highway-obstacle"), params)  # 60 m at 70 km/h, stopped car
    assert f.applicable and f.feasible and f.can_brake and f.can_steer
    assert f.side("left").offset_m == pytest.approx(0.9 + 1.0 + 0.5)
    blocked = feasibility(load_scenario("blocked-both"), params)
    assert blocked.can_brake and not blocked.can_steer and not any(s.free for s in blocked.sides)
    left = feasibility(load_scenario("blocked-left"), params)
    assert not left.side("left").free and left.side("right").free
    ccrb = feasibility(load_scenario("braking-lead"), params)
    assert ccrb.applicable and ccrb.can_brake  # equal speeds: the ego reacts to the lead's braking
    assert ccrb.reaction_s == pytest.approx(2.0) and ccrb.detection_s == pytest.approx(0.0)  # 2.0 s: 30 steps
    for name in ("cut-in", "cut-out"):
        other = feasibility(load_scenario(name), params)
        assert not other.applicable and other.feasible is None and name in other.reason
    assert not feasibility(load_scenario("paper-maneuver"), params).applicable


def test_to_dict_is_json_ready():
    for spec in (debris_spec(25.0), load_scenario("cut-in")):
        data = feasibility(spec, PARAMS).to_dict()
        json.dumps(data, allow_nan=False)
    assert data["feasible"] is None and data["gap_m"] is None
    full = feasibility(debris_spec(25.0), PARAMS).to_dict()
    assert set(full["sides"]) == {"left", "right"} and full["sides"]["left"]["free"] is True


def test_mirroring_the_road_swaps_the_sides():
    for lanes, lane, blocked in ((3, 1, 2), (3, 0, None), (4, 1, 0)):
        actors = [] if blocked is None else [{"kind": "blocking", "lane": blocked, "appear_s": 0.0, "offset_m": 0.0}]
        mirrored = [] if blocked is None else [{**actors[0], "lane": lanes - 1 - blocked}]
        a = feasibility(debris_spec(25.0, lanes=lanes, ego_lane=lane, actors=actors), PARAMS)
        b = feasibility(debris_spec(25.0, lanes=lanes, ego_lane=lanes - 1 - lane, actors=mirrored), PARAMS)
        for side, other in (("left", "right"), ("right", "left")):
            sa, sb = a.side(side), b.side(other)
            assert (sa.free, sa.offset_m, sa.margin_m) == (
                sb.free,
                pytest.approx(sb.offset_m),
                pytest.approx(sb.margin_m),
            )
        assert a.brake_margin_m == pytest.approx(b.brake_margin_m) and a.feasible == b.feasible


@pytest.mark.parametrize(
    "kind, own",
    [
        ("debris", {}),
        ("stopped-car", {}),
        ("slow-lead", {"speed_kmh": 30.0}),
        ("braking-lead", {"speed_kmh": 40.0, "brake_after_s": 0.5}),
    ],
)
@pytest.mark.parametrize("mu", [0.3, 1.0])
def test_feasibility_never_appears_as_the_gap_shrinks(kind, own, mu):
    gaps = np.arange(5.0, 120.0, 0.5)
    flags = [feasibility(debris_spec(float(g), mu=mu, kind=kind, **own), PARAMS) for g in gaps]
    feasible = np.array([f.feasible for f in flags])
    brake = np.array([f.can_brake for f in flags])
    steer = np.array([f.can_steer for f in flags])
    combine = np.array([f.can_combine for f in flags])
    for flag in (feasible, brake, steer, combine):
        assert not np.any(flag[:-1] & ~flag[1:])  # once true, true for every larger gap
    assert not feasible[0] and feasible[-1]  # the sweep crosses the boundary


def test_the_public_functions_name_their_parameters():
    path = (
        next(p for p in Path(__file__).resolve().parents if (p / "pyproject.toml").is_file())
        / "tests"
        / "test_docstrings.py"
    )
    spec = importlib.util.spec_from_file_location("_docstring_rules", path)
    rules = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(rules)
    objects = rules.public_objects(module)
    assert len(objects) >= 8
    problems = [p for name, obj in objects for p in rules.docstring_problems(obj, name)]
    assert problems == []


@settings(max_examples=15, deadline=None)
@given(
    v=st.floats(10.0, 35.0),
    h=st.floats(1.0, 4.0),
    tr=st.floats(0.0, 1.0),
    vo=st.floats(0.0, 30.0),
    ao=st.sampled_from([0.0, 6.0]),
    tb=st.floats(0.0, 1.0),
)
def test_braking_while_steering_matches_a_brute_force(v, h, tr, vo, ao, tb):
    friction, dt = 9.81, 2e-4
    best = np.inf
    for theta in np.radians(np.arange(0.0, 89.0, 0.25)):
        ax, ay = friction * np.sin(theta), friction * np.cos(theta)
        t_c = tr + np.sqrt(2 * h / ay)
        if ax * (t_c - tr) >= v:
            continue  # stops before it gets there
        t = np.arange(0.0, t_c + dt / 2, dt)
        ve = v - ax * np.clip(t - tr, 0, None)
        vl = np.clip(vo - ao * np.clip(t - tb, 0, None), 0, None)
        rel = ve - vl
        shrink = np.concatenate([[0.0], np.cumsum(0.5 * (rel[1:] + rel[:-1]) * dt)])
        best = min(best, max(shrink.max(), 0.0))
    lead = dict(lead_speed_mps=vo, lead_decel_mps2=ao, lead_brake_after_s=tb)
    assert combined_clear_distance_m(v, h, 1.0, friction, tr, **lead) == pytest.approx(best, abs=0.02)


# ---------------------------------------------------------------------------------------------
# The limit in every verdict.


def test_the_limit_by_hand():
    # debris 25 m ahead at 70 km/h, t_r 0.4 s, offset 2.3 m: steering alone needs 19.44 (0.4 + sqrt(4.6 / 9.81))
    # = 21.09 m, braking 27.05 m; braking while steering is a little less than steering alone
    limit = physical_limit(debris_spec(25.0), PARAMS)
    steer = V70 * (0.4 + np.sqrt(2 * 2.3 / 9.81))
    assert limit.applicable and limit.steer_m == pytest.approx(steer)
    assert limit.brake_m == pytest.approx(27.05, abs=0.01)
    assert steer - 0.6 < limit.combined_m < steer and limit.distance_m == limit.combined_m
    assert limit.way.startswith("steering and braking")
    assert limit.margin_m == pytest.approx(25.0 - limit.distance_m)
    # acting at once, the ideal controller needs distance - v t_r: its time to collision then
    assert limit.latest_trigger_ttc_s == pytest.approx(limit.distance_m / V70 - 0.4)
    assert limit.words(collided=False).startswith(f"avoided {limit.margin_m:.1f} m from the limit")
    assert limit.words(collided=True).startswith(f"hit although {limit.margin_m:.1f} m beyond the limit")


def test_the_limit_without_a_free_side_is_braking():
    both = [{"kind": "blocking", "lane": lane, "appear_s": 0.0, "offset_m": 0.0} for lane in (0, 2)]
    limit = physical_limit(debris_spec(20.0, actors=both), PARAMS)
    assert limit.way == "braking" and np.isinf(limit.steer_m) and limit.distance_m == limit.brake_m
    assert limit.margin_m < 0 and "no controller could avoid it" in limit.words(collided=True)
    assert json.loads(json.dumps(limit.to_dict(), allow_nan=False))["steer_m"] is None


def test_the_limit_is_symmetric_and_does_not_depend_on_the_gap():
    a = physical_limit(debris_spec(25.0, ego_lane=0), PARAMS)
    b = physical_limit(debris_spec(25.0, ego_lane=2), PARAMS)
    assert a.distance_m == pytest.approx(b.distance_m) and a.way.replace("left", "right") == b.way
    far = physical_limit(debris_spec(60.0), PARAMS)
    assert far.distance_m == pytest.approx(physical_limit(debris_spec(25.0), PARAMS).distance_m)


def test_the_limit_does_not_apply_where_feasibility_does_not():
    limit = physical_limit(load_scenario("cut-in"), PARAMS)
    assert not limit.applicable and limit.words(collided=False).startswith("no limit: ")
    assert limit.to_dict()["distance_m"] is None


def test_a_pass_closer_than_the_limit_keeps_is_no_avoidance_in_its_sense():
    limit = physical_limit(debris_spec(25.0), PARAMS)  # the limit keeps clearance_m = 0.4 m (debris_spec)
    assert limit.clearance_m == 0.4
    assert limit.words(collided=False, min_clearance_m=0.07).startswith("missed it by 0.07 m, not the 0.4 m")
    assert limit.words(collided=False, min_clearance_m=0.45).startswith("avoided")


def test_a_lead_braking_between_two_traffic_steps_is_seen_at_the_next_one():
    params = VehicleParams()
    on_the_grid = feasibility(load_scenario("braking-lead"), params)
    late = feasibility(load_scenario("braking-lead", ["obstacle.brake_after_s=2.03"]), params)
    # 2.03 s falls between the 30th and 31st step at 15 Hz: it is seen at 31 / 15 = 2.0667 s
    assert on_the_grid.detection_s == pytest.approx(0.0)
    assert late.detection_s == pytest.approx(31 / 15 - 2.03)
    assert late.reaction_s == pytest.approx(31 / 15)
