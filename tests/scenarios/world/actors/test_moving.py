"""Actors that drive (slow-lead, braking-lead, cut-in, cut-out) on both engines:
the motion the spec asks for, avoidance, negative controls.
"""

import numpy as np
import pytest

from swerve.scenarios import load_scenario
from swerve.scenarios.drive.planning import cruising_ego
from swerve.scenarios.engines import ENGINES
from swerve.scenarios.episode.runner import run_episode
from swerve.scenarios.world.actors import ACTORS
from swerve.scenarios.world.actors.base import World
from swerve.scenarios.world.actors.moving import BRAKE_RAMP_S
from swerve.vehicle import VehicleParams


def _actor_bodies(engine_name, scenario, overrides, steps):
    """Actor 0's bodies as its engine reports them, each traffic step, the ego cruising without avoidance."""
    spec = load_scenario(scenario, ["controller.kind=none", *overrides])
    params = VehicleParams()
    ego, _ = cruising_ego(spec, params)
    engine = ENGINES.get(engine_name)()
    actor = ACTORS.get(spec.actors[0].kind)(spec.actors[0], 0, spec)
    bodies = []
    try:
        engine.reset(spec, 0, ego)
        actor.appear(engine, ego.state, params)
        for step in range(steps):
            actor.act(step / spec.rates.traffic_hz, engine, World(ego.state, params, {actor.name: actor.body}))
            engine.step()
            actor.observe(engine)
            bodies.append(actor.body)
    finally:
        engine.close()
    return bodies, 1.0 / spec.rates.traffic_hz


def _lead_speeds(engine_name, overrides, steps):
    """The braking lead's speed and position as its engine reports them, each traffic step."""
    bodies, dt = _actor_bodies(engine_name, "braking-lead", overrides, steps)
    return np.array([b.speed for b in bodies]), np.array([b.x for b in bodies]), dt


@pytest.mark.each_engine("engine_name")
@pytest.mark.parametrize("decel", [2.0, 6.0])
def test_the_braking_lead_brakes_as_specified(engine_name, decel):
    # CCRb: 50 km/h, braking after 2 s at decel to a stop; in the lane beside the ego's, so nothing touches it
    dt = 1.0 / load_scenario("braking-lead").rates.traffic_hz
    steps = int((2.0 + BRAKE_RAMP_S + 50 / 3.6 / decel + 1.0) / dt)
    speeds, positions, dt = _lead_speeds(engine_name, [f"actors.0.decel_mps2={decel}", "actors.0.lane=0"], steps)
    before = speeds[: int(2.0 / dt) - 1]
    np.testing.assert_allclose(before, 50 / 3.6, rtol=1e-9)
    steady = (np.arange(speeds.size) * dt > 2.0 + BRAKE_RAMP_S + dt) & (speeds > 0.5)
    measured = -np.diff(speeds)[steady[1:]] / dt
    assert measured.size > 5
    np.testing.assert_allclose(measured, decel, rtol=0.05)
    assert speeds[-1] == 0.0  # it stops and stays
    # each step moves it by the mean of its two speeds (the engine reports where we put it)
    np.testing.assert_allclose(np.diff(positions), 0.5 * (speeds[1:] + speeds[:-1]) * dt, atol=1e-6)


@pytest.mark.each_engine("engine_name")
@pytest.mark.parametrize("lateral_speed", [0.5, 3.0])
def test_the_cut_in_changes_lane_at_the_given_lateral_speed(engine_name, lateral_speed):
    # UN R157's range of peak lateral speeds; a sinusoidal lane change of dy takes T = 2 dy / v_peak
    spec = load_scenario("cut-in")
    lane_width, dt = spec.road.lane_width_m, 1.0 / spec.rates.traffic_hz
    steps = int((4.0 + 2 * lane_width / lateral_speed + 1.0) / dt)  # it starts at about 3.4 s
    overrides = [f"actors.0.lateral_speed_mps={lateral_speed}", "ego.follow=false"]
    bodies, dt = _actor_bodies(engine_name, "cut-in", overrides, steps)
    y = np.array([b.y for b in bodies])
    assert y[0] == pytest.approx(2.5 * lane_width) and y[-1] == pytest.approx(1.5 * lane_width, abs=1e-9)
    lateral = np.abs(np.diff(y)) / dt
    # a step's mean of (1 - cos) near its peak is within 1 % of the peak at these rates
    assert lateral.max() == pytest.approx(lateral_speed, rel=0.05)
    moving = np.flatnonzero(lateral > 1e-9)
    assert (moving[-1] - moving[0] + 1) * dt == pytest.approx(2 * lane_width / lateral_speed, abs=dt)


