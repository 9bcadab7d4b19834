"""SUMO's traffic read from the ego's context subscription is the traffic read vehicle by vehicle, at every step."""

import math

import pytest

from swerve.scenarios import load_scenario
from swerve.scenarios.drive.planning import cruising_ego
from swerve.scenarios.engines import sumo
from swerve.scenarios.engines.sumo import SumoEngine
from swerve.scenarios.episode.metrics import TRAFFIC_REACH_M
from swerve.scenarios.episode.runner import run_episode
from swerve.vehicle import VehicleParams
from swerve.vehicle.state import X, Y

pytestmark = pytest.mark.sumo  # every test here runs SUMO


def test_every_call_of_an_episode_sees_what_the_getters_see(monkeypatch):
    """A whole avoidance episode in dense traffic (trigger, lane change, the stopped car), every traffic() compared."""
    calls = {"subscription": 0, "getters": 0, "bodies": 0}
    original = SumoEngine.traffic

    def compared(self, within_m=math.inf):
        bodies = original(self, within_m)
        assert bodies == self._traffic_by_getters(self.ego.state[X], within_m)  # same bodies, same order
        calls["subscription" if self._near_traffic(self.ego.state[X], within_m) is not None else "getters"] += 1
        calls["bodies"] += len(bodies)
        return bodies

    monkeypatch.setattr(SumoEngine, "traffic", compared)
    spec = load_scenario("highway-obstacle", ["traffic.vehicles=60"])
    summary = run_episode(spec, "sumo", seed=0, video=False).summary
    assert summary["triggered"] and not summary["collided"]
    # The monitor's calls use the subscription, the trigger's (all the traffic) the getters.
    assert calls["subscription"] >= 150 and calls["getters"] >= 1 and calls["bodies"] > 150


def test_a_reach_the_subscription_cannot_cover_falls_back_to_the_getters():
    spec = load_scenario("highway-obstacle", ["traffic.vehicles=60"])
    ego, _ = cruising_ego(spec, VehicleParams())
    engine = SumoEngine()
    engine.reset(spec, 0, ego)
    try:
        for _ in range(5):
            engine.step()
        ego_x = ego.state[X]
        assert engine._near_traffic(ego_x, TRAFFIC_REACH_M) is not None
        assert engine._near_traffic(ego_x, math.inf) is None and engine._near_traffic(ego_x, sumo.NEAR_RANGE_M) is None
        assert engine.traffic() == engine._traffic_by_getters(ego_x, math.inf) and len(engine.traffic()) > 30
        ego.state[Y] -= 25.0  # far off the road: SUMO's ego may be too far from cars its reach must hold
        engine._place_ego()
        engine.traci.simulationStep()
        for reach in (TRAFFIC_REACH_M, 10.0, 100.0):
            assert engine.traffic(within_m=reach) == engine._traffic_by_getters(ego.state[X], reach)
    finally:
        engine.close()


@pytest.mark.parametrize("within_m", [5.0, TRAFFIC_REACH_M])
def test_the_subscription_holds_the_traffic_near_the_ego_in_a_dense_road(within_m):
    spec = load_scenario("highway-obstacle-dense")
    ego, _ = cruising_ego(spec, VehicleParams())
    engine = SumoEngine()
    engine.reset(spec, 1, ego)
    try:
        seen = 0
        for _ in range(45):
            engine.step()
            near = engine._near_traffic(ego.state[X], within_m)
            assert near is not None and near == engine._traffic_by_getters(ego.state[X], within_m)
            seen += len(near)
        assert seen > 0
    finally:
        engine.close()
