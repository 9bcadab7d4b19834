"""Scenario specs: the library loads, bad keys and values are named, overrides are data."""

import re

import pytest

from swerve.scenarios import SpecError, library_names, load_scenario


def test_library_has_the_required_scenarios():
    assert {"highway-obstacle", "highway-obstacle-dense", "paper-maneuver"} <= set(library_names())
    for name in library_names():
        assert load_scenario(name).name == name


def test_overrides_reach_every_documented_key():
    spec = load_scenario(
        "highway-obstacle",
        [
            "ego.lane=0",
            "ego.speed_kmh=80",
            "ego.dv0_mps=0.2",
            "ego.du0_mps=-0.1",
            "road.lanes=4",
            "road.mu=0.8",
            "traffic.vehicles=5",
            "obstacle.distance_m=60",
            "avoidance.side=left",
            "duration_s=8",
        ],
    )
    assert (spec.ego.lane, spec.ego.speed_kmh, spec.ego.dv0_mps, spec.ego.du0_mps) == (0, 80.0, 0.2, -0.1)
    assert (spec.road.lanes, spec.road.mu, spec.traffic.vehicles) == (4, 0.8, 5)
    assert (spec.obstacle.distance_m, spec.avoidance.side, spec.duration_s) == (60.0, "left", 8.0)


@pytest.mark.parametrize(
    "override, message",
    [
        ("road.lane=3", "unknown key road.lane (valid: lanes, lane_width_m"),
        (f"name={'n' * 201}", "name is 201 characters long, at most 200"),
        (f"description={'d' * 2001}", "description is 2001 characters long, at most 2000"),
        ("avoidance.side=up", "avoidance.side must be one of auto, left, right"),
        ("road.lanes=1", "road.lanes must lie in [2, 6]"),
        ("ego.lane=3", "ego.lane must be below road.lanes = 3"),
        ("traffic.vehicles=2.5", "traffic.vehicles must be an integer"),
        ("colour=red", "unknown key colour"),
        ("weather.rain=1", "unknown key weather.rain"),
        ("rates.control_hz=100", "rates must nest"),
        ("road.mu", "--set expects key=value"),
        ("duration_s=200", "road.length_m = 2000 is too short"),
        ("avoidance.lanes=3", "avoidance.lanes = 3 leaves no target lane"),
        ("ego.lane=0;avoidance.side=right", "avoidance.side = right needs 1 lane(s)"),
        ("road.lanes=6;road.lane_width_m=4.5;avoidance.lanes=3;ego.lane=0", "exceeds the 12 m"),
        ("ego.lane=2;traffic.beside=left", "traffic.beside = left: there is no lane"),
        ("ego.lane=1.0", "ego.lane must be an integer"),
    ],
)
def test_bad_overrides_name_the_key(override, message):
    with pytest.raises(SpecError, match=re.escape(message)):
        load_scenario("highway-obstacle", override.split(";"))


def test_obstacle_none_removes_it():
    assert load_scenario("highway-obstacle", ["obstacle.kind=none"]).obstacle is None


def test_values_are_data_not_code():
    with pytest.raises(SpecError, match="must be a number"):
        load_scenario("highway-obstacle", ["ego.speed_kmh=__import__('os').getpid()"])


def test_unknown_scenario_and_bad_files(tmp_path):
    with pytest.raises(SpecError, match="unknown scenario 'nowhere'"):
        load_scenario("nowhere")
    broken = tmp_path / "broken.toml"
    broken.write_text("[road\nlanes = 3")
    with pytest.raises(SpecError, match="not valid TOML"):
        load_scenario(str(broken))
    odd = tmp_path / "odd.toml"
    odd.write_text("[road]\nlanes = 3\nsurface = 'ice'\n")
    with pytest.raises(SpecError, match="unknown key road.surface"):
        load_scenario(str(odd))


def test_polygon_distance_on_known_shapes():
    import numpy as np

    from swerve.scenarios.world.geometry import polygon_distance, rectangle

    unit = rectangle(0.0, 0.0, 0.0, 2.0, 2.0)
    assert polygon_distance(unit, rectangle(5.0, 0.0, 0.0, 2.0, 2.0)) == 3.0
    assert polygon_distance(unit, rectangle(1.5, 0.5, 0.3, 2.0, 2.0)) == 0.0
    diagonal = rectangle(4.0, 4.0, 0.0, 2.0, 2.0)  # corner (1, 1) to corner (3, 3)
    assert polygon_distance(unit, diagonal) == np.sqrt(8.0)
    rotated = rectangle(1.0 + np.sqrt(2.0) + 0.5, 0.0, np.pi / 4, 2.0, 2.0)  # its corner points at the square
    assert abs(polygon_distance(unit, rotated) - 0.5) < 1e-12
