"""The LTV-MPC (swerve.control.controllers.mpc): tracking, constraints on every command, fallback, DPP.

Every closed loop runs as the scenario runner does: control at 120 Hz on a
reference sampled at 960 Hz, through the one actuator layer. Expectations
come from the criterion and the limits, not from the code's output: the
paper's case must end inside `CONVERGENCE_BOX`; every returned command must
lie within the actuator limits (angle, rate between consecutive commands over
one control period, both torque ranges); a zero-weight MPC must fail.

Every law here is timed on a virtual clock (`VirtualClock`), not the wall
clock: a tick's computation takes no time on it unless a test says it does,
so that what is checked (the law, its fallback when a solve is declared late)
does not depend on how fast or how loaded the machine is. How long a solve
takes, and how many are late on the wall clock, is what `swerve compare`
measures (its MPC solver and late columns).
"""

from __future__ import annotations

import math
import warnings

import clarabel
import cvxpy as cp
import numpy as np
import pytest

from swerve.control.actuators import ActuatorLimits
from swerve.control.controllers import CONTROLLERS
from swerve.control.controllers.mpc import SOLVED, MpcController, MpcLaw, MpcOptions
from swerve.control.design import PAPER_CASE_ERROR
from swerve.control.reference import ManeuverSpec, reference_maneuver
from swerve.control.roa import converged_mask
from swerve.control.tracking import Status, simulate_tracking
from swerve.vehicle import VehicleParams

CONTROL_DT = 1.0 / 120.0
LIMITS = ActuatorLimits()
#: Slack on the returned commands: they are projected onto the limits, so only rounding remains.
COMMAND_TOLERANCE = 1e-9
#: Slack on the solver's own solution before that projection, as a fraction of each limit (the constraints'
#: scaled units), per tolerance of CLARABEL's (its default settings, as the law calls it): a solution it reports
#: optimal meets its constraints to tol_feas = 1e-8, one it reports optimal_inaccurate (which the law also
#: uses) to reduced_tol_feas = 1e-4; both relative to the norms of the data and the iterate, of order 10 on
#: this problem scaled to order one, hence a factor 100.
FEASIBILITY_FACTOR = 100.0
#: An initial error that drives the steering rate and both brake torques to their limits.
LARGE_ERROR = np.array([2.0, -2.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0])


class VirtualClock:
    """The law's clock (`MpcLaw.clock`) in a test: it stands still until `advance` moves it [s]."""

    def __init__(self):
        self.now = 0.0

    def __call__(self) -> float:
        return self.now

    def advance(self, seconds: float) -> None:
        self.now += seconds


def on_virtual_time(law):
    """`law`, timed on a `VirtualClock` from now on (every tick's computation on time unless a test moves it)."""
    law.clock = VirtualClock()
    return law


@pytest.fixture(scope="module")
def params():
    return VehicleParams()


@pytest.fixture(scope="module")
def reference(params):
    return reference_maneuver(ManeuverSpec(dt_s=1.0 / 960.0), params)


@pytest.fixture(scope="module")
def law(reference, params):
    with warnings.catch_warnings():
        warnings.simplefilter("error", UserWarning)
        return on_virtual_time(CONTROLLERS.get("mpc")().design(reference, params))


def run(law, reference, params, error):
    law.reset()
    law.stats = type(law.stats)()
    with warnings.catch_warnings():
        warnings.simplefilter("error", UserWarning)  # a recompilation ("not DPP") warning fails the run
        return simulate_tracking(reference, law, error, params, control_dt=CONTROL_DT)


def converged(result) -> bool:
    return bool(converged_mask(result.errors[-1:], np.array([result.status.value]))[0])


def test_the_registry_creates_it_and_its_law_is_called_per_tick(law):
    assert isinstance(CONTROLLERS.get("mpc")(), MpcController)
    assert isinstance(law, MpcLaw) and law.static_gain is None  # not the compiled static-gain path
    assert law.identity["controller"] == "mpc"


@pytest.mark.slow
def test_tracks_the_paper_case_within_the_convergence_criterion(law, reference, params):
    result = run(law, reference, params, PAPER_CASE_ERROR)
    assert result.status == Status.RAN
    assert converged(result), result.errors[-1]
    stats = law.stats
    assert stats.ticks == round(reference.t[-1] / CONTROL_DT)  # one command per control tick
    assert stats.solves == stats.ticks and stats.fallbacks == stats.failures + stats.late


