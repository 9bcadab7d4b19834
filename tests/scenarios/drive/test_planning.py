"""Maneuvers sized to the danger, from the precomputed library: no design during an episode, periods, braking."""

import numpy as np
import pytest

import swerve.control.design as design_module
import swerve.control.reference as reference_module
import swerve.control.synthesis as synthesis_module
from swerve.cli import main
from swerve.control.controllers import resolve_controller
from swerve.control.controllers.contained import contain
from swerve.control.controllers.lpv import LpvController
from swerve.control.controllers.lqr import LqrController
from swerve.control.design import NOMINAL_DESIGN
from swerve.scenarios import load_scenario
from swerve.scenarios.drive.planning import designs_as_the_library
from swerve.scenarios.drive.prediction import predicted_clearance, separation
from swerve.scenarios.episode.runner import run_episode
from swerve.scenarios.world.geometry import Body, polygon_distance, rectangle, rectangles


def _run(overrides=(), backend="highway-env", seed=3, name="highway-obstacle"):
    return run_episode(load_scenario(name, list(overrides)), backend, seed=seed, video=False).summary


@pytest.fixture
def no_design(monkeypatch):
    """Any LMI solve or reference shooting fails the test."""

    def refuse(*args, **kwargs):
        raise AssertionError("a design was made during the episode")

    monkeypatch.setattr(synthesis_module, "synthesize", refuse)
    monkeypatch.setattr(design_module, "synthesize", refuse)  # design.py holds its own name for it
    monkeypatch.setattr(reference_module, "_shoot", refuse)


@pytest.mark.each_engine("backend")
def test_a_trigger_between_grid_speeds_avoids_without_designing(no_design, backend):
    summary = _run(["ego.speed_kmh=73", "obstacle.distance_m=60"], backend)
    assert summary["library"]["used"], summary["library"]
    assert summary["triggered"] and summary["side"] in ("left", "right")
    assert summary["passed"], summary["verdict"]
    entries = [d for d in summary["designs"] if "entry" in d]
    assert entries and {d["entry"]["speed_kmh"] for d in entries} == {70.0}  # the nearest grid speed
    # the decision's wall time is reported; that it is short is what the fixture checks as an outcome (no design,
    # no shooting), its figure would measure the machine
    assert summary["decision_time_ms"] >= 0.0


def test_the_guard_catches_a_design(no_design):
    # the fixture above must fail an episode that does design: a friction the library does not serve
    with pytest.raises(AssertionError, match="a design was made"):
        _run(["road.mu=1.23"])


@pytest.mark.slow
def test_the_period_shortens_as_the_obstacle_gets_closer():
    periods = {}
    for distance in (60, 35, 26):
        summary = _run([f"obstacle.distance_m={distance}"])
        assert summary["passed"], (distance, summary["verdict"])
        periods[distance] = summary["period_s"]
    assert periods[60] >= periods[35] >= periods[26]
    assert periods[26] < periods[60]
    assert periods[60] == 3.0  # with room to spare the gentlest


def test_a_case_no_maneuver_clears_brakes_and_a_fixed_period_does_not():
    sized = _run(["obstacle.distance_m=12"])
    assert sized["side"] == "brake"
    fixed = _run(["obstacle.distance_m=12", "avoidance.period_s=3"])
    # negative control: the first version's fixed 3 s lane change swerves into the obstacle
    assert fixed["side"] in ("left", "right") and fixed["collided"]


@pytest.mark.slow
def test_a_car_the_library_does_not_serve_is_designed_before_the_episode():
    summary = _run(["road.mu=1.2"])
    assert not summary["library"]["used"] and "friction" in summary["library"]["reason"]
    assert summary["passed"]


def test_separation_is_a_lower_bound_of_the_distance():
    rng = np.random.default_rng(7)
    for _ in range(200):
        a_heading, b_heading = rng.uniform(-0.5, 0.5, 2)
        a = rectangle(*rng.uniform(-3, 3, 2), a_heading, 4.4, 1.8)
        b = rectangle(*rng.uniform(-6, 6, 2), b_heading, 4.0, 1.8)
        gap = separation(a[None], np.array([a_heading]), b[None], np.array([b_heading]))[0]
        distance = polygon_distance(a, b)
        assert gap <= distance + 1e-9
        if distance == 0.0:
            assert gap <= 1e-9


def test_separation_of_parallel_rectangles_is_their_gap():
    a = rectangles(np.array([0.0]), np.array([0.0]), np.array([0.0]), 4.0, 2.0)
    b = rectangles(np.array([0.0]), np.array([3.5]), np.array([0.0]), 4.0, 2.0)
    assert separation(a, np.array([0.0]), b, np.array([0.0]))[0] == pytest.approx(1.5)


