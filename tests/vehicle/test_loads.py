"""Normal loads (eq. 9): static distribution, vertical balance, pitch balance under braking."""

import math

import numpy as np
import pytest

from swerve.vehicle import VehicleParams, free_rolling_state, lft_terms
from swerve.vehicle.dynamics import AX_TOLERANCE


def _static_split(p):
    length = p.lf + p.lr
    return p.mass * p.g * p.lr / (2 * length), p.mass * p.g * p.lf / (2 * length)


def test_loads_at_rest_are_the_static_split(params):
    at_rest = np.zeros(8)
    terms = lft_terms(at_rest, np.zeros(3), params)
    front, rear = _static_split(params)
    assert terms["h"][0] == pytest.approx(front, rel=1e-12)
    assert terms["h"][1] == pytest.approx(rear, rel=1e-12)
    # The logistic in [0, mg/2] is point-symmetric about mg/4, so it keeps the sum, and
    # it is the identity to third order about its centre: |N - N^| <= |d|^3 / (3 c^2).
    quarter = params.mass * params.g / 4
    assert terms["sigma"][0] + terms["sigma"][1] == pytest.approx(2 * quarter, rel=1e-12)
    bound = abs(front - quarter) ** 3 / (3 * quarter**2)
    assert abs(terms["sigma"][0] - front) <= bound
    assert abs(terms["sigma"][1] - rear) <= bound
    assert np.all(terms["xdot"] == 0.0)


def _braking_state(p, speed, slip):
    state = free_rolling_state(speed, p)
    state[3:5] *= 1.0 + slip
    return state


@pytest.mark.parametrize("slip", [-0.03, -0.01, 0.01])
def test_loads_sum_to_the_weight_under_acceleration_and_braking(params, slip):
    terms = lft_terms(_braking_state(params, 25.0, slip), np.array([0.02, 0.0, 0.0]), params)
    weight = params.mass * params.g
    assert 2 * (terms["h"][0] + terms["h"][1]) == pytest.approx(weight, rel=1e-12)
    assert 2 * (terms["sigma"][0] + terms["sigma"][1]) == pytest.approx(weight, rel=1e-12)


def _drag(p, speed):
    return 0.5 * p.air_density * p.drag_area * speed**2


# The load-transfer loop stops when successive a_x differ by less than AX_TOLERANCE, and the loads
# come from the last-but-one a_x: a balance written with the returned a_x (xdot[0] - r u) is off by
# less than m h AX_TOLERANCE (about 8e-8 N m here); twice that allows for rounding (~1e-11 N m).
def _moment_tolerance(p):
    return 2.0 * p.mass * p.cg_height * AX_TOLERANCE


def test_braking_shifts_load_forward_by_the_moment_balance_about_the_rear_contact():
    # The whole car in d'Alembert form, moments about the rear contact patch (a lateral line on the
    # ground), nose-up positive, with rolling resistance zero:
    #   front normal loads 2 N_f up, arm L ahead:               + 2 N_f L
    #   weight m g down at the CG, arm l_r ahead:                 - m g l_r
    #   rear normal loads and all tire forces act on that line:   0
    #   drag F_aero backwards at CG height h:                     + F_aero h
    #   inertial force -m a_x (forwards when braking) at h:       + m a_x h
    # so 2 N_f L = m g l_r - h (m a_x + F_aero). The wheels' spin momentum is left out of the pitch
    # balance, as in the model (eq. 9).
    p = VehicleParams(rolling_coeff=0.0)
    state = _braking_state(p, 25.0, -0.03)
    terms = lft_terms(state, np.zeros(3), p)
    ax = terms["xdot"][0] - state[2] * state[1]
    assert ax < -3.0, "the test needs a real deceleration"
    drag = _drag(p, state[0])
    moment = 2 * terms["h"][0] * p.wheelbase - p.mass * p.g * p.lr + p.cg_height * (p.mass * ax + drag)
    assert abs(moment) < _moment_tolerance(p)
    front_static, _ = _static_split(p)
    assert terms["h"][0] > front_static + 300.0
    # The same balance holds on the forces the tires actually produce (eq. 1a).
    fx_total = 2 * (terms["sigma"][2] + terms["sigma"][3])
    assert p.mass * ax == pytest.approx(fx_total - drag, rel=1e-9)


