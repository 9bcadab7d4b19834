"""Decisions that look ahead: a braking lead's time to collision, a car moving across in the side choice."""

import math

import numpy as np
import pytest

from swerve.scenarios import load_scenario
from swerve.scenarios.drive.decision import free_sides
from swerve.scenarios.drive.prediction import time_to_collision
from swerve.scenarios.episode.runner import run_episode
from swerve.scenarios.world.geometry import Body, front_x, lane_centre
from swerve.vehicle import VehicleParams


def _ego(speed_mps):
    state = np.zeros(8)
    state[0] = speed_mps
    return state


def _lead(state, params, gap_m, speed_mps, accel_mps2):
    length = 4.5
    return Body(front_x(state, params) + gap_m + length / 2, 0.0, speed_mps, length, 1.8, accel=accel_mps2)


def test_a_braking_lead_meets_the_ego_when_its_braking_has_closed_the_gap():
    params, v = VehicleParams(), 50 / 3.6
    state = _ego(v)
    # same speed, the lead braking at a: the gap closes as a t^2 / 2, so t = sqrt(2 g / a) while it still moves
    assert time_to_collision(state, params, _lead(state, params, 12.0, v, -6.0)) == pytest.approx(math.sqrt(2 * 12 / 6))
    # a gap longer than the lead's stopping distance (v^2 / 2a = 48 m at 2 m/s^2 from 50 km/h): it stops first,
    # then the ego covers the rest at its speed
    stop_s, stopping_m = v / 2.0, v**2 / 4.0
    expected = stop_s + (60.0 + stopping_m - v * stop_s) / v
    assert time_to_collision(state, params, _lead(state, params, 60.0, v, -2.0)) == pytest.approx(expected)
    # no acceleration: the constant-speed gap over closing speed; an opening gap never closes
    assert time_to_collision(state, params, _lead(state, params, 30.0, v - 5.0, 0.0)) == pytest.approx(6.0)
    assert math.isinf(time_to_collision(state, params, _lead(state, params, 30.0, v + 1.0, 0.0)))


@pytest.mark.each_engine("engine_name")
def test_the_trigger_sees_the_ccrb_lead_braking_before_the_gap_shrinks(engine_name):
    # the lead brakes from 2 s (6 m/s^2 reached over 0.5 s) 12 m ahead at the ego's speed: the constant-speed
    # time to collision is infinite then; with its braking it is sqrt(2 x 12 / 6) = 2 s < 2.6 s once at full
    # deceleration, so the trigger must fire within the 0.5 s ramp (and a traffic step)
    summary = run_episode(load_scenario("braking-lead"), engine_name, video=False).summary
    assert summary["passed"], summary["verdict"]
    assert 2.0 < summary["trigger_time_s"] <= 2.5 + 1 / 15 + 1e-9


def test_a_car_moving_across_closes_the_lane_it_is_moving_into():
    spec = load_scenario("highway-obstacle", ["road.lane_width_m=3.5", "ego.lane=0"])
    width, params = spec.road.lane_width_m, VehicleParams()
    # from lane 2's centre (8.75 m) at 2 m/s to the right it is in lane 1 (below 7 m) within 1 s
    drifting = [Body(0.0, lane_centre(2, width), 20.0, 4.5, 1.8, lateral_speed=-2.0)]
    steady = [Body(0.0, lane_centre(2, width), 20.0, 4.5, 1.8)]
    leaving = [Body(0.0, lane_centre(2, width), 20.0, 4.5, 1.8, lateral_speed=2.0)]
    args = (0.0, 20.0, params.length, 0, 5.0)
    assert free_sides(spec, *args[:4], steady, args[4]) == ["left"]
    assert free_sides(spec, *args[:4], leaving, args[4]) == ["left"]
    assert free_sides(spec, *args[:4], drifting, args[4]) == []


