"""One gate for every controller (control/verify.py `gate`), the friction-aware design family and the LPV options."""

import dataclasses
import json
import types

import numpy as np
import pytest
from scipy.linalg import expm

from swerve.control.controllers.lpv import LpvController
from swerve.control.controllers.lqr import LqrController
from swerve.control.controllers.open_loop import OpenLoopController
from swerve.control.controllers.stanley import StanleyController
from swerve.control.design import DEFAULT_DESIGN, NOMINAL_DESIGN, family_exclusions, plant_family
from swerve.control.linearize import linearize
from swerve.control.polytope import TYPICAL_STATE
from swerve.control.reference import ManeuverSpec, reference_maneuver
from swerve.control.verify import gate, linear_checks

MU_LOW_CORNERS = {
    "mu x0.6, mass x0.8, Izz x0.8",
    "mu x0.6, mass x0.8, Izz x1.2",
    "mu x0.6, mass x1.2, Izz x0.8",
    "mu x0.6, mass x1.2, Izz x1.2",
}


@pytest.fixture(scope="module")
def reference_960(params):
    """The paper's maneuver at the episode's integration step (1/960 s), whose control period 1/120 s it divides."""
    return reference_maneuver(ManeuverSpec(dt_s=1.0 / 960.0), params)


# -- the friction-aware family ---------------------------------------------------------------------------------------


def test_the_family_leaves_out_exactly_the_cars_whose_grip_is_below_the_peak(params):
    g = params.g
    assert [label for label, _ in plant_family(params, DEFAULT_DESIGN)] == [
        label for label, _ in plant_family(params, DEFAULT_DESIGN, None)
    ]
    assert len(plant_family(params, DEFAULT_DESIGN)) == 9 and family_exclusions(params, DEFAULT_DESIGN, None) == []
    # closed form: the corners have mu g = 0.6 g or 1.0 g, so a peak in (0.6 g, 1.0 g] leaves out the four mu x0.6
    # corners and nothing else, a peak up to 0.6 g (equal included: "below" is strict) none
    for peak, left_out in ((0.5 * g, set()), (0.6 * g, set()), (0.61 * g, MU_LOW_CORNERS), (g, MU_LOW_CORNERS)):
        kept = plant_family(params, DEFAULT_DESIGN, peak)
        excluded = family_exclusions(params, DEFAULT_DESIGN, peak)
        assert {e["plant"] for e in excluded} == left_out
        assert len(kept) == 9 - len(left_out) and kept[0] == ("nominal", params)
        assert not {label for label, _ in kept} & left_out
    excluded = family_exclusions(params, DEFAULT_DESIGN, 8.4)
    assert excluded[0]["mu"] == pytest.approx(0.6 * params.mu)
    assert excluded[0]["reason"] == "mu g = 5.89 m/s^2 below the reference's peak 8.40 m/s^2"
    # the nominal car stays, whatever the peak (a reference it cannot follow is the reference's fault)
    assert [label for label, _ in plant_family(params, DEFAULT_DESIGN, 3.0 * g)] == ["nominal"]
    with pytest.raises(ValueError, match="peak_accel_mps2"):
        plant_family(params, DEFAULT_DESIGN, float("nan"))


def test_a_sharp_lane_change_drops_the_low_friction_corners_and_the_paper_case_keeps_all_nine(params, paper_reference):
    sharp = reference_maneuver(ManeuverSpec(period_s=2.2), params)  # the paper's lane change in 2.2 s, not 3 s
    assert 0.6 * params.mu * params.g < sharp.peak_accel_mps2 < params.mu * params.g  # 0.71 g
    excluded = family_exclusions(params, DEFAULT_DESIGN, sharp.peak_accel_mps2)
    assert {e["plant"] for e in excluded} == MU_LOW_CORNERS
    assert paper_reference.peak_accel_mps2 < 0.6 * params.mu * params.g  # 0.42 g
    assert len(plant_family(params, DEFAULT_DESIGN, paper_reference.peak_accel_mps2)) == 9