@pytest.mark.slow
def test_every_command_respects_every_constraint(law, reference, params, monkeypatch):
    solved, original = [], law._solve

    def recorded():
        status = original()
        solved.append((status, law._violation() if status in SOLVED else None))
        return status

    monkeypatch.setattr(law, "_solve", recorded)
    result = run(law, reference, params, LARGE_ERROR)
    assert result.status == Status.RAN
    times, commands = law.commands_array()
    assert np.allclose(np.diff(times), CONTROL_DT) and times.size == law.stats.ticks
    steer, front, rear = commands.T
    rate = np.diff(np.concatenate([[reference.inputs[0, 0]], steer])) / CONTROL_DT  # from the car's initial steering
    assert np.all(np.abs(steer) <= LIMITS.steer_max_rad + COMMAND_TOLERANCE)
    assert np.all(np.abs(rate) <= LIMITS.steer_rate_max_radps + COMMAND_TOLERANCE / CONTROL_DT)
    assert np.all(
        (front >= LIMITS.tau_front_nm[0] - COMMAND_TOLERANCE) & (front <= LIMITS.tau_front_nm[1] + COMMAND_TOLERANCE)
    )
    assert np.all(
        (rear >= LIMITS.tau_rear_nm[0] - COMMAND_TOLERANCE) & (rear <= LIMITS.tau_rear_nm[1] + COMMAND_TOLERANCE)
    )
    # The solver's own solutions met them too (before the projection), on every node, to its tolerance.
    settings = clarabel.DefaultSettings()
    tolerance = {cp.OPTIMAL: settings.tol_feas, cp.OPTIMAL_INACCURATE: settings.reduced_tol_feas}
    solutions = [(status, violation) for status, violation in solved if status in SOLVED]
    assert len(solved) == law.stats.solves and len(solutions) == law.stats.solves - law.stats.failures
    for status, violation in solutions:
        assert violation <= FEASIBILITY_FACTOR * tolerance[status], (status, violation)
    assert law.stats.max_violation == max(violation for _, violation in solutions)
    # The case does reach the limits, so the checks above bite.
    assert np.max(np.abs(rate)) >= 0.99 * LIMITS.steer_rate_max_radps
    assert front.min() <= 0.99 * LIMITS.tau_front_nm[0] and rear.min() <= 0.99 * LIMITS.tau_rear_nm[0]


@pytest.mark.slow
def test_zero_state_weights_fail_the_criterion(reference, params):
    # Negative control: with no state weight the optimum is du = 0, the reference's open loop.
    blind = on_virtual_time(MpcController(MpcOptions(state_weight=0.0)).design(reference, params))
    result = run(blind, reference, params, PAPER_CASE_ERROR)
    assert not converged(result)
    assert np.max(np.abs(result.errors[:, 6])) > 0.5  # drifts off laterally, not a near miss


def _first_tick(law, reference, error=PAPER_CASE_ERROR):
    law.reset()
    law.stats = type(law.stats)()
    state = reference.states[0] + error
    command = law.command(0.0, state, reference.states[0], reference.inputs[0])
    plan = law.w.value * law.input_scale  # the deviations the solve planned, node by node [SI]
    return command, plan, state


def _row(reference, time_s):
    return int(round(time_s / reference.spec.dt_s))


def _expected_fallback(reference, plan, time_s, previous_steer, node_s, plan_start_s=0.0):
    """The previous plan's deviation at the node holding `time_s` on this tick's
    reference input, or u0, within the limits.

    `plan` was solved at `plan_start_s` (its first node starts there).
    """
    u0 = reference.inputs[_row(reference, time_s)]
    k = math.floor((time_s - plan_start_s) / node_s + 1e-9)
    wanted = u0 + plan[k] if k < plan.shape[0] else u0.copy()
    step = LIMITS.steer_rate_max_radps * CONTROL_DT
    wanted[0] = np.clip(
        np.clip(wanted[0], previous_steer - step, previous_steer + step), -LIMITS.steer_max_rad, LIMITS.steer_max_rad
    )
    wanted[1] = np.clip(wanted[1], *LIMITS.tau_front_nm)
    wanted[2] = np.clip(wanted[2], *LIMITS.tau_rear_nm)
    return wanted