def test_a_straight_plan_into_a_stopped_car_does_not_clear(params):
    states = np.zeros((2881, 8))  # 3 s at 20 m/s: through x = 30
    states[:, 5] = 20.0 * np.arange(2881) / 960
    stopped = Body(30.0, 0.0, 0.0, 4.0, 1.8)
    assert predicted_clearance(states, 1 / 960, 0.0, params, [stopped]) < 0.0
    beside = Body(30.0, 4.0, 0.0, 4.0, 1.8)
    assert predicted_clearance(states, 1 / 960, 0.0, params, [beside]) == pytest.approx(4.0 - 1.8, abs=1e-6)


@pytest.mark.parametrize(
    "arguments, message",
    [
        (["--speeds-kmh", "abc"], "expected numbers"),
        (["--speeds-kmh", "300"], "speeds_kmh must lie in"),
        (["--periods-s", "1:3:0"], "START:STOP:STEP"),
        (["--lanes", "1.5"], "whole numbers"),
        (["--workers", "0"], "--workers"),
    ],
)
def test_bad_grid_options_to_precompute_get_one_line_and_exit_2(arguments, message, capsys, tmp_path):
    status = main(["precompute", "--out", str(tmp_path / "lib.npz"), *arguments])
    error = capsys.readouterr().err.strip()
    assert status == 2 and len(error.splitlines()) == 1 and message in error
    assert not (tmp_path / "lib.npz").exists()


def test_a_library_that_cannot_be_read_is_one_line_and_exit_2(capsys, tmp_path):
    status = main(["run", "--library", str(tmp_path / "missing.npz"), "--out", str(tmp_path / "out"), "--no-video"])
    error = capsys.readouterr().err.strip()
    assert status == 2 and len(error.splitlines()) == 1 and "no maneuver library at" in error
    assert not (tmp_path / "out").exists()


def test_the_broad_phase_only_leaves_out_bodies_that_stay_clear(params):
    from swerve.scenarios.drive.prediction import cannot_come_within

    rng = np.random.default_rng(11)
    states = np.zeros((1921, 8))
    t = np.arange(1921) / 960
    states[:, 5] = 200.0 + 20.0 * t
    states[:, 6] = 6.0 + 2.0 * (1 - np.cos(np.pi * t / 2))  # a lane change of 4 m over 2 s
    left_out = 0
    for _ in range(300):
        body = Body(
            rng.uniform(180, 300),
            rng.uniform(0, 16),
            rng.uniform(0, 30),
            4.5,
            1.8,
            accel=rng.uniform(-6, 1),
            lateral_speed=rng.uniform(-2, 2),
        )
        lead = rng.uniform(-1, 1)
        if cannot_come_within(states, 1 / 960, lead, params, body, 0.5):
            left_out += 1
            assert predicted_clearance(states, 1 / 960, lead, params, [body]) >= 0.5
    assert left_out > 50  # the check does leave bodies out


class _OwnDesign(LpvController):
    """An LPV controller with a design of its own: the library's gains are not its laws."""

    def design(self, reference, params):
        raise AssertionError("designed")


def test_only_a_controller_that_designs_as_the_library_takes_its_gains():
    nominal = LpvController()
    assert designs_as_the_library(nominal, nominal)
    assert designs_as_the_library(contain(resolve_controller("lpv")), nominal)  # contained: its class is seen through
    assert not designs_as_the_library(_OwnDesign(), nominal)
    assert not designs_as_the_library(LpvController(NOMINAL_DESIGN), nominal)
    assert not designs_as_the_library(LqrController(), nominal)


def test_a_plan_s_feed_forward_never_drives_one_axle_against_the_other(params):
    from swerve.scenarios.drive.planning import Planner

    planner = Planner(load_scenario("highway-obstacle"), params, LpvController())
    speed = 70.0 / 3.6
    cruise_torque = planner.cruise(0.0, 0.0, 1, speed).inputs[0, 1]
    assert cruise_torque > 50.0  # r_e (drag + rolling resistance) at 70 km/h, about 98 N m, on the front axle
    m_r = params.mass * params.wheel_radius
    front_share = params.lr / params.wheelbase
    # -0.1 m/s^2 is -43 N m: the net torque still drives, so it is all on the front axle (the old split gave
    # front +72, rear -17); -0.4 m/s^2 is -174 N m: the net brakes, shared by the brake balance
    for accel in (-0.1, -0.4, 0.5):
        plan = planner.cruise(0.0, 0.0, 1, speed, accel)
        moving = plan.states[:, 0] > 0.0
        front, rear = plan.inputs[moving, 1], plan.inputs[moving, 2]
        assert np.all(front * rear >= 0.0) and np.all(rear <= 0.0)
        trim = planner.cruise(0.0, 0.0, 1, round(speed, 1)).inputs[0, 1]
        assert front + rear == pytest.approx(np.full(front.shape, trim + m_r * accel))
        if trim + m_r * accel < 0.0:
            assert front == pytest.approx(front_share * (front + rear))
    brake = planner.brake(0.0, 0.0, 1, speed, 6.0)
    moving = brake.states[:, 0] > 0.0
    assert brake.inputs[moving, 1] == pytest.approx(np.full(moving.sum(), -front_share * m_r * 6.0))
    assert brake.inputs[moving, 2] == pytest.approx(np.full(moving.sum(), -(1 - front_share) * m_r * 6.0))


