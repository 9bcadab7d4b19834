"""Time-varying LQR and Stanley + PI: the paper's case at 120 Hz, negative controls, the LQR math, signs.

Bounds are stated from the convergence criterion (`CONVERGENCE_BOX`), not
from the outputs: the paper's initial speed errors (0.3 m/s) are 6 times the
box's speed tolerance (0.05 m/s); errors that scale with the initial error
then stay within 6 times the box's lateral tolerance, LATERAL_BOUND_M = 0.3 m,
over the whole run.
"""

import numpy as np
import pytest
from scipy.linalg import solve_discrete_are

from swerve.control.controllers import CONTROLLERS
from swerve.control.controllers.lqr import (
    LANE_WIDTH_M,
    LqrController,
    TimeVaryingGainLaw,
    bryson_weights,
    jacobians,
    riccati_gains,
    steering_tolerance,
    zoh,
)
from swerve.control.controllers.stanley import StanleyController, lateral_time_constant, stanley_gains
from swerve.control.design import PAPER_CASE_ERROR
from swerve.control.linearize import linearize
from swerve.control.reference import ManeuverSpec, reference_maneuver
from swerve.control.roa import CONVERGENCE_BOX, converged_mask
from swerve.control.tracking import Status, simulate_tracking
from swerve.vehicle.state import PSI, STEER, U, V, Y

CONTROL_DT = 1.0 / 120.0  # the scenario runner's control rate, on a reference at its 960 Hz integration step
INITIAL_OVER_BOX = PAPER_CASE_ERROR[V] / CONVERGENCE_BOX["v"]  # 6
LATERAL_BOUND_M = INITIAL_OVER_BOX * CONVERGENCE_BOX["y_L"]  # 0.3 m


@pytest.fixture(scope="module")
def reference(params):
    return reference_maneuver(ManeuverSpec(dt_s=1.0 / 960.0), params)


def _run(reference, law, params, initial_error=PAPER_CASE_ERROR):
    return simulate_tracking(reference, law, initial_error, params, control_dt=CONTROL_DT)


def _converged(run) -> bool:
    return bool(converged_mask(run.errors[-1][None], np.array([run.status.value]))[0])


@pytest.mark.parametrize("name", ["lqr", "stanley"])
def test_tracks_the_paper_case_at_120_hz(reference, params, name):
    law = CONTROLLERS.get(name)().design(reference, params)  # as the registry creates it: no argument
    run = _run(reference, law, params)
    assert run.status == Status.RAN and _converged(run), run.errors[-1]
    assert np.max(np.abs(run.errors[:, Y])) <= LATERAL_BOUND_M


def test_lqr_without_state_weights_is_open_loop_and_fails(reference, params):
    law = LqrController(state_weight_scale=0.0).design(reference, params)
    assert not np.any(law.gains)  # no state cost: u = u0
    run = _run(reference, law, params)
    assert not _converged(run)


def test_stanley_without_cross_track_and_yaw_terms_fails(reference, params):
    # The paper's case alone leaves a 3 cm lateral offset (its lateral-speed error dies out in the
    # tires within 0.1 s), inside the box even without the cross-track term; so both laws start
    # from it plus a lateral offset of the same multiple of the box, 0.3 m.
    start = PAPER_CASE_ERROR.copy()
    start[Y] = LATERAL_BOUND_M
    assert _converged(_run(reference, StanleyController().design(reference, params), params, start))
    disabled_law = StanleyController(cross_track_scale=0.0, yaw_damping_scale=0.0).design(reference, params)
    disabled = _run(reference, disabled_law, params, start)
    assert disabled.status == Status.RAN and not _converged(disabled)
    assert abs(disabled.errors[-1, Y]) > CONVERGENCE_BOX["y_L"]