def test_a_brake_in_lane_brakes_fully_when_the_gentle_one_would_not_stop_in_time():
    from swerve.scenarios.drive.decision import BRAKE_FRICTION_USE, STOP_MARGIN_M, AvoidanceDecision

    spec, params = load_scenario("blocked-both"), VehicleParams()
    decision = AvoidanceDecision(spec, params, planner=None)

    class Ego:
        state = _ego(25.0)

    gentle = spec.avoidance.brake_mps2
    stop_gap = 25.0**2 / (2 * gentle) + STOP_MARGIN_M  # the gap the gentle brake needs, margin included
    enough = _lead(Ego.state, params, stop_gap + 1.0, 0.0, 0.0)
    short = _lead(Ego.state, params, stop_gap - 1.0, 0.0, 0.0)
    assert decision.braking_decel(Ego, [enough]) == gentle
    assert decision.braking_decel(Ego, [short]) == pytest.approx(BRAKE_FRICTION_USE * params.mu * params.g)


@pytest.mark.each_engine("engine_name")
def test_with_both_sides_closed_at_110_kmh_the_ego_still_stops(engine_name):
    # the stopped car appears 60 m ahead at 30.6 m/s (2 s to collision: the trigger fires at once); braking at
    # 6 m/s^2 needs 78 m, at 0.9 g 53 m. Full braking stops; the gentle one hits it at about 56 km/h (measured: 52.5).
    summary = run_episode(load_scenario("blocked-both", ["ego.speed_kmh=110"]), engine_name, video=False).summary
    assert summary["side"] == "brake" and summary["passed"], summary["verdict"]
    # stopped seconds before the end, it is at rest (0.005 km/h; 1.15 while the anti-lock released it below 0.8 m/s)
    assert summary["final_speed_kmh"] < 0.1


@pytest.mark.each_engine("engine_name")
def test_at_speed_on_a_wet_road_the_trigger_comes_while_braking_still_stops(engine_name):
    # 130 km/h on mu 0.7, both sides closed, a stopped car 150 m ahead. Stopping 2 m short takes 0.8 mu g from
    # (v^2 / (1.6 mu g) + 2) / v = 3.34 s to collision, checked every traffic step (1/15 s); from the 2.6 s of
    # ttc_s even mu g would need v^2 / (2 mu g) + 2 = 97 m, and there are 94
    v, mu, g = 130 / 3.6, 0.7, 9.81
    expected = (v**2 / (2 * 0.8 * mu * g) + 2.0) / v
    overrides = ["ego.speed_kmh=130", "road.mu=0.7", "actors.4.distance_m=150", "duration_s=12"]
    summary = run_episode(load_scenario("blocked-both", overrides), engine_name, video=False).summary
    assert expected - 1 / 15 - 1e-9 <= summary["ttc_at_trigger_s"] <= expected + 1e-9
    assert summary["side"] == "brake" and summary["passed"], summary["verdict"]
    # the negative control: the fixed 2.6 s threshold brakes too late and hits
    late = run_episode(load_scenario("blocked-both", [*overrides, "avoidance.stop_trigger=false"]), engine_name)
    assert late.summary["ttc_at_trigger_s"] <= 2.6 and late.summary["collided"]