@pytest.mark.slow
def test_the_design_report_names_the_cars_left_out_and_keeps_them_through_the_cache(params):
    from swerve.control.design import design_on_reference

    sharp = reference_maneuver(ManeuverSpec(period_s=2.2), params)
    # a small family (nominal and mu x0.6) and a coarse, feasibility-only design: only the family matters here
    options = dataclasses.replace(NOMINAL_DESIGN, mu_scale=(0.6, 1.0), stride=50, objective="feasibility")
    expected = family_exclusions(params, options, sharp.peak_accel_mps2)
    assert [e["plant"] for e in expected] == ["mu x0.6"]
    first = design_on_reference(sharp, params, options, check_paper_case=False)  # fresh, or an earlier session's
    cached = design_on_reference(sharp, params, options, check_paper_case=False)
    assert cached.report["from_cache"]
    for design in (first, cached):
        assert design.report["family_excluded"] == expected
        assert design.report["plants"] == ["nominal"]
        assert [car["plant"] for car in design.report["verification"]["cars"]] == ["nominal"]


# -- the gate --------------------------------------------------------------------------------------------------------


def test_the_empirical_linear_check_of_a_static_gain_is_the_exact_one(default_design, params):
    # The exact check holds A~(t) + B~(t) K over each 10 ms sample (stride 10); the runs hold the command over
    # each 1 ms integration step and difference runs from eps = 1e-3 of the typical sizes. Measured: eps 1e-2 to
    # 1e-3 moves the log10 figures by 1e-5 (forward differences: O(eps)), the sampling (stride 1 against 8 of the
    # exact check, control at the step against 1/120 s) by up to 7e-4 at the peak; both agree to 2e-3 in log10,
    # 0.5 % of the norm, against the decades that the thresholds separate (0 and -1.3 against -2.7 here).
    reference = default_design.reference
    lin = linearize(reference, params, stride=default_design.options.stride)
    a, b = lin.exact()
    exact = linear_checks(lin.t, a, b, default_design.K, default_design.options.strip)
    report = gate(LpvController(), reference, params, [("nominal", params)], control_dt=reference.spec.dt_s)
    empirical = report["linear"]
    assert empirical["worst_log10"] == pytest.approx(exact["worst_log10"], abs=2e-3)
    assert empirical["peak_log10"] == pytest.approx(exact["peak_log10"], abs=2e-3)
    assert report["passed"], report["failed"]


def _sampled_data_growth(t, a, b, gains):
    """log10 of the largest singular value of Phi (scaled units) at the end and its peak, for the loop
    x' = A_k x + B_k u with u = K_k x_k held over each sample [t_k, t_k+1) (zero-order hold, exact exponentials)."""
    n, m = b.shape[1:]
    phi, log_scale, peak = np.eye(n), 0.0, 0.0
    for k in range(t.size - 1):
        augmented = np.zeros((n + m, n + m))
        augmented[:n, :n], augmented[:n, n:] = a[k], b[k]
        step = expm(augmented * (t[k + 1] - t[k]))
        closed = step[:n, :n] + step[:n, n:] @ gains[k]
        phi = (closed * TYPICAL_STATE[None, :] / TYPICAL_STATE[:, None]) @ phi
        size = np.linalg.norm(phi, 2)
        log_scale += np.log10(size)
        phi /= size
        peak = max(peak, log_scale)
    return log_scale, peak


def test_the_empirical_linear_check_of_a_time_varying_law_is_the_exact_one(reference_960, params):
    # LQR's gain changes every 1/120 s tick and is evaluated in Python, not compiled. At the gate's 120 Hz its loop
    # is sampled data: A~(t), B~(t) (linearized at the ticks, stride 8) with the command K_k dx(t_k) held over the
    # tick, whose exact transition is the zero-order-hold exponential. Measured: the end agrees to 1e-5 in log10;
    # the peak of the runs is taken at every integration step, inside the ticks too, so it may only be larger,
    # here by 2.5e-3.
    controller = LqrController()
    law = controller.design(reference_960, params)
    lin = linearize(reference_960, params, stride=8)
    a, b = lin.exact()
    worst, peak = _sampled_data_growth(lin.t, a, b, np.array([law.gain_at(t) for t in lin.t]))
    report = gate(controller, reference_960, params, [("nominal", params)])
    assert report["linear"]["worst_log10"] == pytest.approx(worst, abs=1e-3)
    assert peak - 1e-4 <= report["linear"]["peak_log10"] <= peak + 5e-3
    # the verdict is the exact transition's against the threshold of the LPV gain's own check
    bound = report["thresholds"]["worst_direction_max_log10"]
    assert ("nominal: worst_direction_ok" in report["failed"]) == (worst > bound)


