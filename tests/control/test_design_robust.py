"""The robust gain on cars it was not tuned for: friction, mass, a transport delay; and what it must not do."""

import numpy as np
import pytest

from swerve.control.roa import converged_mask
from swerve.control.tracking import RAN, simulate_tracking
from swerve.control.verify import PAPER_CASE_ERROR


def _converged(run):
    return bool(converged_mask(run.errors[-1:], np.array([run.status.value]))[0])


def test_the_default_gain_wastes_no_torque_against_itself(default_design):
    # Front and rear torque rows are proportional to the static-load split l_r : l_f, so no part of
    # the gain drives one axle against the other.
    report = default_design.report["torque"]
    assert report["opposed_gain_norm"] < 1e-9 * report["net_gain_norm"]
    front, rear = default_design.K[1], default_design.K[2]
    share = default_design.report["torque"]["front_share"]
    np.testing.assert_allclose(front * (1 - share), rear * share, atol=1e-9 * np.abs(front).max())


def test_independent_torques_put_most_of_the_gain_into_the_opposed_direction(params):
    # Negative control, the paper's two torque inputs: the direction "front against rear" hardly
    # moves the car, so a gain-norm objective leaves it large; it must then dominate the net part.
    from swerve.control.design import INDEPENDENT_TORQUES, design_controller

    design = design_controller(params=params, options=INDEPENDENT_TORQUES, check_paper_case=False)
    report = design.report["torque"]
    assert report["opposed_gain_norm"] > report["net_gain_norm"]


@pytest.mark.parametrize(
    "change, delay_s",
    [({"mu": 0.6}, 0.0), ({"mass": 1.2 * 1400.0}, 0.0), ({"yaw_inertia": 0.8 * 2100.0}, 0.0), ({}, 0.05)],
    ids=["mu 0.6", "mass +20 %", "Izz -20 %", "50 ms delay"],
)
def test_the_robust_gain_brings_mismatched_cars_back_onto_the_reference(default_design, params, change, delay_s):
    plant = params.replace(**change)
    run = simulate_tracking(default_design.reference, default_design.K, PAPER_CASE_ERROR, plant, delay_s=delay_s)
    assert run.status == RAN and _converged(run)
    # A lane change of 6 m tracked within a tenth of a metre whatever the mismatch.
    assert np.max(np.abs(run.errors[:, 6])) < 0.1


def test_the_robust_gain_holds_a_large_error_on_a_wet_road(default_design, params):
    error = np.zeros(8)
    error[:2] = 2.0, 2.0  # the corner of the +-2 m/s square
    run = simulate_tracking(default_design.reference, default_design.K, error, params.replace(mu=0.6))
    assert _converged(run)


def test_the_nominal_paper_strip_gain_loses_a_wet_road_car_from_the_same_error(params):
    # Negative control: designed for the dry car alone, with the paper's strip [-40, -2] and
    # independent torques, the same initial error on the same mu 0.6 car does not converge (this
    # gain loses it on the dry road too: README, "Robustness").
    from swerve.control.design import PAPER_STRIP_REDUCED, design_controller

    design = design_controller(params=params, options=PAPER_STRIP_REDUCED, check_paper_case=False)
    error = np.zeros(8)
    error[:2] = 2.0, 2.0
    run = simulate_tracking(design.reference, design.K, error, params.replace(mu=0.6))
    assert not _converged(run)


def test_the_delay_line_delivers_each_command_exactly_d_ticks_later(default_design, params):
    # Open loop (zero gain) with no actuator limits: what reaches the car is the reference input
    # shifted by the delay, the first D ticks holding the initial input.
    from swerve.control.actuators import ActuatorLimits

    reference, ticks = default_design.reference, 37
    run = simulate_tracking(
        reference, np.zeros((3, 8)), np.zeros(8), params, ActuatorLimits.unlimited(), delay_s=ticks * 1e-3
    )
    inputs = reference.inputs[:-1]
    np.testing.assert_array_equal(run.commands[ticks:], inputs[:-ticks])
    np.testing.assert_array_equal(run.commands[:ticks], np.repeat(inputs[:1], ticks, axis=0))


def test_every_car_of_the_family_passes_the_stated_checks(default_design):
    verification = default_design.report["verification"]
    assert verification["passed"], verification["failed"]
    assert len(verification["cars"]) == 9  # the nominal car and the 8 corners of mu x mass x Izz
    for car in verification["cars"]:
        assert car["linear"]["worst_log10"] <= verification["thresholds"]["worst_direction_max_log10"]


@pytest.mark.slow
def test_a_gain_that_fails_a_check_is_reported_and_never_drives(params, default_design):
    # Verified with a 400 ms transport delay the paper's case no longer settles: the report says
    # which check failed and the controller refuses the gain.
    import dataclasses

    from swerve.control.controllers.lpv import LpvController
    from swerve.control.design import design_on_reference
    from swerve.control.synthesis import SynthesisInfeasible

    options = dataclasses.replace(default_design.options, verify_delay_s=0.4)
    design = design_on_reference(default_design.reference, params, options, check_paper_case=False)
    assert not design.verified
    assert any("400 ms delay" in failure for failure in design.report["verification"]["failed"])
    with pytest.raises(SynthesisInfeasible, match="fails verification"):
        LpvController(options).design(default_design.reference, params)


def test_an_inaccurate_lmi_solution_is_re_solved_then_refused(monkeypatch):
    # a solver that returns no point at all: no attempt's point can pass its residual check (control/synthesis.py)
    import cvxpy as cp

    from swerve.control.synthesis import ATTEMPTS, SynthesisInfeasible, synthesize

    calls = []

    def inaccurate(self, *args, **kwargs):
        calls.append(kwargs)
        self._status = cp.OPTIMAL_INACCURATE

    monkeypatch.setattr(cp.Problem, "solve", inaccurate)
    a = np.array([[[-1.0, 1.0], [0.0, -2.0]]])
    b = np.array([[[0.0], [1.0]]])
    with pytest.raises(SynthesisInfeasible, match="optimal_inaccurate"):
        synthesize(a, b, (-40.0, -1.0), np.ones(2), np.ones(1))
    assert len(calls) == len(ATTEMPTS["CLARABEL"])