def test_the_closest_approach_of_an_ego_that_brakes_first():
    from swerve.scenarios.drive.decision import closest_approach

    # a standing car 50 m ahead; the ego at 20 m/s braking at 5 m/s^2 stops after 20^2 / (2 x 5) = 40 m: 10 m short
    standing = Body(50.0, 0.0, 0.0, 4.5, 1.8)
    assert closest_approach(0.0, 20.0, standing, 10.0, 5.0, 10.0) == pytest.approx(10.0)
    assert closest_approach(0.0, 20.0, standing, 10.0) == 0.0  # not braking, it drives through
    # a car 30 m ahead at 10 m/s; the ego brakes from 20 to 10 m/s in 2 s: the gap 30 - 10 t + 2.5 t^2 bottoms out
    # at t = 2 s (20 m) and then holds, the two at the same speed
    slower = Body(30.0, 0.0, 10.0, 4.5, 1.8)
    assert closest_approach(0.0, 20.0, slower, 5.0, 5.0, 2.0) == pytest.approx(20.0)
    assert closest_approach(0.0, 20.0, slower, 5.0) == 0.0  # at its speed it would pass it at 3 s
    # braking only 1 s: the gap falls to 30 - 10 + 2.5 = 22.5 m at 1 s, then closes at 5 m/s for 4 s: 2.5 m
    assert closest_approach(0.0, 20.0, slower, 5.0, 5.0, 1.0) == pytest.approx(2.5)
    # a car behind: braking lets it close in; from 20 m behind at the ego's speed the gap shrinks by 2.5 t^2
    behind = Body(-20.0, 0.0, 20.0, 4.5, 1.8)
    assert closest_approach(0.0, 20.0, behind, 4.0, 5.0, 2.0) == 0.0  # -20 + 2.5 x 4 + 10 x 2 = +10: it passed
    assert closest_approach(0.0, 20.0, behind, 2.0, 5.0, 2.0) == pytest.approx(10.0)  # -20 + 2.5 x 4 = -10 at 2 s


def test_a_lane_change_that_brakes_frees_the_side_a_slower_car_closes():
    spec = load_scenario("highway-obstacle", ["road.lane_width_m=3.5", "ego.lane=0"])
    width, params = spec.road.lane_width_m, VehicleParams()
    # 40 m ahead in the left lane at 17 m/s; the ego at 28 m/s closes 11 m/s: 40 - 11 x 5 < 0 at its speed;
    # braking 3 m/s^2 for 2 s first, the gap ends at 40 - 11 x 5 + 3 x 2^2 / 2 + 3 x 2 x (5 - 2) = 9 m
    slow = [Body(40.0, lane_centre(1, width), 17.0, 4.5, 1.8)]
    assert free_sides(spec, 0.0, 28.0, params.length, 0, slow, 5.0) == []
    bodies = (params.length + 4.5) / 2
    gap = 40.0 - 11.0 * 5.0 + 3.0 * 2.0 * 3.0 + 0.5 * 3.0 * 2.0**2 - bodies
    expected = ["left"] if gap >= spec.avoidance.min_gap_m else []
    assert free_sides(spec, 0.0, 28.0, params.length, 0, slow, 5.0, 3.0, 2.0) == expected
    roomy = [Body(60.0, lane_centre(1, width), 17.0, 4.5, 1.8)]  # 20 m more room: 29 m minus the bodies
    assert free_sides(spec, 0.0, 28.0, params.length, 0, roomy, 5.0, 3.0, 2.0) == ["left"]
    assert free_sides(spec, 0.0, 28.0, params.length, 0, roomy, 5.0) == []


def _tried(period_s, clearance_m, brake_mps2=0.0, side="left"):
    return {"side": side, "period_s": period_s, "brake_mps2": brake_mps2, "predicted_clearance_m": clearance_m}


def test_below_the_margin_the_largest_positive_clearance_is_taken_when_braking_would_hit():
    from swerve.scenarios.drive import decision
    from swerve.scenarios.drive.decision import BrakingPrediction, below_the_margin

    hits = BrakingPrediction(8.83, -1.4, -1.4)  # full braking from 70 km/h needs 21.4 m and has 20 m
    tried = [
        _tried(3.0, -0.2),
        {"side": "left", "period_s": 3.0, "brake_mps2": 3.0, "result": "not in the library for this speed and road"},
        _tried(2.0, 0.31),
        _tried(2.5, 0.12, brake_mps2=3.0),
    ]
    assert below_the_margin(tried, hits) == (2, decision.BEST_BRAKING_HITS)
    # stopping 1 m behind it, inside the brake's own 2 m margin, is no better: the same lane change
    short = BrakingPrediction(8.83, 1.0, 1.0)
    assert decision.STOP_MARGIN_M == 2.0
    assert below_the_margin(tried, short) == (2, decision.BEST_BRAKING_SHORT)
    # a brake that stops 3 m short (outside its margin) and touches nothing stays the choice
    assert below_the_margin(tried, BrakingPrediction(6.0, 3.0, 3.0)) == (None, decision.BRAKING_OUTSIDE)
    # an actor 1.7 m beside the lane (3.5 m lanes) and none in the path: braking keeps its margin
    assert below_the_margin(tried, BrakingPrediction(6.0, 1.7, math.inf)) == (None, decision.BRAKING_OUTSIDE)


