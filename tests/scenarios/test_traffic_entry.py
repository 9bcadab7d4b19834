"""Traffic enters the road as it may drive: no collision before the obstacle appears, no car above its desired speed.

The default scenario is run on both engines up to the moment its obstacle
appears (the episode's duration is set to that time, so the obstacle never
appears and the avoidance never triggers): whatever happens until then is the
traffic's doing. Right after the engine's reset every traffic car must be
where the layout of `swerve.scenarios.world.traffic` put it, at no more than the
layout's desired speed for it (docs/engine-notes.md E15).
"""

import re

import pytest

from swerve.scenarios import load_scenario
from swerve.scenarios.engines import ENGINES
from swerve.scenarios.episode.runner import run_episode
from swerve.scenarios.world.traffic import layout
from swerve.vehicle.state import X

SCENARIO = "highway-obstacle"
SEEDS = range(20)


def _until_the_obstacle(name=SCENARIO):
    """The scenario with its episode cut at the first actor's appearance."""
    appear_s = min(actor.appear_s for actor in load_scenario(name).actors if actor.kind != "none")
    return load_scenario(name, [f"duration_s={appear_s}"])


@pytest.fixture
def entries(monkeypatch):
    """{backend: [(spawns, traffic bodies right after reset)]}, recorded around each engine's reset."""
    recorded = {}
    for backend in ("highway-env", "sumo"):
        engine = ENGINES.get(backend)
        original = engine.reset

        def reset(self, spec, seed, ego, _original=original, _backend=backend):
            _original(self, spec, seed, ego)
            recorded.setdefault(_backend, []).append((layout(spec, seed, float(ego.state[X])), self.traffic()))

        monkeypatch.setattr(engine, "reset", reset)
    return recorded


def _check_entry(spec, spawns, bodies):
    """Every spawn is on the road at its place and lane, no faster than its desired speed."""
    assert len(bodies) == len(spawns)
    width = spec.road.lane_width_m
    for spawn in spawns:
        matches = [b for b in bodies if int(b.y // width) == spawn.lane and abs(b.x - spawn.x) < 0.01]
        assert len(matches) == 1, f"no car where the layout put one: x = {spawn.x:.2f} m, lane {spawn.lane}"
        speed = matches[0].speed
        assert 0.0 <= speed <= spawn.speed + 1e-6, f"car at x = {spawn.x:.1f} m enters at {speed:.2f} > {spawn.speed:.2f} m/s"
        assert speed <= spec.traffic.speed_max_kmh / 3.6 + 1e-6


@pytest.mark.parametrize(
    "backend", [pytest.param("highway-env", marks=pytest.mark.slow), pytest.param("sumo", marks=pytest.mark.sumo)]
)
def test_no_collision_before_the_obstacle_appears(backend, entries):
    spec = _until_the_obstacle()
    assert spec.duration_s > 0.5  # a stretch of traffic worth checking
    failures = []
    for seed in SEEDS:
        result = run_episode(spec, backend, seed=seed, out_dir=None, video=False)
        summary = result.summary
        assert summary["backend_error"] is None, f"seed {seed}: {summary['backend_error']}"
        assert not any(event["event"] in ("actor", "trigger") for event in result.events)  # cut before the obstacle
        if summary["collided"]:
            failures.append((seed, summary["collided_with"], result.record["t"][-1]))
        else:
            assert result.record["t"][-1] >= spec.duration_s - 2.0 / spec.rates.traffic_hz
    assert not failures, f"collisions before the obstacle (seed, with, t [s]): {failures}"
    assert len(entries[backend]) == len(SEEDS)
    for spawns, bodies in entries[backend]:
        _check_entry(spec, spawns, bodies)


@pytest.mark.sumo
def test_sumo_without_the_desired_speed_at_insertion_is_refused(monkeypatch, tmp_path):
    """Negative control: SUMO's "max" without the car's speed factor enters far above the desired speed (E15)."""
    from swerve.scenarios.engines import sumo

    original = sumo._routes_file

    def without_speed_factor(spec, seed, ego_x):
        path, desired = original(spec, seed, ego_x)
        stripped = tmp_path / "routes.rou.xml"
        stripped.write_text(re.sub(r' speedFactor="[^"]*"', "", path.read_text()))
        return stripped, desired

    monkeypatch.setattr(sumo, "_routes_file", without_speed_factor)
    with pytest.raises(sumo.SumoError, match="above their desired speed"):
        run_episode(_until_the_obstacle(), "sumo", seed=6, out_dir=None, video=False)
