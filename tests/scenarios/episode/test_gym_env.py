"""The gymnasium env an agent drives (`swerve.scenarios.episode.gym_env`): its
actions move the car, its reward sees the danger.

The expectations come from the scenario and the car, not from the env's code:
the library's highway-obstacle (3 lanes of 4 m, the ego in lane 1 at 70 km/h,
a stopped car appearing at 2 s with its rear 60 m ahead of the ego's front),
the actuator limits and the vehicle's mass and wheel radius.
"""

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

from swerve.control.actuators import ActuatorLimits
from swerve.scenarios import ENV_ID, load_scenario
from swerve.vehicle import VehicleParams

ALONE = ["traffic.vehicles=0", "obstacle.kind=none"]  # the ego alone on the road: its physics, nothing else
KEEP, LEFT, RIGHT, BRAKE = range(4)


def play(env, policy, seed=0):
    """One episode: (return, last reward, terminated, last info); policy(observation, info) -> action."""
    observation, info = env.reset(seed=seed)
    total = 0.0
    while True:
        observation, reward, terminated, truncated, info = env.step(policy(observation, info))
        total += reward
        if terminated or truncated:
            return total, reward, terminated, info


def after(time_s, action):
    """A meta policy: keep the lane until `time_s`, then `action` on every step."""
    return lambda observation, info: action if info["time_s"] >= time_s - 1e-9 else KEEP


@pytest.fixture()
def meta():
    env = gym.make(ENV_ID)
    yield env
    env.close()


def test_avoid_left_ends_in_the_lane_to_the_left(meta):
    total, _, terminated, info = play(meta, after(2.2, LEFT))  # the stopped car appeared at 2 s
    summary = info["summary"]
    assert not terminated and not info["crashed"]
    assert summary["final_lane"] == 2 and summary["side"] == "left"
    assert summary["min_clearance_obstacle_m"] >= load_scenario("highway-obstacle").avoidance.clearance_m
    kept_lane, _, _, _ = play(meta, after(99.0, KEEP))
    assert total > kept_lane


def test_avoid_is_refused_without_a_lane_and_ignored_off_cruise():
    env = gym.make(ENV_ID, overrides=["ego.lane=2", "traffic.free_lane=right", "avoidance.side=right"])
    env.reset(seed=0)
    info = env.step(LEFT)[-1]
    assert info["action_result"] == "refused: no lane on that side" and info["plan"] == "cruise"
    info = env.step(RIGHT)[-1]
    assert info["action_result"] == "taken" and info["plan"] == "avoid" and info["side"] == "right"
    assert info["period_s"] is not None
    assert env.step(RIGHT)[-1]["action_result"].startswith("ignored")
    info = env.step(BRAKE)[-1]  # during the lane change: its abort, braking in the lane the car is in
    assert info["plan"] == "brake" and info["aborted_at_s"] is not None
    env.close()


def test_steering_left_and_right_give_mirrored_displacements():
    env = gym.make(ENV_ID, action_type="continuous", overrides=ALONE)
    limits, traffic_hz = ActuatorLimits(), load_scenario("highway-obstacle").rates.traffic_hz
    moved = {}
    for rate in (0.1, -0.1):
        env.reset(seed=0)
        start = env.unwrapped.episode.ego.state.copy()
        for _ in range(8):
            observation = env.step(np.array([rate, 0.0], dtype=np.float32))[0]
        # the steering ramps at the commanded fraction of the rate limit: 8 steps of 1/15 s
        steer = np.float32(rate) * limits.steer_rate_max_radps * 8 / traffic_hz
        assert env.unwrapped.episode.ego.actuator[0] == pytest.approx(steer, rel=1e-6)
        assert observation[-2] == pytest.approx(steer / limits.steer_max_rad, rel=1e-5)
        for _ in range(8):
            env.step(np.zeros(2, dtype=np.float32))
        moved[rate] = env.unwrapped.episode.ego.state - start
    assert moved[0.1][6] > 0.5  # y to the left
    np.testing.assert_allclose(moved[-0.1][[6, 7]], -moved[0.1][[6, 7]], rtol=1e-9)  # y and heading mirrored
    env.close()