def test_below_the_margin_only_a_positive_clearance_counts():
    from swerve.scenarios.drive import decision
    from swerve.scenarios.drive.decision import BrakingPrediction, below_the_margin

    hits = BrakingPrediction(8.83, -1.4, -1.4)
    # touching (0) and overlapping (< 0) are not clearances; no lane change tried at all is braking as well
    assert below_the_margin([_tried(3.0, -0.2), _tried(2.0, 0.0)], hits) == (None, decision.BRAKING_NO_POSITIVE)
    assert below_the_margin([], hits) == (None, decision.BRAKING_NO_POSITIVE)
    assert below_the_margin([_tried(2.0, None)], hits) == (None, decision.BRAKING_NO_POSITIVE)


def test_below_the_margin_a_tie_goes_to_the_gentler():
    from swerve.scenarios.drive.decision import CLEARANCE_TIE_M, BrakingPrediction, below_the_margin

    hits = BrakingPrediction(8.83, -1.4, -1.4)
    assert CLEARANCE_TIE_M == 0.01
    # 0.300 and 0.305 m are a tie (within 1 cm): the 2.5 s lane change (about 0.64 times the 2.0 s one's
    # peak lateral acceleration, (2.0 / 2.5)^2) is gentler, though tried later here
    assert below_the_margin([_tried(2.0, 0.305), _tried(2.5, 0.300)], hits)[0] == 1
    # 2 cm apart is no tie: the larger clearance
    assert below_the_margin([_tried(2.0, 0.32), _tried(2.5, 0.30)], hits)[0] == 0
    # the same period: the one that does not brake during the steering is the gentler
    assert below_the_margin([_tried(2.5, 0.30, brake_mps2=3.0), _tried(2.5, 0.30)], hits)[0] == 1
    # the same period and braking on both sides: the first tried (the better free side)
    assert below_the_margin([_tried(2.0, 0.30, side="right"), _tried(2.0, 0.30)], hits)[0] == 0


def _obstacle_17m(engine_name):
    # highway-obstacle, seed 3, the stopped car appearing 17 m ahead at 70 km/h (TTC 0.87 s at once): 2.5 m beyond
    # the point-mass limit, and closer than any lane change of the library can keep 0.5 m from it
    return run_episode(load_scenario("highway-obstacle", ["obstacle.distance_m=17"]), engine_name, seed=3, video=False)


@pytest.mark.each_engine("engine_name")
def test_an_obstacle_17_m_ahead_is_avoided_by_the_lane_change_closest_to_the_margin(engine_name):
    from swerve.scenarios.drive import decision

    result = _obstacle_17m(engine_name)
    summary = result.summary
    trigger = next(event for event in result.events if event["event"] == "trigger")
    # full braking from 19.4 m/s stops in 19.4^2 / (2 x 0.9 g) = 21.4 m: more than the 17 m it has
    assert trigger["braking"]["predicted_clearance_m"] < 0.0
    predicted = [c["predicted_clearance_m"] for c in trigger["candidates"] if "predicted_clearance_m" in c]
    assert 0.0 < max(predicted) < 0.5  # none clears avoidance.clearance_m; one is positive
    assert summary["decision_rule"] == decision.BEST_BRAKING_HITS
    chosen = max(
        (c for c in trigger["candidates"] if c.get("predicted_clearance_m") is not None),
        key=lambda c: c["predicted_clearance_m"],
    )
    assert summary["side"] == chosen["side"] == "left" and summary["period_s"] == chosen["period_s"]
    assert summary["lane_change_shape"] == chosen["shape"] and summary["lane_change_brake_mps2"] == 0.0
    # avoided: no contact, at about the clearance predicted (a lower bound, up to the tracking's centimetres); the
    # scenario's acceptance asks for 0.5 m (acceptance.min_clearance_m), which it honestly fails, and nothing else
    assert not summary["collided"]
    assert summary["min_clearance_obstacle_m"] > 0.8 * max(predicted)
    failed = {criterion["name"] for criterion in summary["criteria"] if not criterion["passed"]}
    assert failed == {"min_clearance_m"}, summary["verdict"]


