"""ISO 3888 tracks: the geometry against the standard's formulas, the cone and gate checks, runs on both engines."""

import math

import numpy as np
import pytest

from swerve.control.double_lane_change import DoubleLaneChangeSpec, build, shoot
from swerve.control.library import MIRROR_INPUTS, MIRROR_STATES
from swerve.scenarios import SpecError, load_scenario
from swerve.scenarios.episode.runner import run_episode
from swerve.scenarios.world.geometry import ego_body, polygon_distance
from swerve.scenarios.world.tracks import CONE_SPACING_M, iso3888_1, iso3888_2, point_to_body_m
from swerve.vehicle import VehicleParams

B = 1.8  # the car's width [m]: the widths below are the standard's formulas at b = 1.8 m, worked by hand
PASSING_SPEED_KMH = 50.0  # the entry speed the README states for the LPV controller on ISO 3888-2


def test_iso3888_2_lanes_are_the_standards():
    track = iso3888_2(B)
    first, middle, last = track.gates
    assert [round(g.x_end_m - g.x_start_m, 9) for g in track.gates] == [12.0, 11.0, 12.0]
    assert middle.x_start_m - first.x_end_m == 13.5 and last.x_start_m - middle.x_end_m == 12.5
    assert track.length_m == 61.0  # "the total length of the track shall be 61 m"
    assert first.y_high_m - first.y_low_m == pytest.approx(2.23)  # 1.1 b + 0.25
    assert middle.y_high_m - middle.y_low_m == pytest.approx(2.80)  # b + 1
    assert middle.y_low_m - first.y_high_m == pytest.approx(1.0)  # 1 m between lanes 1 and 3
    assert last.y_high_m - last.y_low_m == pytest.approx(3.0)  # max(1.3 b + 0.25, 3) = 3 for b = 1.8
    assert last.y_low_m == first.y_low_m  # the exit lane's right-hand limit is lane 1's
    assert iso3888_2(B, exit_width="formula").gates[2].y_high_m - first.y_low_m == pytest.approx(2.59)
    assert iso3888_2(B, exit_width="at-most-3").gates[2].y_high_m - first.y_low_m == pytest.approx(2.59)
    centred = iso3888_2(B, exit_alignment="centre").gates[2]
    assert centred.y_low_m == -centred.y_high_m


def test_iso3888_1_lanes_are_the_standards():
    track = iso3888_1(B)
    first, middle, last = track.gates
    assert (first.x_start_m, first.x_end_m, middle.x_start_m, middle.x_end_m, last.x_start_m, last.x_end_m) == (
        0.0,
        15.0,
        45.0,
        70.0,
        95.0,
        125.0,
    )
    assert [g.y_high_m - g.y_low_m for g in track.gates] == pytest.approx([2.23, 2.41, 2.59])  # 1.1, 1.2, 1.3 b + 0.25
    assert middle.y_low_m - first.y_low_m == pytest.approx(3.5)  # same-side limits 3.5 m apart
    centre = iso3888_1(B, offset_reference="centre").gates[1]
    assert (centre.y_low_m + centre.y_high_m) / 2 == pytest.approx(3.5)


@pytest.mark.parametrize("track", [iso3888_1(B), iso3888_2(B)], ids=lambda t: t.name)
def test_cones_stand_tangent_outside_every_lane_at_most_3_m_apart(track):
    rows = track.cone_rows()
    for gate in track.gates:
        mine = rows[(rows[:, 0] >= gate.x_start_m) & (rows[:, 0] <= gate.x_end_m)]
        assert mine[0, 0] == gate.x_start_m and mine[-1, 0] == gate.x_end_m
        assert np.max(np.diff(mine[:, 0])) <= CONE_SPACING_M + 1e-9
        assert np.allclose(gate.y_low_m - mine[:, 1], track.cone_radius_m)  # the limit touches the base circle
        assert np.allclose(mine[:, 2] - gate.y_high_m, track.cone_radius_m)


def test_cone_distance_is_the_distance_to_the_body_polygon():
    params = VehicleParams()
    rng = np.random.default_rng(4)
    states = np.zeros((40, 8))
    states[:, 5], states[:, 6], states[:, 7] = (
        rng.uniform(-3, 3, 40),
        rng.uniform(-2, 2, 40),
        rng.uniform(-0.6, 0.6, 40),
    )
    points = rng.uniform(-5, 5, (30, 2))
    fast = point_to_body_m(points, states, params)
    speck = np.array([[1, 1], [1, -1], [-1, -1], [-1, 1]]) * 1e-10  # a point as a polygon the SAT test takes
    for n, state in enumerate(states):
        corners = ego_body(state, params).corners()
        for k, point in enumerate(points):
            assert fast[n, k] == pytest.approx(polygon_distance(point + speck, corners), abs=1e-9)