@pytest.mark.parametrize("failure", ["raises", "infeasible", "late"])
def test_a_failed_or_late_solve_takes_the_shifted_plan_then_the_feed_forward(law, reference, monkeypatch, failure):
    first, plan, state = _first_tick(law, reference)
    assert law.stats.fallbacks == 0 and law.stats.sources == ["solve"]
    if failure == "raises":

        def broken(**_):
            raise cp.error.SolverError("solver crashed")

        monkeypatch.setattr(law.problem, "solve", broken)
    elif failure == "infeasible":
        monkeypatch.setattr(law, "_solve", lambda: cp.INFEASIBLE)
    else:
        original = law._solve

        def slow():
            # the solve ends past the deadline on the law's clock, and too late for the next tick too (> 2 deadlines)
            law.clock.advance(2.5 * law.options.deadline)
            return original()

        monkeypatch.setattr(law, "_solve", slow)
    node_s = law.node_s
    ticks = int(round(1.2 / CONTROL_DT))  # past the 1 s plan: the feed-forward takes over
    previous = float(first[0])
    for tick in range(1, ticks + 1):
        t = tick * CONTROL_DT
        row = _row(reference, t)
        command = law.command(t, state, reference.states[row], reference.inputs[row])  # never raises
        assert np.allclose(command, _expected_fallback(reference, plan, t, previous, node_s), rtol=0, atol=1e-9)
        previous = float(command[0])
    stats = law.stats
    checked = stats.ticks - 1
    assert checked == ticks and stats.fallbacks == checked
    assert (stats.late if failure == "late" else stats.failures) == checked
    assert (stats.failures if failure == "late" else stats.late) == 0
    in_plan = sum(1 for tick in range(1, ticks + 1) if tick * CONTROL_DT < plan.shape[0] * node_s - 1e-9)
    assert 0 < in_plan < ticks  # both fallbacks are reached
    assert stats.sources[1:] == ["plan"] * in_plan + ["feed-forward"] * (ticks - in_plan)


def test_a_solve_late_by_less_than_a_period_serves_the_next_tick(law, reference, monkeypatch):
    # Late (past the deadline) but done within two deadlines: this tick takes the fallback, and the
    # solution, ready before the next tick, is the plan that tick falls back on.
    first, plan, state = _first_tick(law, reference)
    original, plans = law._solve, [plan]  # each solve's planned deviations [SI]
    ticks = 12

    def late():
        law.clock.advance(1.5 * law.options.deadline)
        status = original()
        plans.append(law.w.value * law.input_scale)
        return status

    monkeypatch.setattr(law, "_solve", late)
    previous = float(first[0])
    for tick in range(1, ticks + 1):
        t = tick * CONTROL_DT
        row = _row(reference, t)
        command = law.command(t, state, reference.states[row], reference.inputs[row])
        start = 0.0 if tick == 1 else (tick - 1) * CONTROL_DT  # the previous tick's solve
        expected = _expected_fallback(reference, plans[tick - 1], t, previous, law.node_s, start)
        assert np.allclose(command, expected, rtol=0, atol=1e-9), tick
        previous = float(command[0])
    stats = law.stats
    assert (stats.late, stats.fallbacks, stats.failures) == (ticks, ticks, 0)
    assert stats.sources[1:] == ["plan"] * ticks
    # the plans differ from tick to tick (the check above tells them apart): the error evolves along the reference
    assert not np.allclose(plans[1], plans[-1], rtol=0, atol=1e-6)


@pytest.mark.parametrize("solver", ["CLARABEL", "OSQP"])
def test_the_problem_is_dpp_and_compiled_once(reference, params, solver):
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        law = MpcController(MpcOptions(solver=solver, deadline_s=math.inf)).design(reference, params)
        assert law.problem.is_dcp(dpp=True) and law.problem.is_dpp()
        compiled = law.problem._cache.param_prog  # cvxpy's parametrised program, made at design time
        assert compiled is not None
        state = reference.states[0] + PAPER_CASE_ERROR
        for tick in range(12):
            t = tick * CONTROL_DT
            row = _row(reference, t)
            law.command(t, state, reference.states[row], reference.inputs[row])
        assert law.problem._cache.param_prog is compiled  # never compiled again
    assert not caught, [str(w.message) for w in caught]
    assert law.stats.solves == 12 and law.stats.failures == 0


def test_the_dpp_check_catches_the_quad_form_pitfall():
    # Negative control of the check above: quad_form(x - p, Q) with a Parameter p recompiles every solve.
    x, p = cp.Variable(3), cp.Parameter(3)
    problem = cp.Problem(cp.Minimize(cp.quad_form(x - p, np.eye(3))), [x >= -1, x <= 1])
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        for value in (np.ones(3), -np.ones(3)):
            p.value = value
            problem.solve(solver="OSQP")
    assert any("not DPP" in str(w.message) for w in caught)


def test_the_tunable_keywords_replace_the_options_fields_and_are_checked():
    assert MpcController().options == MpcOptions()  # the shipped controller: the defaults
    tuned = MpcController(tolerance_scale=5.0, rate_weight=0.5)
    assert tuned.options == MpcOptions(tolerance_scale=5.0, rate_weight=0.5)
    for keyword, value in (("tolerance_scale", 0.0), ("rate_weight", -1.0), ("tolerance_scale", math.nan)):
        with pytest.raises(ValueError, match=keyword) as error:
            MpcController(**{keyword: value})
        assert len(str(error.value).splitlines()) == 1