def test_an_obstacle_17_m_ahead_is_hit_when_below_the_margin_means_braking(monkeypatch):
    # negative control: the rule before, braking whenever no lane change clears the margin
    from swerve.scenarios.drive import decision

    monkeypatch.setattr(decision, "below_the_margin", lambda candidates, braking: (None, "the rule before"))
    summary = _obstacle_17m("highway-env").summary
    assert summary["side"] == "brake" and summary["decision_rule"] == "the rule before"
    assert summary["collided"] and summary["collided_with"] == "obstacle"


def test_a_lane_change_that_brakes_is_predicted_braking_then_coasting_when_nobody_is_ahead():
    from swerve.scenarios.drive.decision import following_motion

    spec = load_scenario("highway-obstacle", ["road.lane_width_m=3.5", "ego.lane=0", "ego.speed_kmh=110"])
    # 3 m/s^2 for 2 s from 28 m/s, then the settling at 22 m/s to the plan's end at 5 s: the following law would
    # speed up (to 110 km/h), and a lane change is handed over only to brake; with no car ahead it ends with the plan
    t, x, closing = following_motion(spec, 0.0, 28.0, 4.4, [], 3.0, 2.0, 5.0, 7.0)
    assert not closing
    assert t[-1] == pytest.approx(5.0)
    expected = np.where(t <= 2.0 + 1e-9, 28.0 * t - 1.5 * t**2, 50.0 + 22.0 * (t - 2.0))
    assert np.allclose(x, expected, atol=1e-9)


def _gaps(t, x, leader, ego_length):
    return leader.x + leader.speed * t - leader.length / 2 - (x + ego_length / 2)


def test_after_the_hand_over_the_predicted_ego_brakes_behind_a_slower_car_within_what_the_road_gives():
    from swerve.scenarios.drive.decision import following_motion

    spec = load_scenario("highway-obstacle", ["road.lane_width_m=3.5", "ego.lane=0", "ego.speed_kmh=120"])
    dt, ego_length, follow_decel = 1 / spec.rates.traffic_hz, 4.4, 6.0
    slow = Body(80.0, lane_centre(1, spec.road.lane_width_m), 12.0, 4.5, 1.8)
    t, x, closing = following_motion(spec, 0.0, 33.0, ego_length, [slow], 3.0, 2.5, 4.5, follow_decel)
    assert not closing
    speeds = np.diff(x) / dt  # each step's mean speed
    k = int(round(2.5 / dt))  # the steering's end
    # 3 m/s^2 while steering; after it never harder than the road allows (mean speeds of two steps differ by d dt)
    assert np.allclose(np.diff(speeds[:k]), -3.0 * dt)
    assert np.all(np.diff(speeds[k:]) >= -follow_decel * dt - 1e-9)
    # it ran until it no longer closed on the slower car, and never reached it
    gaps = _gaps(t, x, slow, ego_length)
    assert speeds[-1] <= slow.speed + follow_decel * dt
    assert gaps.min() > 0.0
    # the friction bound: from the end of the steering on, the ego loses speed at most d, so the gap shrinks by at
    # least (v - v_o)^2 / (2 d) before the two move at one speed
    closing_mps = (x[k + 1] - x[k - 1]) / (2 * dt) - slow.speed
    assert gaps.min() <= gaps[k] - closing_mps**2 / (2 * follow_decel) + 0.5
    # a road that gives 2 m/s^2: at the steering's end 80 + 30 - 75.1 - 4.45 = 30.5 m of bumper gap, closing at
    # 13.5 m/s, which takes at least 13.5^2 / (2 x 2) = 45.6 m to stop: it reaches the slower car
    assert following_motion(spec, 0.0, 33.0, ego_length, [slow], 3.0, 2.5, 4.5, 2.0)[2]