@pytest.mark.each_engine("engine_name")
@pytest.mark.parametrize("name", ["slow-lead", "braking-lead", "cut-in", "cut-out", "blocked-left", "steer-and-brake"])
@pytest.mark.parametrize("seed", range(5))
def test_the_lpv_controller_avoids_the_actor(engine_name, name, seed):
    summary = run_episode(load_scenario(name), engine_name, seed=seed, video=False).summary
    assert summary["passed"], summary["verdict"]
    assert summary["min_clearance_obstacle_m"] > 0.3
    if name != "cut-in":  # the following ego lets the cut-in in without an avoidance
        assert summary["triggered"] and summary["side"] in ("left", "right")
    if name == "blocked-left":
        assert summary["side"] == "right"


@pytest.mark.each_engine("engine_name")
def test_blocking_cars_stay_beside_the_ego_and_forcing_their_side_hits_them(engine_name):
    # negative control: the left side forced, with a fixed period (no clearance check), no gap asked for
    # and no re-check; with the re-check the same lane change is aborted to braking
    overrides = ["avoidance.side=left", "avoidance.period_s=3", "avoidance.min_gap_m=0"]
    summary = run_episode(
        load_scenario("blocked-left", [*overrides, "avoidance.recheck=false"]), engine_name, video=False
    ).summary
    assert summary["side"] == "left" and summary["collided"]
    rechecked = run_episode(load_scenario("blocked-left", overrides), engine_name, video=False).summary
    assert rechecked["side"] == "left" and rechecked["aborted_at_s"] is not None
    bodies, dt = _actor_bodies(engine_name, "blocked-left", [], 30)
    speeds = np.array([b.speed for b in bodies])
    np.testing.assert_allclose(speeds, 70 / 3.6, rtol=1e-3)  # at the cruising ego's speed


@pytest.mark.each_engine("engine_name")
def test_with_both_sides_blocked_the_ego_brakes_in_lane_and_without_it_hits(engine_name):
    summary = run_episode(load_scenario("blocked-both"), engine_name, video=False).summary
    assert summary["passed"], summary["verdict"]
    # at rest at the end (0.003 km/h; 1.11 while the anti-lock released the brake below 0.8 m/s)
    assert summary["side"] == "brake" and summary["final_lane"] == 1 and summary["final_speed_kmh"] < 0.1
    summary = run_episode(load_scenario("blocked-both", ["controller.kind=none"]), engine_name, video=False).summary
    assert summary["collided_with"] == "obstacle"


@pytest.mark.each_engine("engine_name")
def test_too_close_to_stop_it_changes_lanes_braking_else_handed_over_and_without_either_hits(engine_name):
    # 40 m from 100 km/h: a brake at 0.9 g needs 44 m; the slower car in the left lane is closed to a coasting
    # lane change (the scenario's comments); only a lane change that brakes remains (the library's braking levels,
    # 1.5 and 3 m/s^2: the gentler first)
    result = run_episode(load_scenario("steer-and-brake"), engine_name, video=False)
    summary, record = result.summary, result.record
    assert summary["passed"], summary["verdict"]
    level = summary["lane_change_brake_mps2"]
    assert summary["side"] == "left" and level in (1.5, 3.0) and summary["final_lane"] == 1
    # it slowed by at least 90 % of the brake's a T over the steering (the wheels take 3 %, drag adds)
    start, end = (np.searchsorted(record["t"], summary["trigger_time_s"] + dt) for dt in (0.0, summary["period_s"]))
    assert record["states"][start, 0] - record["states"][end, 0] > 0.9 * level * summary["period_s"]
    # without it the decision's last stage remains: a coasting lane change that hands over to the following law
    # behind the slower car (docs/guide/avoidance.md); tried after every lane change that brakes
    without = load_scenario("steer-and-brake", ["avoidance.steer_and_brake=false"])
    summary = run_episode(without, engine_name, video=False).summary
    assert summary["passed"], summary["verdict"]
    assert summary["side"] == "left" and summary["lane_change_brake_mps2"] == 0.0 and summary["final_lane"] == 1
    assert summary["final_speed_kmh"] < 65.0  # it ended behind the 60 km/h car, not at its own 100 km/h
    # the negative control: with neither, no lane change is free and the brake in lane hits
    neither = load_scenario("steer-and-brake", ["avoidance.steer_and_brake=false", "ego.follow=false"])
    summary = run_episode(neither, engine_name, video=False).summary
    assert summary["side"] == "brake" and summary["collided_with"] == "obstacle"