def test_finite_horizon_riccati_converges_to_the_dare_gain():
    # A damped mass on a spring, discretized: time-invariant, so far from the end of the horizon the
    # recursion's gain is the infinite-horizon one, whatever the terminal cost.
    a = np.array([[0.0, 1.0, 0.0], [-4.0, -0.4, 1.0], [0.0, 0.0, -2.0]])
    b = np.array([[0.0, 0.0], [0.0, 1.0], [1.0, 0.5]])
    ad, bd = zoh(a[None], b[None], 0.05)
    q, r = np.diag([10.0, 1.0, 0.1]), np.diag([1.0, 2.0])
    steps = 400
    gains = riccati_gains(np.repeat(ad, steps, 0), np.repeat(bd, steps, 0), q, r, np.zeros((3, 3)))
    p = solve_discrete_are(ad[0], bd[0], q, r)
    expected = -np.linalg.solve(r + bd[0].T @ p @ bd[0], bd[0].T @ p @ ad[0])
    np.testing.assert_allclose(gains[0], expected, rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(gains[-1], 0.0)  # one step before a zero terminal cost: no control pays
    # From the DARE's own cost-to-go every step is the stationary gain.
    stationary = riccati_gains(np.repeat(ad, 5, 0), np.repeat(bd, 5, 0), q, r, p)
    np.testing.assert_allclose(stationary, np.repeat(expected[None], 5, 0), rtol=1e-9)


def test_zoh_of_the_double_integrator():
    dt = 0.1
    ad, bd = zoh(np.array([[[0.0, 1.0], [0.0, 0.0]]]), np.array([[[0.0], [1.0]]]), dt)
    np.testing.assert_allclose(ad[0], [[1.0, dt], [0.0, 1.0]], atol=1e-15)
    np.testing.assert_allclose(bd[0], [[dt**2 / 2], [dt]], atol=1e-15)


def test_jacobians_are_the_exact_linearization(reference, params):
    lin = linearize(reference, params, stride=480)
    rows = np.round(lin.t / reference.spec.dt_s).astype(int)
    a, b = jacobians(reference.states[rows], reference.inputs[rows], params)
    a_exact, b_exact = lin.exact()
    np.testing.assert_allclose(a, a_exact, rtol=1e-5, atol=1e-6 * np.abs(a_exact).max())
    np.testing.assert_allclose(b, b_exact, rtol=1e-5, atol=1e-6 * np.abs(b_exact).max())


def test_lqr_gain_schedule_is_indexed_by_time_and_holds_at_the_ends(reference, params):
    law = LqrController().design(reference, params)
    assert law.static_gain is None and law.gains.shape == (720, 3, 8)
    assert not np.any(law.gains[:, :, 3:5])  # no feedback on wheel spin (reduced model)
    np.testing.assert_array_equal(law.gain_at(5 * CONTROL_DT), law.gains[5])  # tick 5 (float time 5 Tc)
    np.testing.assert_array_equal(law.gain_at(5.5 * CONTROL_DT), law.gains[5])  # held within the tick
    np.testing.assert_array_equal(law.gain_at(100.0), law.gains[-1])  # the last held beyond the reference
    np.testing.assert_array_equal(law.gain_at(-1.0), law.gains[0])
    assert not np.array_equal(law.gains[5], law.gains[6])
    with pytest.raises(ValueError, match="finite"):
        TimeVaryingGainLaw(np.full((2, 3, 8), np.nan), CONTROL_DT)


@pytest.mark.parametrize("name", ["stanley", "lqr"])
def test_a_car_left_of_the_reference_steers_right(reference, params, name):
    law = CONTROLLERS.get(name)().design(reference, params)
    left = reference.states[0].copy()
    left[Y] += 0.5
    command = law.command(0.0, left, reference.states[0], reference.inputs[0])
    assert command[STEER] < reference.inputs[0, STEER]
    turned_left = reference.states[0].copy()
    turned_left[PSI] += 0.05
    law = CONTROLLERS.get(name)().design(reference, params)
    command = law.command(0.0, turned_left, reference.states[0], reference.inputs[0])
    assert command[STEER] < reference.inputs[0, STEER]
    # In the closed loop: the first applied steering is to the right as well.
    error = np.zeros(8)
    error[Y] = 0.5
    run = _run(reference, CONTROLLERS.get(name)().design(reference, params), params, error)
    assert run.commands[0, STEER] < 0.0


def test_stanley_integrator_is_law_state_that_a_new_run_resets(reference, params):
    law = StanleyController().design(reference, params)
    slow = reference.states[0].copy()
    slow[V] -= 1.0  # 1 m/s too slow: the PI drives
    first = law.command(0.0, slow, reference.states[0], reference.inputs[0])
    later = [law.command(k * CONTROL_DT, slow, reference.states[0], reference.inputs[0]) for k in range(1, 4)]
    assert later[-1][1] > first[1] > reference.inputs[0, 1]  # the integral grows
    again = law.command(0.0, slow, reference.states[0], reference.inputs[0])  # time went back: a new run
    np.testing.assert_array_equal(again, first)
    # Two runs of one law are the same run; a second design is a fresh integrator.
    one, two = _run(reference, law, params), _run(reference, law, params)
    np.testing.assert_array_equal(one.states, two.states)
    assert StanleyController().design(reference, params).integral == 0.0


def test_the_lateral_budget_is_the_default_roads_lane():
    from swerve.scenarios.world.spec import RoadSpec

    assert RoadSpec().lane_width_m == LANE_WIDTH_M


def _rule_tolerances(params, position_m=None, factor=None):
    """The Bryson tolerances the LQR rule states, from the road and the car: [v, u, r, x_L, y_L, psi]."""
    from swerve.scenarios.world.spec import RoadSpec

    margin = 0.5 * (RoadSpec().lane_width_m - params.width)  # the side of the car at the lane marking
    factor = margin / CONVERGENCE_BOX["y_L"] if factor is None else factor
    position = margin if position_m is None else position_m
    box = CONVERGENCE_BOX
    return np.array([factor * box["v"], factor * box["u"], factor * box["r"], position, position, factor * box["psi"]])


@pytest.mark.parametrize("width_m", [1.8, 2.0])
def test_lqr_weights_put_both_positions_at_the_lane_margin(params, width_m):
    car = params.replace(width=width_m)
    q, r = bryson_weights(car)
    expected = _rule_tolerances(car)
    np.testing.assert_allclose(np.diag(q), 1.0 / expected**2, rtol=1e-12)
    assert q[3, 3] == q[4, 4]  # x_L and y_L: the same loss of clearance
    np.testing.assert_allclose(np.diag(r), [1.0 / steering_tolerance(car) ** 2, 1.0 / 2000.0**2], rtol=1e-12)
    # The keywords replace the rule's numbers, one each.
    q, r = bryson_weights(car, 1.0, position_tolerance_m=0.5, rate_tolerance_factor=10.0, steering_tolerance_scale=2)
    np.testing.assert_allclose(np.diag(q), 1.0 / _rule_tolerances(car, 0.5, 10.0) ** 2, rtol=1e-12)
    assert r[0, 0] == pytest.approx(1.0 / (2.0 * steering_tolerance(car)) ** 2)


def test_lqr_converges_from_the_grid_corners_and_the_old_rule_did_not(reference, params):
    # The shoot-out's region-of-attraction grid spans +-4 m/s in (dv0, du0); x_L at 4.4 m (the box's
    # 0.2 m times the lane factor, the previous rule) leaves a slow along-track mode.
    corners = [(dv, du) for dv in (-4.0, 4.0) for du in (-4.0, 4.0)]
    for position_m, converges in ((None, True), (22 * CONVERGENCE_BOX["x_L"], False)):
        law = LqrController(position_tolerance_m=position_m).design(reference, params)
        outcomes = []
        for dv, du in corners:
            start = np.zeros(8)
            start[V], start[U] = dv, du
            outcomes.append(_converged(_run(reference, law, params, start)))
        assert all(outcomes) if converges else not all(outcomes), (position_m, outcomes)


@pytest.mark.parametrize(
    "keyword, value",
    [("position_tolerance_m", 0.0), ("rate_tolerance_factor", -1.0), ("steering_tolerance_scale", float("nan"))],
)
def test_lqr_refuses_a_bad_tolerance_in_one_line(keyword, value):
    with pytest.raises(ValueError, match=keyword) as error:
        LqrController(**{keyword: value})
    assert len(str(error.value).splitlines()) == 1


def test_lqr_identity_holds_the_tolerances(reference, params):
    law = LqrController(position_tolerance_m=0.7).design(reference, params)
    tolerances = law.identity["state_tolerances"]
    assert tolerances["x_L"] == tolerances["y_L"] == 0.7
    assert law.identity["steering_tolerance_rad"] == steering_tolerance(params)


def test_stanley_speed_time_constant_sets_the_pi(reference, params):
    speed = float(reference.states[0, V])
    mass_radius = params.mass * params.wheel_radius
    tau_e = 10.0 * lateral_time_constant(speed, params)  # the rule: the cross-track pace
    rule = stanley_gains(speed, params)
    assert rule.kp == pytest.approx(2.0 * mass_radius / tau_e) and rule.ki == pytest.approx(mass_radius / tau_e**2)
    law = StanleyController(speed_time_constant_s=0.5).design(reference, params)
    assert law.gains.kp == pytest.approx(2.0 * mass_radius / 0.5) and law.gains.ki == pytest.approx(mass_radius / 0.25)
    assert law.gains.k == pytest.approx(rule.k)  # the lateral gains keep the rule
    assert law.identity["parameters"]["speed_time_constant_s"] == 0.5
    with pytest.raises(ValueError, match="speed_time_constant_s"):
        StanleyController(speed_time_constant_s=0.0)