@pytest.mark.parametrize("lf, lr", [(1.06, 1.59), (1.5, 1.15), (0.9, 1.3)])
def test_load_transfer_per_unit_deceleration_is_m_h_over_2_l(lf, lr):
    # From the balance above, dN_f / da_x = -m h / (2 L) whatever the static split: measured between
    # two decelerations at the same speed (same drag). N_f is linear in a_x, so the finite difference is
    # exact but for the loop's tolerance: relative error < 2 AX_TOLERANCE / |a_1 - a_2|, doubled for rounding.
    p = VehicleParams(rolling_coeff=0.0, lf=lf, lr=lr)
    points = []
    for slip in (-0.03, -0.01):
        state = _braking_state(p, 25.0, slip)
        terms = lft_terms(state, np.zeros(3), p)
        points.append((terms["xdot"][0] - state[2] * state[1], terms["h"][0]))
    (a_1, n_1), (a_2, n_2) = points
    assert a_1 - a_2 < -2.0, "the test needs two clearly different decelerations"
    slope = (n_1 - n_2) / (a_1 - a_2)
    expected = -p.mass * p.cg_height / (2 * p.wheelbase)
    assert slope == pytest.approx(expected, rel=4 * AX_TOLERANCE / abs(a_1 - a_2))


@pytest.mark.parametrize("steer", [0.0, 0.1, -0.2])
def test_rolling_resistance_at_the_hub_enters_the_balance_about_the_rear_contact(params, steer):
    # As above, now with rolling resistance f_r s N per tire (s = tanh(v / v_s)) along each wheel at
    # hub height r_e (departure 7), the front one turned by delta: backwards forces at height r_e add
    #   + 2 r_e f_r s (N_f cos delta + N_r),
    # so 2 N_f L - m g l_r + h (m a_x + F_aero) + 2 r_e f_r s (N_f cos delta + N_r) = 0. Cornering
    # (lateral speed, yaw rate) enters only through a_x = v' - r u; lateral forces give no pitch moment.
    state = _braking_state(params, 25.0, -0.03)
    state[1], state[2] = 0.3, 0.1
    terms = lft_terms(state, np.array([steer, 0.0, 0.0]), params)
    front, rear = terms["h"][0], terms["h"][1]
    ax = terms["xdot"][0] - state[2] * state[1]
    rolling = params.rolling_coeff * math.tanh(state[0] / params.rolling_speed_scale)
    moment = (
        2 * front * params.wheelbase
        - params.mass * params.g * params.lr
        + params.cg_height * (params.mass * ax + _drag(params, state[0]))
        + 2 * params.wheel_radius * rolling * (front * math.cos(steer) + rear)
    )
    assert abs(moment) < _moment_tolerance(params)
    # Small (0.2 % of the static front load in force), but the balance could tell if it were missing.
    rolling_moment = 2 * params.wheel_radius * rolling * (front * math.cos(steer) + rear)
    assert rolling_moment > 1e6 * _moment_tolerance(params)


def test_the_load_saturation_is_the_identity_inside_its_range(params):
    # Inside [0, B] (B = m g / 2) the tire must feel the load the balances give: at rest and under a
    # full-grip stop (a_x = -mu g, the rear tire at N_r = m (g l_f + mu g h) / (2 L) - not near a
    # bound for this car), to a millinewton.
    from swerve.vehicle.loads import saturated_load

    bound = params.load_bound
    front, rear = _static_split(params)
    hard_stop_rear = params.mass * params.g * (params.lf - params.mu * params.cg_height) / (2 * params.wheelbase)
    assert 0.1 * bound < hard_stop_rear < bound
    for load in (front, rear, hard_stop_rear, bound - hard_stop_rear):
        assert saturated_load(load, bound) == pytest.approx(load, abs=1e-3)
    # Outside it saturates: a lifted tire carries almost nothing, none carries more than B.
    assert 0.0 < saturated_load(0.0, bound) < 0.01 * bound
    assert saturated_load(-0.3 * bound, bound) < 1e-6 * bound
    assert bound - 0.01 * bound < saturated_load(bound, bound) < bound
    assert saturated_load(2.0 * bound, bound) == pytest.approx(bound, rel=1e-12)


def test_load_transfer_converges_at_mu_2_with_a_spinning_front_and_a_locked_rear():
    # The plain fixed point contracts by about 2 mu h / L = 0.83 here and needed more than 60 passes;
    # whatever the iteration, the result must satisfy the balance about the rear contact (above).
    p = VehicleParams(mu=2.0, rolling_coeff=0.0)
    state = free_rolling_state(25.0, p)
    state[3] *= 1.5  # front wheel spinning
    state[4] = 0.0  # rear wheel locked
    terms = lft_terms(state, np.array([0.02, 2000.0, -2000.0]), p)
    ax = terms["xdot"][0] - state[2] * state[1]
    moment = 2 * terms["h"][0] * p.wheelbase - p.mass * p.g * p.lr + p.cg_height * (p.mass * ax + _drag(p, state[0]))
    assert abs(moment) < _moment_tolerance(p)
    # Both tires at their grip, in opposite directions: front pulls, rear drags.
    assert terms["sigma"][2] > 0.9 * p.mu * terms["sigma"][0]
    assert terms["sigma"][3] < -0.9 * p.mu * terms["sigma"][1]
