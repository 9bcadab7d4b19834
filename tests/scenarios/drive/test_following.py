"""The ego in traffic follows the car ahead (IDM-like ACC): its steady gap, dense traffic, the negative control."""

import math

import numpy as np
import pytest

from swerve.control.actuators import ActuatorLimits, axle_torques
from swerve.scenarios import load_scenario
from swerve.scenarios.drive.following import STANDSTILL_GAP_M, axle_limited_decel, following_accel, leader, max_decel
from swerve.scenarios.episode.runner import run_episode
from swerve.scenarios.world.geometry import Body
from swerve.vehicle import VehicleParams, free_rolling_state
from swerve.vehicle.dynamics import derivatives
from swerve.vehicle.integrate import simulate
from swerve.vehicle.loads import unsaturated_loads


@pytest.mark.each_engine("engine_name")
def test_behind_a_steady_lead_the_ego_settles_at_the_idm_equilibrium_gap(engine_name):
    # IDM at v = v_lead, dv = 0: 0 = 1 - (v / v0)^4 - (s* / s)^2 with s* = s0 + v T, so s = s* / sqrt(1 - (v / v0)^4)
    spec = load_scenario("slow-lead", ["ego.follow=true", "duration_s=40", "road.length_m=3000", "traffic.vehicles=0"])
    summary = run_episode(spec, engine_name, video=False).summary
    lead, desired, gap_s = 60 / 3.6, spec.ego.speed_kmh / 3.6, spec.ego.time_gap_s
    equilibrium = (STANDSTILL_GAP_M + lead * gap_s) / math.sqrt(1 - (lead / desired) ** 4)
    assert summary["passed"] and not summary["triggered"]
    # the gap closes from 60 m without undershooting, so the closest approach is the final gap
    assert summary["min_clearance_obstacle_m"] == pytest.approx(equilibrium, rel=0.01)
    assert summary["final_speed_kmh"] == pytest.approx(60.0, abs=0.2)


@pytest.mark.parametrize(
    "engine_name, seeds", [("highway-env", range(3)), pytest.param("sumo", range(5), marks=pytest.mark.sumo)]
)
@pytest.mark.slow
def test_the_following_ego_never_rear_ends_in_60_s_of_dense_traffic(engine_name, seeds):
    for seed in seeds:
        summary = run_episode(load_scenario("dense-following"), engine_name, seed=seed, video=False).summary
        assert summary["passed"], (seed, summary["verdict"])
        assert summary["duration_s"] == pytest.approx(60.0)
        assert summary["final_speed_kmh"] < 100.0  # held back by the traffic: it did follow


@pytest.mark.each_engine("engine_name")
def test_an_ego_that_holds_its_speed_rear_ends_the_traffic(engine_name):
    summary = run_episode(load_scenario("dense-following", ["ego.follow=false"]), engine_name, video=False).summary
    assert summary["collided"] and summary["collided_with"] == "vehicle"


def test_a_standing_car_is_an_obstacle_not_a_leader():
    params = VehicleParams()
    ego = free_rolling_state(20.0, params, y_m=6.0)
    standing = Body(40.0, 6.0, 0.0, 5.0, 2.0)
    moving = Body(60.0, 6.0, 15.0, 4.5, 1.8)
    beside = Body(30.0, 10.0, 15.0, 4.5, 1.8)
    found = leader(ego, params, 4.0, [standing, moving, beside])
    assert found is not None and found[0] is moving


def test_the_speed_law_brakes_harder_the_closer_and_faster_the_approach():
    lead = Body(0.0, 0.0, 10.0, 4.5, 1.8)
    far, near = following_accel(20.0, 25.0, 1.5, (lead, 60.0)), following_accel(20.0, 25.0, 1.5, (lead, 20.0))
    assert near < far < 0.0
    assert following_accel(20.0, 25.0, 1.5, None) > 0.0  # a free road: towards the desired speed
    assert following_accel(25.0, 25.0, 1.5, None) == 0.0
    assert np.isfinite(following_accel(20.0, 25.0, 1.5, (lead, 0.0)))  # clipped, even touching


@pytest.mark.parametrize("mu", [1.0, 0.7, 0.6])
def test_the_law_brakes_no_harder_than_lets_each_axle_keep_a_fifth_of_its_grip(mu):
    # At the limit deceleration the brake balance's share of the axle torques, turned into tire forces (m a of
    # them in all), makes the rear axle's force equal mu times its load from the model's own load transfer (the
    # 2 tires of vehicle.loads, without drag and rolling resistance); the front's is below its grip.
    params = VehicleParams().replace(mu=mu)
    for use in (1.0, 0.8):
        a = axle_limited_decel(params, use)
        front_nm, rear_nm = axle_torques(-params.mass * a * params.wheel_radius, params, ActuatorLimits())
        front_n, rear_n = -front_nm / params.wheel_radius, -rear_nm / params.wheel_radius
        load_f, load_r = unsaturated_loads(
            -a, 0.0, 0.0, 0.0, params.mass, params.g, params.lf, params.lr, params.cg_height, params.wheel_radius, 0.0
        )
        assert rear_n == pytest.approx(use * mu * 2 * load_r, rel=1e-9)
        assert front_n < use * mu * 2 * load_f
    # the law's cap is the 0.8 one, and on a dry road below the 0.8 mu g of a car whose axles shared the brake
    # in proportion to their loads at every deceleration
    cap = max_decel(params)
    assert cap == pytest.approx(min(8.0, axle_limited_decel(params, 0.8)))
    assert cap < 0.8 * mu * params.g
    # on the model itself (the saturations, drag, rolling resistance, the wheels' inertia), the following plan's
    # feed-forward at the cap (its net torque m a r_e: `Planner.cruise`) held for 0.4 s straight: each axle's
    # force stays within 0.8 of mu times its load, and the car decelerates at least at the cap
    for speed in (15.0, 36.0):
        torques = axle_torques(-params.mass * cap * params.wheel_radius, params, ActuatorLimits())
        inputs = np.tile([0.0, *torques], (400, 1))
        state = simulate(free_rolling_state(speed, params), inputs, 1e-3, params).states[-1]
        xdot, _, sigma = derivatives(state, inputs[-1], params, return_saturations=True)
        assert abs(sigma[3]) <= 0.8 * mu * sigma[1] and abs(sigma[2]) <= 0.8 * mu * sigma[0]
        assert -xdot[0] >= cap
