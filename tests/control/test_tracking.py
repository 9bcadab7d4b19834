"""The LPV feedback on the nonlinear model: the paper's case, invariance, negative controls, limits."""

import numpy as np
import pytest

from swerve.control.actuators import ActuatorLimits
from swerve.control.design import PAPER_CASE_ERROR
from swerve.control.tracking import simulate_tracking


def _within_limits(commands, limits, tick_s):
    steer, front, rear = commands.T
    assert np.all(np.abs(steer) <= limits.steer_max_rad + 1e-12)
    assert np.all(np.abs(np.diff(steer)) <= limits.steer_rate_max_radps * tick_s + 1e-12)
    assert np.all((front >= limits.tau_front_nm[0]) & (front <= limits.tau_front_nm[1]))
    assert np.all((rear >= limits.tau_rear_nm[0]) & (rear <= limits.tau_rear_nm[1]))


def test_time_varying_closed_loop_is_stable_along_the_reference(default_design):
    from swerve.control.verify import transition_growth

    nominal = default_design.report["verification"]["cars"][0]["linear"]
    assert nominal["frozen_worst_real"] < default_design.options.strip[1] * 0.9
    # Simulated, not only frozen-time, and in the worst initial direction: every error
    # decays by at least e^-0.9 per second over the 6 s reference.
    assert nominal["worst_log10"] < -6 * np.log10(np.e) * 0.9
    assert nominal["paper_direction_log10"] <= nominal["worst_log10"] + 1e-9
    # Negative control: without feedback the position errors do not decay at all.
    arrays = default_design.arrays
    assert transition_growth(arrays["t"], arrays["A_traj"])["worst_log10"] > -0.1


def test_transition_growth_of_a_known_non_normal_system():
    # In the scaled units M_s = [[-1, k], [0, -1]] (states 0, 1) has Phi = e^-t [[1, k t], [0, 1]],
    # whose largest singular value is e^-t (k t / 2 + sqrt(1 + (k t / 2)^2)); other states decay at -3.
    from swerve.control.polytope import TYPICAL_STATE
    from swerve.control.verify import transition_growth

    k, t = 8.0, np.linspace(0.0, 6.0, 601)
    scaled = np.diag([-1.0, -1.0, -3.0, -3.0, -3.0, -3.0, -3.0, -3.0])
    scaled[0, 1] = k
    physical = TYPICAL_STATE[:, None] * scaled / TYPICAL_STATE[None, :]
    growth = transition_growth(t, np.repeat(physical[None], t.size, axis=0))

    def sigma(time):
        half = k * time / 2
        return np.exp(-time) * (half + np.sqrt(1 + half**2))

    assert growth["worst_log10"] == pytest.approx(np.log10(sigma(6.0)), abs=1e-9)
    peak = t[np.argmax(sigma(t))]
    assert growth["peak_time_s"] == pytest.approx(peak, abs=0.011)
    assert growth["peak_log10"] == pytest.approx(np.log10(sigma(t).max()), abs=1e-9)


def test_zero_initial_error_stays_exactly_on_the_reference(default_design, params):
    run = simulate_tracking(default_design.reference, default_design.K, np.zeros(8), params)
    assert np.max(np.abs(run.errors)) == 0.0


def test_paper_case_converges_within_the_actuator_limits(default_design, params):
    limits = ActuatorLimits()
    run = simulate_tracking(default_design.reference, default_design.K, PAPER_CASE_ERROR, params, limits)
    assert run.status == 0
    after_2s = run.t >= 2.0
    assert np.max(np.abs(run.errors[after_2s, 6])) < 0.05
    assert np.max(np.abs(run.errors[-1, :3])) < 0.01
    _within_limits(run.commands, limits, default_design.reference.spec.dt_s)
    assert np.max(np.abs(run.commands[:, 0])) < 0.5 * limits.steer_max_rad


def test_open_loop_reference_does_not_recover_from_the_paper_case(default_design, params):
    run = simulate_tracking(default_design.reference, np.zeros((3, 8)), PAPER_CASE_ERROR, params)
    # Without feedback the initial lateral speed error alone drifts the car sideways.
    assert np.abs(run.errors[-1, 6]) > 0.5


def test_steering_rate_limit_is_enforced(default_design, params):
    limits = ActuatorLimits(steer_rate_max_radps=0.05)
    error = np.zeros(8)
    error[1] = 1.0
    run = simulate_tracking(default_design.reference, default_design.K, error, params, limits)
    _within_limits(run.commands[np.all(np.isfinite(run.commands), axis=1)], limits, default_design.reference.spec.dt_s)


def test_rear_drive_demand_goes_to_the_front_axle(default_design, params):
    error = np.zeros(8)
    error[0] = -1.0  # too slow: the controller asks for drive torque
    shared = simulate_tracking(default_design.reference, default_design.K, error, params)
    clipped = simulate_tracking(
        default_design.reference, default_design.K, error, params, ActuatorLimits(net_torque_split=False)
    )
    assert np.all(shared.commands[:, 2] <= 0.0)
    assert shared.commands[0, 1] > clipped.commands[0, 1]
    assert abs(shared.errors[-1, 0]) < 0.05


def test_anti_lock_keeps_the_braked_wheels_turning(default_design, params):
    # A braking demand far beyond the grip: without the anti-lock both wheels lock (slip -1).
    error = np.zeros(8)
    error[0] = 6.0  # far too fast: the gain asks for full braking
    with_abs = simulate_tracking(default_design.reference, default_design.K, error, params)
    without = simulate_tracking(
        default_design.reference, default_design.K, error, params, ActuatorLimits(anti_lock=False)
    )

    def worst_rear_slip(run):
        s = run.states[np.all(np.isfinite(run.states), axis=1)][:1500]  # the first 1.5 s
        return np.min((s[:, 4] * params.wheel_radius - s[:, 0]) / s[:, 0])

    assert worst_rear_slip(without) < -0.9
    assert worst_rear_slip(with_abs) > -0.3