def test_out_and_back_reference_is_mirror_symmetric():
    """A right-hand out-and-back is the left-hand one mirrored: the model is symmetric in y."""
    params = VehicleParams()
    left = DoubleLaneChangeSpec(50.0, 3.5, "left", 0.5, 1.6, 2.3, 1.6, 5.0, 0.0, 1 / 960)
    right = DoubleLaneChangeSpec(50.0, 3.5, "right", 0.5, 1.6, 2.3, 1.6, 5.0, 0.0, 1 / 960)
    ref_left, ref_right = (build(s, params, shoot(s, params)) for s in (left, right))
    assert np.allclose(ref_right.states, ref_left.states * MIRROR_STATES, atol=1e-6)
    assert np.allclose(ref_right.inputs, ref_left.inputs * MIRROR_INPUTS, atol=1e-8)
    middle = left.back_start_step
    assert ref_left.states[middle, 6] == pytest.approx(3.5, abs=1e-5) and abs(ref_left.states[-1, 6]) < 1e-5


def _track_run(engine, *overrides):
    spec = load_scenario("iso3888-2", [f"ego.speed_kmh={PASSING_SPEED_KMH}", *overrides])
    return run_episode(spec, engine, video=False).summary


@pytest.mark.each_engine("engine")
def test_lpv_passes_iso3888_2_at_the_stated_speed(engine):
    summary = _track_run(engine)
    assert summary["passed"], summary["verdict"]
    assert summary["cone_hits"] == 0 and summary["gates_missed"] == 0 and summary["gates_not_reached"] == 0
    assert summary["track_margin_m"] > 0.0  # every corner inside every lane, not only off the cones
    # coasting from 2 m into section 1: slower at its end than at the release, by less than 1 m/s^2 for 10 m
    assert PASSING_SPEED_KMH - 3.6 * math.sqrt(2 * 1.0 * 10.0) < summary["entry_speed_kmh"] < PASSING_SPEED_KMH


@pytest.mark.sumo
def test_lpv_passes_iso3888_1_on_both_engines():
    # its dry-road gain is one the solver stops short of "optimal" on, accepted by its measured LMIs
    # (control/synthesis.py, check_lmis); designed once (the test design store), then run on each engine
    for engine in ("highway-env", "sumo"):
        summary = run_episode(load_scenario("iso3888-1"), engine, video=False).summary
        assert summary["passed"], (engine, summary["verdict"])
        assert summary["cone_hits"] == 0 and summary["gates_missed"] == 0 and summary["track_margin_m"] > 0.0


@pytest.mark.each_engine("engine")
def test_lqr_passes_iso3888_1_at_its_library_speed(engine):
    # the scenario's outcome with the time-varying LQR, designed on the same reference, too
    summary = run_episode(load_scenario("iso3888-1", ["controller.kind=lqr"]), engine, video=False).summary
    assert summary["passed"], summary["verdict"]
    assert summary["cone_hits"] == 0 and summary["gates_missed"] == 0 and summary["gates_not_reached"] == 0


def test_a_gentle_open_loop_out_and_back_hits_cones():
    summary = _track_run("highway-env", "track.steer_period_s=2.0", "controller.kind=open-loop")
    assert summary["track_reference"]["reason"] is None  # the reference exists: it is too gentle for the track
    assert not summary["passed"] and summary["cone_hits"] > 0, summary["verdict"]


def test_driving_straight_on_misses_the_middle_lane():
    """With no controller the car stays in lane 1: it passes every row of
    section 3 (11 m, cones every 3 m or less: 5 rows) outside.
    """
    summary = _track_run("highway-env", "controller.kind=none")
    assert not summary["passed"] and summary["gates_missed"] == math.ceil(11.0 / CONE_SPACING_M) + 1
    assert summary["cone_hits"] == 0


def test_a_track_that_does_not_fit_on_the_road_is_refused():
    with pytest.raises(SpecError, match="track.kind = iso3888-2 to the right of ego.lane = 0"):
        load_scenario("iso3888-2", ["track.side=right"])