def test_braking_decelerates_as_the_commanded_torque_says():
    env = gym.make(ENV_ID, action_type="continuous", overrides=ALONE)
    env.reset(seed=0)
    ego = env.unwrapped.episode.ego
    speed = ego.state[0]
    for _ in range(15):  # 1 s at half the largest brake
        env.step(np.array([0.0, -0.5], dtype=np.float32))
    limits, params = ActuatorLimits(), VehicleParams()
    front = params.lr / params.wheelbase
    largest = min(-limits.tau_front_nm[0] / front, -limits.tau_rear_nm[0] / (1 - front))  # 5000 N m over both axles
    decel = 0.5 * largest / (params.mass * params.wheel_radius)  # 5.76 m/s^2
    assert speed - ego.state[0] == pytest.approx(decel * 1.0, rel=0.05)  # wheel inertia and drag: a few per cent
    assert not ego.limit_hit  # the split by the static loads stays within both axles' limits
    env.close()


def test_coasting_into_the_stopped_car_is_a_penalised_collision():
    env = gym.make(ENV_ID, action_type="continuous")
    _, last, terminated, info = play(env, lambda observation, info: np.zeros(2, dtype=np.float32))
    assert terminated and last == -1.0
    assert info["crashed"] and info["collided_with"] == "obstacle" and info["summary"]["collided"]
    # 60 m from 2 s on at 19.4 m/s: 5.1 s at that speed, a little later as drag and rolling slow it
    assert 5.0 < info["time_s"] < 5.5
    env.close()


def test_braking_for_the_stopped_car_beats_driving_on(meta):
    def brake_when_close(observation, info):
        lane_width, road_width = 4.0, 12.0
        for presence, x, y, vx, _ in observation[:25].reshape(5, 5):
            gap, closing = x * 200.0 - 5.0, -vx * 80.0  # centre to centre less about a car length
            if presence and abs(y * road_width) < lane_width / 2 and gap > 0 and closing > 0 and gap / closing < 2.5:
                return BRAKE
        return KEEP

    braked, _, braked_crashed, _ = play(meta, brake_when_close)
    drove_on, last, drove_on_crashed, _ = play(meta, after(99.0, KEEP))  # the following law ignores a stopped car
    assert drove_on_crashed and last == -1.0 and not braked_crashed
    assert braked > drove_on


@pytest.mark.slow
def test_seeds_change_the_traffic_and_the_same_seed_repeats(meta):
    starts = [meta.reset(seed=seed)[0] for seed in (0, 1, 2, 0)]
    np.testing.assert_array_equal(starts[0], starts[3])
    assert not any(np.array_equal(starts[i], starts[j]) for i, j in ((0, 1), (0, 2), (1, 2)))
    returns = [play(meta, after(2.2, LEFT), seed)[0] for seed in (0, 1, 0)]
    assert returns[0] == returns[2] and returns[0] != returns[1]
    meta.reset(seed=5)
    drawn = [meta.reset()[0] for _ in range(2)]  # seed None: drawn from the env's generator
    meta.reset(seed=5)
    np.testing.assert_array_equal(meta.reset()[0], drawn[0])
    assert not np.array_equal(drawn[0], drawn[1])


@pytest.mark.parametrize("action_type", ["meta", "continuous"])
def test_env_passes_the_gymnasium_checker(action_type):
    env = gym.make(ENV_ID, action_type=action_type, render_mode="rgb_array")
    check_env(env.unwrapped)
    env.reset(seed=0)
    frame = env.render()
    assert frame.dtype == np.uint8 and frame.ndim == 3 and frame.std() > 10
    env.close()


@pytest.mark.sumo
def test_sumo_smoke():
    env = gym.make(ENV_ID, engine="sumo")
    for seed in (0, 1):  # the second reset closes the first simulation: libsumo runs one at a time
        observation, _ = env.reset(seed=seed)
        for _ in range(5):
            observation, reward, terminated, truncated, info = env.step(KEEP)
        assert env.observation_space.contains(observation) and observation[0] == 1.0  # traffic is seen
        assert not (terminated or truncated or info["crashed"]) and reward > 0
    env.close()