@pytest.mark.each_engine("engine_name")
@pytest.mark.parametrize("name", ["slow-lead", "braking-lead", "cut-in", "cut-out"])
def test_without_avoidance_the_ego_runs_into_the_actor(engine_name, name):
    # cut-in: an ego that neither follows nor avoids; the others hold their speed already
    overrides = ["controller.kind=none", "ego.follow=false"]
    summary = run_episode(load_scenario(name, overrides), engine_name, video=False).summary
    assert summary["collided"] and summary["collided_with"] in ("obstacle", "vehicle")


def test_a_car_moving_across_is_predicted_to_come_across(params):
    # a car beside the ego's straight path, drifting towards it at 2 m/s: clear at rest, in the way moving
    from swerve.scenarios.drive.prediction import LATERAL_HORIZON_S, predicted_clearance
    from swerve.scenarios.world.geometry import Body

    states = np.zeros((2881, 8))
    states[:, 5] = 20.0 * np.arange(2881) / 960
    beside = Body(0.0, 3.0, 20.0, 4.5, 1.8)  # driving along with the ego, 3 m to its left
    assert predicted_clearance(states, 1 / 960, 0.0, params, [beside]) == pytest.approx(3.0 - 1.8, abs=1e-6)
    drifting = Body(0.0, 3.0, 20.0, 4.5, 1.8, lateral_speed=-2.0)
    assert 2.0 * LATERAL_HORIZON_S > 3.0 - 1.8  # it can cover the gap within the horizon
    assert predicted_clearance(states, 1 / 960, 0.0, params, [drifting]) < 0.0


def test_a_braking_lead_is_predicted_braking():
    # the clearance prediction uses its deceleration: a standing start position, not a moving one
    from swerve.scenarios.drive.prediction import travelled
    from swerve.scenarios.world.geometry import Body

    braking = Body(0.0, 0.0, 10.0, 4.5, 1.8, accel=-5.0)
    np.testing.assert_allclose(travelled(braking, [1.0, 2.0, 5.0]), [7.5, 10.0, 10.0])  # stops after 2 s, 10 m
    steady = Body(0.0, 0.0, 10.0, 4.5, 1.8)
    np.testing.assert_allclose(travelled(steady, [1.0, 2.0]), [10.0, 20.0])


ENTERING_CAR = [  # 4 lanes, the left lane forced; a 55 km/h car from lane 3 moves into it beside the ego
    "road.lanes=4",
    "traffic.vehicles=0",
    "avoidance.side=left",
    "actors.1.kind=cut-in",
    "actors.1.lane=3",
    "actors.1.to_lane=2",
    "actors.1.appear_s=2.6",
    "actors.1.distance_m=10",
    "actors.1.speed_kmh=55",
    "actors.1.change_gap_m=30",
    "actors.1.lateral_speed_mps=2.0",
]


@pytest.mark.each_engine("engine_name")
@pytest.mark.parametrize("speed_kmh", [58, 62, 66])
def test_a_car_entering_the_target_lane_is_never_hit(engine_name, speed_kmh):
    overrides = [*ENTERING_CAR, f"actors.1.speed_kmh={speed_kmh}"]
    summary = run_episode(load_scenario("highway-obstacle", overrides), engine_name, video=False).summary
    assert summary["passed"], summary["verdict"]


@pytest.mark.each_engine("engine_name")
def test_the_recheck_aborts_to_braking_when_a_car_enters_the_target_lane(engine_name):
    result = run_episode(load_scenario("highway-obstacle", ENTERING_CAR), engine_name, video=False)
    summary = result.summary
    assert summary["side"] == "left" and summary["aborted_at_s"] > summary["trigger_time_s"]
    assert summary["passed"], summary["verdict"]
    assert [e["event"] for e in result.events if e["event"] in ("trigger", "abort")] == ["trigger", "abort"]
    # negative control: the same lane change without the re-check runs into the entering car
    unchecked = run_episode(
        load_scenario("highway-obstacle", [*ENTERING_CAR, "avoidance.recheck=false"]), engine_name, video=False
    )
    assert unchecked.summary["collided"] and unchecked.summary["aborted_at_s"] is None