def test_every_lane_change_hands_over_once_its_steering_has_ended_and_a_tracks_runs_to_its_end(params):
    import dataclasses

    from swerve.control.double_lane_change import DoubleLaneChangeSpec
    from swerve.scenarios.drive.planning import Planner

    planner = Planner(load_scenario("highway-obstacle", ["ego.speed_kmh=100"]), params, LpvController())
    speed = 100.0 / 3.6
    coasting = planner.maneuver(speed, "left", 2.0, 0.0, "sine")
    braking = planner.maneuver(speed, "left", 2.0, planner.braking_levels()[0], "sine")
    emergency = planner.maneuver(speed, "left", 1.7, 0.0, "emergency")
    assert None not in (coasting, braking, emergency)  # the library serves all three at 100 km/h
    # the steering starts at the plan's start and lasts its period: the hand-over is one period after the trigger
    assert planner.avoid(3.0, 0.0, 1, coasting).follow_from_s == pytest.approx(5.0)
    assert planner.avoid(3.0, 0.0, 1, braking).follow_from_s == pytest.approx(5.0)
    assert planner.avoid(3.0, 0.0, 1, emergency).follow_from_s == pytest.approx(4.7)
    # a track's out-and-back reference must reach its way back: no following law takes it over
    track = DoubleLaneChangeSpec(100.0, 3.5, "left", 0.0, 2.0, 2.0, 2.0, 6.0)
    reference, law = coasting
    assert planner.avoid(3.0, 0.0, 1, (dataclasses.replace(reference, spec=track), law)).follow_from_s is None
    # without the library's cruise gains (verified over speed intervals) the following law has no law for the speeds
    # it would brake through: a lane change settles to its end
    unserved = Planner(load_scenario("highway-obstacle", ["ego.speed_kmh=100"]), params, LpvController(), None)
    assert not unserved.hands_over and unserved.avoid(3.0, 0.0, 1, coasting).follow_from_s is None


def test_a_lane_change_the_following_law_takes_over_goes_on_settling_sideways_while_it_brakes(params):
    from swerve.scenarios.drive.planning import Planner
    from swerve.vehicle.state import PSI, STEER, R, U, V, X, Y

    spec = load_scenario("highway-obstacle", ["ego.speed_kmh=130"])
    planner = Planner(spec, params, LpvController())
    emergency = planner.maneuver(130.0 / 3.6, "left", 1.8, 0.0, "emergency")
    assert emergency is not None  # the library serves it at 130 km/h
    plan = planner.avoid(3.0, 0.0, 1, emergency)
    ego = planner.new_ego()
    ego.set_plan(plan)
    now = plan.follow_from_s
    ego.time_s, ego.state = now, plan.state_at(now).copy()
    # at its steering's end the lane change is not straight yet (else this test could not tell a jump)
    lateral = [U, R, Y, PSI]
    assert abs(plan.state_at(now)[U]) > 0.1 and abs(plan.state_at(now)[R]) > 0.02
    slower = Body(float(ego.state[X]) + 30.0, float(plan.states[-1, Y]), 60.0 / 3.6, 4.5, 1.8)
    # the lateral channels go on as the lane change's reference did, up to its settled last row's own offsets
    # from the lane centre, straight (the following plan's own lateral reference), and so does the steering
    straight = np.array([0.0, 0.0, float(plan.states[-1, Y]), 0.0])
    tolerance = float(np.abs(plan.states[-1, lateral] - straight).max()) + 1e-9
    speeds = []
    for _ in range(12):  # 0.8 s of following at 15 Hz, each step replanned from the plan before it
        planner.follow(now, ego, [slower])
        assert ego.plan.kind == "cruise"
        row = int(round((now - plan.start_s) / plan.dt_s))
        np.testing.assert_allclose(ego.plan.states[0, lateral], plan.states[row, lateral], atol=tolerance)
        steer = ego.plan.inputs[0, STEER]
        assert steer == pytest.approx(plan.inputs[row, STEER], abs=abs(float(plan.inputs[-1, STEER])) + 1e-9)
        speeds.append(ego.plan.states[0, V])
        now += 1.0 / spec.rates.traffic_hz
        ego.time_s = now
    assert speeds[-1] < speeds[0] - 0.5  # the speed is the following law's: it brakes behind the slower car