def test_a_lane_change_that_brakes_and_hands_over_frees_a_side_only_as_far_as_the_tires_brake():
    spec = load_scenario("highway-obstacle", ["road.lane_width_m=3.5", "ego.lane=0"])
    width, params = spec.road.lane_width_m, VehicleParams()
    # 40 m ahead in the left lane at 17 m/s; the ego at 28 m/s brakes at 3 m/s^2 for 2 s, settles to 5 s: coasting
    # after its steering the gap ends at 9 m less the bodies (the test above), under min_gap_m: not free
    slow = [Body(40.0, lane_centre(1, width), 17.0, 4.5, 1.8)]
    assert free_sides(spec, 0.0, 28.0, params.length, 0, slow, 5.0, 3.0, 2.0) == []
    # handed over at 2 s, the bumper gap is 40 - 56 + 6 + 34 - 4.45 = 19.55 m closing at 5 m/s: a road that
    # brakes at 1 m/s^2 loses at least 5^2 / 2 = 12.5 m more (7 m left < 15 m): still not free
    assert free_sides(spec, 0.0, 28.0, params.length, 0, slow, 5.0, 3.0, 2.0, 1.0) == []
    # the following law braking up to 6 m/s^2 keeps min_gap_m: the side is free
    assert free_sides(spec, 0.0, 28.0, params.length, 0, slow, 5.0, 3.0, 2.0, 6.0) == ["left"]


def test_a_coasting_lane_change_holds_its_speed_through_its_steering_and_follows_after_it():
    from swerve.scenarios.drive.decision import following_motion

    spec = load_scenario("highway-obstacle", ["road.lane_width_m=3.5", "ego.lane=0", "ego.speed_kmh=110"])
    dt, ego_length = 1 / spec.rates.traffic_hz, 4.4
    # nobody ahead: at its speed to the plan's end (the following law would speed up, and hands over only to brake)
    t, x, closing = following_motion(spec, 0.0, 28.0, ego_length, [], 0.0, 0.0, 4.0, 7.0, 2.0)
    assert not closing and t[-1] == pytest.approx(4.0) and np.allclose(x, 28.0 * t, atol=1e-9)
    # a slower car 60 m ahead that the following law brakes for at once: no braking before the steering's end
    slow = Body(60.0, lane_centre(1, spec.road.lane_width_m), 17.0, 4.5, 1.8)
    t, x, closing = following_motion(spec, 0.0, 28.0, ego_length, [slow], 0.0, 0.0, 4.0, 7.0, 2.0)
    speeds, k = np.diff(x) / dt, int(round(2.0 / dt))
    assert np.allclose(speeds[:k], 28.0) and speeds[k] < 28.0 and not closing


