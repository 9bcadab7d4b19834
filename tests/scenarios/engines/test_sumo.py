"""The SUMO backend: the same scenarios, SUMO traffic reacting to our ego, collisions, agreement."""

import numpy as np
import pytest

from swerve.scenarios import load_scenario
from swerve.scenarios.drive.planning import cruising_ego
from swerve.scenarios.engines.sumo import SumoEngine
from swerve.scenarios.episode.metrics import EpisodeMonitor
from swerve.scenarios.episode.runner import TIMING_FIELDS, run_episode
from swerve.scenarios.world.geometry import front_x
from swerve.vehicle import VehicleParams

pytestmark = pytest.mark.sumo  # every test here runs SUMO


def _run(name, overrides=(), seed=None, backend="sumo"):
    return run_episode(load_scenario(name, list(overrides)), backend, seed=seed, video=False)


@pytest.mark.parametrize("seed", [0, 1])
def test_lpv_avoids_the_obstacle_in_sumo_traffic(seed):
    summary = _run("highway-obstacle", seed=seed).summary
    assert summary["backend"] == "sumo" and summary["triggered"]
    assert not summary["collided"] and not summary["diverged"]
    assert summary["max_lateral_error_m"] < 0.10


def test_without_avoidance_the_car_hits_the_obstacle_in_sumo():
    summary = _run("highway-obstacle", ["controller.kind=none"]).summary
    assert summary["collided"] and summary["collided_with"] == "obstacle"


def test_same_seed_same_summary_in_sumo():
    first, second = _run("highway-obstacle", seed=5).summary, _run("highway-obstacle", seed=5).summary
    [d.pop(k) for d in (first, second) for k in TIMING_FIELDS]
    assert first == second


def test_ego_trajectory_is_the_same_on_both_engines():
    on_sumo = _run("paper-maneuver").record
    on_highway = _run("paper-maneuver", backend="highway-env").record
    np.testing.assert_allclose(on_sumo["states"], on_highway["states"], rtol=0, atol=1e-9)


def _bare_backend(spec_overrides):
    spec = load_scenario("paper-maneuver", ["traffic.vehicles=0", *spec_overrides])
    ego, planner = cruising_ego(spec, VehicleParams())
    assert ego.state[5] == 200.0  # the tests below place cars relative to this start
    backend = SumoEngine()
    backend.reset(spec, 0, ego)
    return spec, planner, ego, backend


def test_a_sumo_follower_brakes_when_the_ego_brakes():
    spec, planner, ego, backend = _bare_backend([])
    traci = backend.traci
    try:
        traci.vehicle.add("follower", "along", typeID="car", depart="now", departLane="0", departSpeed="19.44")
        traci.vehicle.moveTo("follower", "road_0", 200.0 - 30.0)
        traci.vehicle.setMaxSpeed("follower", 19.44)
        for _ in range(15):
            backend.step()
        cruising = traci.vehicle.getSpeed("follower")
        ego.set_plan(planner.brake(ego.time_s, ego.plan.state_at(ego.time_s)[5], 0, ego.state[0]))
        for _ in range(45):
            backend.step()
        assert ego.state[0] < 3.0
        # It cruised with the ego, then shed most of its speed behind it, without touching it.
        assert cruising > 19.0 and traci.vehicle.getSpeed("follower") < cruising - 8.0
        assert traci.vehicle.getPosition("follower")[0] < ego.state[5]
        assert not backend.reports_ego_collision()
        assert EpisodeMonitor(ego.params).observe(ego, backend.traffic(), []) is None
    finally:
        backend.close()


def test_a_collision_with_a_sumo_car_is_reported():
    spec, planner, ego, backend = _bare_backend([])
    traci = backend.traci
    try:
        traci.vehicle.add("parked", "along", typeID="car", depart="now", departLane="0", departSpeed="0")
        traci.vehicle.setSpeedMode("parked", 0)
        traci.vehicle.moveTo("parked", "road_0", 200.0 + 30.0)
        traci.vehicle.setSpeed("parked", 0.0)
        monitor = EpisodeMonitor(ego.params)
        for _ in range(45):
            backend.step()
            hit = monitor.observe(ego, backend.traffic(within_m=30.0), [])
            if hit:
                break
        assert hit == "vehicle"
        # The parked car's front is at 230 m, its rear at 225 m: the first step on which the
        # bodies overlap is the one on which the ego's front bumper passes 225 m (one step: 1.3 m).
        front = front_x(ego.state, ego.params)
        assert 225.0 <= front <= 225.0 + ego.state[0] / spec.rates.traffic_hz + 1e-9
    finally:
        backend.close()


def test_an_engine_failure_is_recorded_not_lost(tmp_path, monkeypatch):
    from swerve.scenarios.engines import sumo

    calls = {"n": 0}
    original = sumo.SumoEngine.step

    def failing_step(self):
        calls["n"] += 1
        if calls["n"] == 20:
            raise sumo.SumoError("SUMO step failed: simulated fault")
        original(self)

    monkeypatch.setattr(sumo.SumoEngine, "step", failing_step)
    result = run_episode(load_scenario("highway-obstacle"), "sumo", out_dir=tmp_path, video=False)
    assert result.summary["backend_error"] == "SUMO step failed: simulated fault"
    assert (tmp_path / "summary.json").exists() and (tmp_path / "episode.npz").exists()
    assert result.record["t"][-1] > 1.0


def _started_engine(name="highway-obstacle"):
    spec = load_scenario(name)
    engine = SumoEngine()
    engine.reset(spec, 0, cruising_ego(spec, VehicleParams(mu=spec.road.mu))[0])
    return engine


def test_a_second_live_simulation_in_one_process_is_refused_in_one_line():
    """libsumo runs one simulation a process: a second would silently replace the first, which would go on
    stepping the second's world (or fail on its vehicles, as "Vehicle 'actor0' is not known")."""
    import gc

    from swerve.scenarios.engines.sumo import SumoBusy

    first = _started_engine()
    try:
        first.step()
        seen, clock = first.traffic(), first.traci.simulation.getTime()
        with pytest.raises(SumoBusy) as refused:
            _started_engine("iso3888-1")
        message = str(refused.value)
        assert len(message.splitlines()) == 1 and "one simulation per process" in message
        first.step()  # the first is untouched: its own traffic, its clock going on (a new start restarts it at 0)
        assert first.traci.simulation.getTime() > clock > 0.0
        assert {body.length for body in first.traffic()} == {body.length for body in seen}
    finally:
        first.close()
    second = _started_engine("iso3888-1")  # once the first is closed
    del second  # dropped without close: not live any more, its simulation is replaced
    gc.collect()
    _started_engine().close()


def test_the_command_line_shows_the_refusal_in_one_line(tmp_path, capsys):
    from swerve.cli import main

    first = _started_engine()
    try:
        status = main(["run", "highway-obstacle", "--backend", "sumo", "--no-video", "--out", str(tmp_path / "run")])
    finally:
        first.close()
    err = capsys.readouterr().err.strip()
    assert status == 1 and len(err.splitlines()) == 1, err
    assert err.startswith("swerve: error: engine: SUMO runs one simulation per process"), err
    assert not (tmp_path / "run").exists()  # written whole or not at all
