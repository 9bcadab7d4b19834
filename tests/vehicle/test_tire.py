"""Tire model: closed-form limits and the friction circle (eq. 3-8)."""

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from swerve.vehicle import VehicleParams, tire_forces
from swerve.vehicle.tire import friction_circle, kissai_stiffnesses, logistic, logistic_slope

LOADS = [500.0, 2000.0, 4120.0, 6000.0]


@pytest.mark.parametrize("load", LOADS)
@pytest.mark.parametrize("mu", [0.3, 1.0, 1.6])
def test_pure_slip_reduces_to_the_linear_stiffnesses(load, mu):
    p = VehicleParams()
    for kappa in (0.0, 0.01, -0.05):
        c_kappa_star, _ = kissai_stiffnesses(kappa, 0.0, load, mu, p.c_kappa, p.c_alpha)
        assert c_kappa_star == pytest.approx(p.c_kappa, rel=1e-12)
    for alpha in (0.0, 0.02, -0.1):
        _, c_alpha_star = kissai_stiffnesses(0.0, alpha, load, mu, p.c_kappa, p.c_alpha)
        assert c_alpha_star == pytest.approx(p.c_alpha, rel=1e-12)


@pytest.mark.parametrize("kappa", [0.005, 0.02, 0.1, 0.3])
def test_driving_slip_reduces_the_cornering_stiffness(kappa):
    p = VehicleParams()
    _, c_alpha_star = kissai_stiffnesses(kappa, 0.02, 4000.0, 1.0, p.c_kappa, p.c_alpha)
    assert c_alpha_star < p.c_alpha


@pytest.mark.parametrize("kappa", [-0.3, -0.05, 0.05, 0.3])
def test_large_slip_either_way_reduces_the_cornering_stiffness(kappa):
    p = VehicleParams()
    _, c_alpha_star = kissai_stiffnesses(kappa, 0.02, 4000.0, 1.0, p.c_kappa, p.c_alpha)
    assert c_alpha_star < 0.9 * p.c_alpha


def test_combined_slip_reduces_both_stiffnesses():
    p = VehicleParams()
    ck0, ca0 = kissai_stiffnesses(0.0, 0.0, 4000.0, 1.0, p.c_kappa, p.c_alpha)
    ck, ca = kissai_stiffnesses(0.05, 0.05, 4000.0, 1.0, p.c_kappa, p.c_alpha)
    assert ck < ck0 and ca < ca0


def test_logistic_has_unit_slope_at_the_centre_of_its_bounds():
    for upper, lower in ((1.0, -1.0), (6867.0, 0.0), (3.0, 1.0)):
        centre = 0.5 * (upper + lower)
        assert logistic(centre, upper, lower) == pytest.approx(centre, abs=1e-12)
        assert logistic_slope(centre, upper, lower) == pytest.approx(1.0, rel=1e-12)
        assert logistic(1e9, upper, lower) == pytest.approx(upper)
        assert logistic(-1e9, upper, lower) == pytest.approx(lower)


def test_symmetric_logistic_is_a_scaled_tanh():
    for x in (-5.0, -0.3, 0.0, 0.7, 4.0):
        assert logistic(x, 2.0, -2.0) == pytest.approx(2.0 * math.tanh(x / 2.0), abs=1e-12)


def test_small_slips_give_the_linear_forces():
    p = VehicleParams()
    fx, fy = tire_forces([1e-5, 0.0], [0.0, 1e-5], [4000.0, 4000.0], p)
    np.testing.assert_allclose(fx, [p.c_kappa * 1e-5, 0.0], rtol=1e-6, atol=1e-12)
    np.testing.assert_allclose(fy, [0.0, p.c_alpha * 1e-5], rtol=1e-6, atol=1e-12)


def test_forces_are_odd_in_the_slip_angle():
    p = VehicleParams()
    kappa = np.array([0.0, 0.02, -0.03])
    alpha = np.array([0.05, 0.1, 0.02])
    load = np.array([3000.0, 4000.0, 5000.0])
    fx_pos, fy_pos = tire_forces(kappa, alpha, load, p)
    fx_neg, fy_neg = tire_forces(kappa, -alpha, load, p)
    np.testing.assert_allclose(fx_neg, fx_pos, rtol=1e-13)
    np.testing.assert_allclose(fy_neg, -fy_pos, rtol=1e-13)


@settings(max_examples=300, deadline=None)
@given(
    kappa=st.floats(-1.0, 1.0),
    alpha=st.floats(-1.2, 1.2),
    load=st.floats(0.0, 8000.0),
    mu=st.floats(0.05, 2.0),
)
def test_friction_circle_holds(kappa, alpha, load, mu):
    p = VehicleParams(mu=mu)
    fx, fy = tire_forces(kappa, alpha, load, p)
    assert math.hypot(float(fx), float(fy)) <= mu * load * (1.0 + 1e-12) + 1e-9


def test_friction_circle_on_a_dense_grid():
    p = VehicleParams()
    kappa, alpha, load = np.meshgrid(
        np.linspace(-1.0, 1.0, 41), np.linspace(-0.8, 0.8, 41), np.linspace(0.0, 7000.0, 15), indexing="ij"
    )
    fx, fy = tire_forces(kappa, alpha, load, p)
    assert np.all(np.hypot(fx, fy) <= p.mu * load * (1.0 + 1e-12) + 1e-9)
    assert np.all(np.isfinite(fx)) and np.all(np.isfinite(fy))


def test_saturation_is_radial():
    fx, fy = friction_circle(3000.0, 4000.0, 1000.0)
    assert fy / fx == pytest.approx(4.0 / 3.0, rel=1e-12)
    assert math.hypot(fx, fy) == pytest.approx(1000.0 * math.tanh(5.0), rel=1e-12)


@settings(max_examples=200, deadline=None)
@given(fx=st.floats(-2e4, 2e4), fy=st.floats(-2e4, 2e4), bound=st.floats(10.0, 8000.0))
def test_radial_saturation_is_the_componentwise_logistic_of_eq_8(fx, fy, bound):
    norm = math.hypot(fx, fy)
    if norm < 1e-6:
        return
    bx, by = bound * abs(fx) / norm, bound * abs(fy) / norm
    expected_x = logistic(fx, bx, -bx) if bx > 0 else 0.0
    expected_y = logistic(fy, by, -by) if by > 0 else 0.0
    got_x, got_y = friction_circle(fx, fy, bound)
    assert got_x == pytest.approx(expected_x, rel=1e-9, abs=1e-9)
    assert got_y == pytest.approx(expected_y, rel=1e-9, abs=1e-9)