def test_a_far_leader_barely_slower_ends_the_prediction_in_comfortable_braking_and_a_car_behind_is_no_leader():
    from swerve.scenarios.drive.decision import FOLLOW_PREDICTION_S, following_motion
    from swerve.scenarios.drive.following import COMFORT_DECEL_MPS2

    spec = load_scenario("highway-obstacle", ["road.lane_width_m=3.5", "ego.lane=0", "ego.speed_kmh=70"])
    dt, ego_length, params = 1 / spec.rates.traffic_hz, 4.4, VehicleParams()
    # 123 m ahead at 17.4 m/s, the ego at its desired 19.44 m/s: the following law closes the gap only slowly
    far = Body(123.0, lane_centre(1, spec.road.lane_width_m), 17.4, 4.5, 1.8)
    t, x, closing = following_motion(spec, 0.0, 19.44, ego_length, [far], 0.0, 0.0, 5.0, 7.0, 3.0)
    assert not closing and t[-2] == pytest.approx(5.0 + FOLLOW_PREDICTION_S, abs=dt)
    # out of time, still closing: the last point is the comfortable braking to the leader's speed, which takes
    # (v - v_o)^2 / (2 b) of the gap (v the last step's mean speed, up to the law's small deceleration)
    closing_mps = (x[-2] - x[-3]) / dt - far.speed
    gaps = _gaps(t, x, far, ego_length)
    assert 0.0 < closing_mps and gaps[-1] == pytest.approx(
        gaps[-2] - closing_mps**2 / (2 * COMFORT_DECEL_MPS2), abs=0.05
    )
    # a faster car 68 m behind in that lane, at its speed, would drive through the ego past the lane change: it is
    # judged over the lane change only (68 - 1.4 x 5 m), and the side is free
    behind = Body(-68.0, lane_centre(1, spec.road.lane_width_m), 20.8, 4.5, 1.8)
    assert free_sides(spec, 0.0, 19.44, params.length, 0, [far, behind], 5.0, 0.0, 0.0, 7.0, 3.0) == ["left"]


def test_after_the_hand_over_the_recheck_bounds_the_gap_by_what_the_following_law_can_brake():
    from swerve.control.controllers.lpv import LpvController
    from swerve.scenarios.drive.decision import AvoidanceDecision
    from swerve.scenarios.drive.planning import Planner

    spec, params = load_scenario("highway-obstacle", ["ego.speed_kmh=110"]), VehicleParams()
    decision = AvoidanceDecision(spec, params, Planner(spec, params, LpvController()))
    state = np.zeros(8)
    state[0] = 30.0  # the reference at the hand-over: x = 0, 30 m/s; the ego on it (no lead), 1 s from now
    # the following law's largest braking on this road: the rear axle (brake balance l_r / L, so its share of the
    # brake force is l_f / L) at 0.8 of its grip, m a l_f / L = 0.8 mu m (g l_f - a h) / L
    grip = 0.8 * params.mu
    d = grip * params.g * params.lf / (params.lf + grip * params.cg_height)
    # a car 60 m ahead at 20 m/s is 80 m ahead in 1 s: the gap less the 10 m/s closing's 10^2 / (2 d)
    steady = Body(60.0, 0.0, 20.0, 4.5, 1.8)
    gap = 80.0 - 4.5 / 2 - params.length / 2
    assert decision._after_handover(state, 1.0, 0.0, [steady]) == pytest.approx(gap - 10.0**2 / (2 * d))
    # braking at 4 m/s^2, it is at 78 m, 16 m/s, and stops 16^2 / 8 = 32 m further: the ego, stopping in
    # 30^2 / (2 d) = 57.3 m, must stop behind that point (the tighter of the two bounds here)
    braking = Body(60.0, 0.0, 20.0, 4.5, 1.8, accel=-4.0)
    gap = 78.0 - 4.5 / 2 - params.length / 2
    expected = min(gap - 14.0**2 / (2 * d), gap + 32.0 - 30.0**2 / (2 * d))
    assert expected == pytest.approx(gap + 32.0 - 30.0**2 / (2 * d))
    assert decision._after_handover(state, 1.0, 0.0, [braking]) == pytest.approx(expected)