def test_open_loop_fails_every_check_of_the_gate(reference_960, params):
    family = plant_family(params, DEFAULT_DESIGN, reference_960.peak_accel_mps2)
    report = gate(OpenLoopController(), reference_960, params, family)
    assert not report["passed"]
    failed = set(report["failed"])
    assert {f"{label}: nonlinear_paper_case" for label, _ in family} <= failed
    assert {"nominal with a 50 ms delay: nonlinear_paper_case", "nominal: worst_direction_ok"} <= failed
    assert report["linear"]["worst_log10"] > 0.0  # the uncorrected errors grow
    json.dumps(report, allow_nan=False)


@pytest.mark.slow
def test_the_lpv_gain_of_the_paper_case_passes_the_gate(reference_960, params):
    family = plant_family(params, DEFAULT_DESIGN, reference_960.peak_accel_mps2)
    exclusions = family_exclusions(params, DEFAULT_DESIGN, reference_960.peak_accel_mps2)
    report = gate(LpvController(), reference_960, params, family, exclusions=exclusions)
    assert report["passed"], report["failed"]
    assert [car["plant"] for car in report["cars"]] == [label for label, _ in family]
    assert report["thresholds"]["worst_direction_max_log10"] == pytest.approx(-0.5 * 6.0 / np.log(10.0))
    assert report["linear"]["worst_log10"] < report["thresholds"]["worst_direction_max_log10"]
    assert report["family_excluded"] == [] and report["settings"]["control_dt_s"] == pytest.approx(1 / 120)
    json.dumps(report, allow_nan=False)


def test_a_law_with_an_integrator_is_gated_afresh_on_every_run(reference_960, params):
    # Stanley's PI integrator: every run designs its own law, so two gates agree to the last bit, and the
    # perturbation runs see the integrator start at zero. Its speed loop never corrects an initial along-track
    # offset (the integral starts at zero), so the worst direction is x_L and it does not decay.
    first = gate(StanleyController(), reference_960, params, [("nominal", params)])
    second = gate(StanleyController(), reference_960, params, [("nominal", params)])
    for report in (first, second):
        report.pop("wall_time_s")
    assert first == second
    assert first["cars"][0]["nonlinear"]["converged"]
    direction = first["linear"]["worst_initial_direction"]
    assert max(direction, key=lambda name: abs(direction[name])) == "x_L"
    assert "nominal: worst_direction_ok" in first["failed"]


def test_the_gate_refuses_bad_arguments(reference_960, params):
    for kwargs, fragment in (
        ({"strip_right": 0.0}, "strip_right"),
        ({"eps": 0.0}, "eps"),
        ({"workers": 0}, "workers"),
    ):
        with pytest.raises(ValueError, match=fragment):
            gate(OpenLoopController(), reference_960, params, [("nominal", params)], **kwargs)
    with pytest.raises(ValueError, match="family"):
        gate(OpenLoopController(), reference_960, params, [])


# -- LpvController's options -----------------------------------------------------------------------------------------


def _unverified(monkeypatch):
    from swerve.control.controllers import lpv

    report = {"verification": {"passed": False, "failed": ["nominal: transient_ok"]}, "cache_key": "design-x"}
    fake = types.SimpleNamespace(verified=False, report=report, K=np.ones((3, 8)))
    monkeypatch.setattr(lpv, "design_on_reference", lambda *args, **kwargs: fake)


def test_an_lpv_gain_that_fails_its_verification_runs_only_when_asked(monkeypatch, paper_reference, params):
    from swerve.control.synthesis import SynthesisInfeasible

    _unverified(monkeypatch)
    with pytest.raises(SynthesisInfeasible, match="transient_ok"):
        LpvController().design(paper_reference, params)
    law = LpvController(require_verified=False).design(paper_reference, params)
    assert law.identity["verification_failed"] == ["nominal: transient_ok"]
    np.testing.assert_array_equal(law.static_gain, np.ones((3, 8)))


def test_the_lpv_strip_edge_and_objective_are_set_or_refused():
    controller = LpvController(strip_right=-0.5, objective="feasibility")
    assert controller.options == dataclasses.replace(DEFAULT_DESIGN, strip=(-40.0, -0.5), objective="feasibility")
    assert LpvController().options is DEFAULT_DESIGN and LpvController().require_verified
    for kwargs, fragment in (
        ({"strip_right": 0.0}, "strip_right"),
        ({"strip_right": -50.0}, "strip_right"),
        ({"strip_right": float("nan")}, "strip_right"),
        ({"objective": "max-gain"}, "objective"),
    ):
        with pytest.raises(ValueError, match=fragment):
            LpvController(**kwargs)
