"""Normal loads (eq. 9): static distribution, vertical balance, pitch balance under braking."""

import math

import numpy as np
import pytest

from swerve.vehicle import VehicleParams, free_rolling_state, lft_terms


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


def test_braking_shifts_load_forward_by_the_pitch_balance():
    # Without rolling resistance the pitch balance about the centre of gravity reads
    # 2 (N_r l_r - N_f l_f) = h (m a_x + F_aero): derive the front load from it.
    p = VehicleParams(rolling_coeff=0.0)
    state = _braking_state(p, 25.0, -0.03)
    terms = lft_terms(state, np.zeros(3), p)
    ax = terms["xdot"][0] - state[2] * state[1]
    assert ax < -3.0, "the test needs a real deceleration"
    drag = 0.5 * p.air_density * p.drag_area * state[0] ** 2
    front_static, _ = _static_split(p)
    expected_front = front_static - p.cg_height * (p.mass * ax + drag) / (2 * p.wheelbase)
    assert terms["h"][0] == pytest.approx(expected_front, rel=1e-10)
    assert terms["h"][0] > front_static + 300.0
    # The same balance holds on the forces the tires actually produce (eq. 1a).
    fx_total = 2 * (terms["sigma"][2] + terms["sigma"][3])
    assert p.mass * ax == pytest.approx(fx_total - drag, rel=1e-9)


def test_rolling_resistance_changes_the_balance_only_slightly(params):
    state = _braking_state(params, 25.0, -0.03)
    with_roll = lft_terms(state, np.zeros(3), params)
    ax = with_roll["xdot"][0]
    drag = 0.5 * params.air_density * params.drag_area * state[0] ** 2
    front_static, _ = _static_split(params)
    no_roll_front = front_static - params.cg_height * (params.mass * ax + drag) / (2 * params.wheelbase)
    # Rolling resistance at the hub shifts r_e f_r m g / (2 L) to the rear.
    shift = params.wheel_radius * params.rolling_coeff * params.mass * params.g / (2 * params.wheelbase)
    assert with_roll["h"][0] == pytest.approx(no_roll_front - shift * math.tanh(25.0 / 0.1), rel=1e-10)