def test_a_coasting_lane_change_that_hands_over_frees_a_side_only_as_far_as_the_tires_brake():
    spec = load_scenario("highway-obstacle", ["road.lane_width_m=3.5", "ego.lane=0"])
    width, params = spec.road.lane_width_m, VehicleParams()
    # 60 m ahead in the left lane at 17 m/s; the ego at 28 m/s: at its speed over 5 s the gap ends at 60 - 55 = 5 m
    # less the bodies: not free for the rule of an ego that does not follow
    roomy = [Body(60.0, lane_centre(1, width), 17.0, 4.5, 1.8)]
    assert free_sides(spec, 0.0, 28.0, params.length, 0, roomy, 5.0) == []
    # handed over at the end of a 2 s steering held at 28 m/s: a bumper gap of 60 + 34 - 56 - 4.45 = 33.55 m,
    # closing at 11 m/s; a road that brakes at 1 m/s^2 needs 11^2 / 2 = 60.5 m to stop closing: it reaches the car
    assert free_sides(spec, 0.0, 28.0, params.length, 0, roomy, 4.0, 0.0, 0.0, 1.0, 2.0) == []
    # the following law braking up to 7 m/s^2 keeps min_gap_m: the side is free
    assert free_sides(spec, 0.0, 28.0, params.length, 0, roomy, 4.0, 0.0, 0.0, 7.0, 2.0) == ["left"]


def test_a_coasting_lane_change_that_needs_the_following_law_to_brake_is_the_last_resort():
    # SUMO's seed 0 at 130 km/h: a stopped car 40 m ahead, a slower car ahead in the left lane. At its speed the ego
    # would close on that car: no side is free for a coasting lane change judged so; the lane changes that brake
    # during the steering arrive too late to keep 0.5 m; last, a coasting one, handed over to the following law
    # that brakes behind the slower car, keeps it. Without the following law (negative control) no lane change
    # hands over, and the best left passes under the margin.
    overrides = ["ego.speed_kmh=130", "obstacle.distance_m=40"]
    result = run_episode(load_scenario("highway-obstacle", overrides), "sumo", seed=0, video=False)
    summary = result.summary
    assert summary["passed"], summary["verdict"]
    assert summary["side"] == "left" and summary["lane_change_brake_mps2"] == 0.0
    candidates = next(event for event in result.events if event["event"] == "trigger")["candidates"]
    placed = [c for c in candidates if "predicted_clearance_m" in c]
    braking = [k for k, c in enumerate(placed) if c["brake_mps2"] > 0]
    chosen = len(placed) - 1  # the first that cleared ends the search
    assert braking and max(braking) < chosen and placed[chosen]["brake_mps2"] == 0.0
    assert all(placed[k]["predicted_clearance_m"] < 0.5 for k in braking)
    unfollowed = load_scenario("highway-obstacle", [*overrides, "ego.follow=false"])
    assert not run_episode(unfollowed, "sumo", seed=0, video=False).summary["passed"]


@pytest.mark.each_engine("engine_name")
def test_at_130_kmh_on_a_wet_road_a_lane_change_that_hands_over_ends_behind_a_slower_car(engine_name):
    # seed 0's traffic: the obstacle 70 m ahead is inside the wet road's stopping distance (33.8^2 / (2 x 0.9 x
    # 0.7 g) = 93 m), one side is closed by a car alongside, the other holds a car at 50 km/h ahead: a lane change
    # that hands over to the following law keeps behind it (it then drives at that car's speed); without the
    # following law (the negative control) it hits: braking in lane (no side is free without the hand-over) or,
    # where another side looked free for a coasting ego, the slower car
    overrides = ["ego.speed_kmh=130", "obstacle.distance_m=70", "road.mu=0.7"]
    summary = run_episode(load_scenario("highway-obstacle", overrides), engine_name, seed=0, video=False).summary
    assert summary["passed"], summary["verdict"]
    assert summary["side"] in ("left", "right") and summary["final_speed_kmh"] < 65.0
    unfollowed = load_scenario("highway-obstacle", [*overrides, "ego.follow=false"])
    late = run_episode(unfollowed, engine_name, seed=0, video=False).summary
    assert late["collided"]
