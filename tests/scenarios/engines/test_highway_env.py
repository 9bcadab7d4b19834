"""The highway-env backend: a real gymnasium env with our nonlinear ego, frames not blank."""

import copy

import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

from swerve.scenarios import load_scenario
from swerve.scenarios.engines.highway_env import RoadFrame, SwerveHighwayEnv
from swerve.scenarios.world.actors.static import StoppedCar
from swerve.scenarios.world.geometry import Body
from swerve.vehicle import VehicleParams


@pytest.fixture()
def env():
    environment = SwerveHighwayEnv(render_mode="rgb_array")  # the engine's env; the registered ENV_ID is test_gym.py's
    yield environment
    environment.close()


def test_env_passes_the_gymnasium_checker(env):
    check_env(env.unwrapped)


def test_same_seed_same_start(env):
    first, _ = env.reset(seed=7)
    second, _ = env.reset(seed=7)
    np.testing.assert_array_equal(first, second)
    third, _ = env.reset(seed=8)
    assert not np.array_equal(first, third)


def test_ego_cruises_in_its_lane_at_its_speed():
    env = SwerveHighwayEnv(config={"scenario": "highway-obstacle", "overrides": ["ego.lane=0"]})
    env.reset(seed=0)
    ego = env.ego_model
    x0, speed = ego.state[5], ego.state[0]
    for _ in range(30):  # 2 s at 15 Hz
        env.step(np.zeros(2))
    assert ego.state[5] - x0 == pytest.approx(2.0 * speed, rel=1e-6)
    assert ego.state[6] == pytest.approx(2.0, abs=1e-9)  # centre of the rightmost of three 4 m lanes
    assert env.vehicle.lane_index[2] == 2  # highway-env counts its lanes from the left


def test_road_frame_maps_lane_zero_to_the_rightmost_engine_lane():
    spec = load_scenario("highway-obstacle", ["road.lanes=4"])
    frame = RoadFrame(spec, VehicleParams())
    assert frame.engine_lane(0) == 3
    # Lane 0's centre (y = 2 m from the right edge) is engine lane 3 at y_hw = 12 m.
    np.testing.assert_allclose(frame.to_engine(10.0, 2.0), [10.0, 12.0])
    assert frame.from_engine(frame.to_engine(3.0, 5.5)) == pytest.approx((3.0, 5.5))


def test_velocity_carries_the_side_slip(env):
    env.reset(seed=0)
    vehicle = env.unwrapped.vehicle
    vehicle.model.state[1] = 0.5  # lateral speed in the body frame
    vehicle.sync()
    slip = np.arctan2(-vehicle.velocity[1], vehicle.velocity[0])  # back to y-left
    assert slip == pytest.approx(np.arctan2(0.5, vehicle.model.state[0]), rel=1e-9)


def test_deep_copy_keeps_the_ego_consistent(env):
    env.reset(seed=0)
    twin = copy.deepcopy(env.unwrapped)
    for _ in range(5):
        env.step(np.zeros(2))
        twin.step(np.zeros(2))
    np.testing.assert_allclose(env.unwrapped.ego_model.state, twin.ego_model.state, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(env.unwrapped.vehicle.position, twin.vehicle.position, rtol=1e-12)
    assert twin.vehicle.model is twin.ego_model  # the copy drives its own model, not the original's


def test_rendered_frame_is_not_blank(env):
    env.reset(seed=0)
    frame = env.render()
    assert frame.shape == (300, 900, 3)
    assert frame.std() > 10 and len(np.unique(frame.reshape(-1, 3), axis=0)) > 5


def test_stopped_car_is_seen_by_idm_traffic():
    environment = SwerveHighwayEnv(config={"scenario": "paper-maneuver", "overrides": ["traffic.vehicles=0"]})
    environment.reset(seed=0)
    from highway_env.vehicle.behavior import IDMVehicle

    follower = IDMVehicle(
        environment.road,
        environment.frame.to_engine(400.0, 4.5),
        speed=20.0,
        target_speed=20.0,
        enable_lane_change=False,
    )
    environment.road.vehicles.append(follower)
    environment.add_actor("actor0", StoppedCar, Body(460.0, 4.5, 0.0, 5.0, 2.0))
    for _ in range(120):
        environment.step(np.zeros(2))
    assert not follower.crashed
    assert follower.speed < 1.0  # it stopped behind the obstacle
