"""D-stability LMIs (eq. 22): regional pole placement, infeasibility reported, the paper's polytope,
points accepted by their own residuals."""

import numpy as np
import pytest

from swerve.control import synthesis
from swerve.control.synthesis import (
    MAX_CONDITION,
    RESIDUAL_TOLERANCE,
    STRICTNESS,
    SynthesisInfeasible,
    check_lmis,
    synthesize,
)


def test_strip_places_a_polytope_of_double_integrators():
    # x'' = k u with an uncertain gain k in [0.5, 2]: two vertices.
    a = np.array([[[0.0, 1.0], [0.0, 0.0]]] * 2)
    b = np.array([[[0.0], [0.5]], [[0.0], [2.0]]])
    result = synthesize(a, b, (-10.0, -1.0), np.ones(2), np.ones(1))
    for gain_k in np.linspace(0.5, 2.0, 7):  # the whole segment, not only the vertices
        closed = np.array([[0.0, 1.0], [0.0, 0.0]]) + np.array([[0.0], [gain_k]]) @ result.K
        real = np.linalg.eigvals(closed).real
        assert np.all(real < -1.0) and np.all(real > -10.0)


def test_an_uncontrollable_unstable_mode_is_reported_infeasible():
    a = np.array([[[1.0, 0.0], [0.0, -3.0]]])
    b = np.array([[[0.0], [1.0]]])
    with pytest.raises(SynthesisInfeasible, match=r"strip \[-40, -2\] 1/s over 1 vertices"):
        synthesize(a, b, (-40.0, -2.0), np.ones(2), np.ones(1))


def test_bad_strip_is_a_value_error():
    with pytest.raises(ValueError, match="a < b < 0"):
        synthesize(np.zeros((1, 1, 1)), np.ones((1, 1, 1)), (-1.0, -2.0), np.ones(1), np.ones(1))


def _strip_poles_of_convex_combinations(a_vertices, b_vertices, gain, samples_per_alpha=100, seed=20240611):
    """Real parts of the poles of A(w) + B(w) K for Dirichlet-random convex weights w over the vertices.

    alpha = 1 samples the bulk of the polytope (weights ~ 1/256 each), alpha = 0.1 and 0.02 put most of
    the weight on a few vertices, i.e. near the faces and edges, where a gain checked only at the
    vertices is most likely to fail.
    """
    rng = np.random.default_rng(seed)
    count = a_vertices.shape[0]
    weights = np.concatenate(
        [rng.dirichlet(np.full(count, alpha), size=samples_per_alpha) for alpha in (1.0, 0.1, 0.02)]
    )
    a = np.einsum("sv,vij->sij", weights, a_vertices)
    b = np.einsum("sv,vij->sij", weights, b_vertices)
    return np.linalg.eigvals(a + b @ gain).real


def test_default_design_places_the_whole_polytope_in_the_strip(default_design):
    # The LMIs hold at every vertex with one common Q and R, and they are affine in (A_i, B_i); so they
    # hold for any convex combination of the vertices, whose poles then lie in the strip too. The
    # design code checks only the vertices; this checks the interior.
    arrays = default_design.arrays
    assert arrays["A_vertices"].shape[0] == 256
    real = _strip_poles_of_convex_combinations(arrays["A_vertices"], arrays["B_vertices"], arrays["K_design"])
    assert real.shape[0] == 300
    left, right = default_design.options.strip
    assert np.all(real > left) and np.all(real < right), (real.min(), real.max())


def test_the_polytope_covers_the_kinematics_of_the_reference(default_design):
    # Rows x_L', y_L', dpsi' of the design model are the exact linearization of eq. 2, known in closed
    # form from the reference (and untouched by the saturations or the wheel-spin reduction). Each entry
    # the polytope lets vary must cover its values along the reference; each one it fixes is their mean.
    arrays, reference = default_design.arrays, default_design.reference
    names = default_design.report["design_states"]
    index = np.round(arrays["t"] / reference.spec.dt_s).astype(int)
    v, lateral, psi = (reference.states[index, k] for k in (0, 1, 7))
    c, s = np.cos(psi), np.sin(psi)
    rows = {
        "x_L": {"dv": c, "du": -s, "dpsi": -(v * s + lateral * c)},
        "y_L": {"dv": s, "du": c, "dpsi": v * c - lateral * s},
        "dpsi": {"dr": np.ones_like(psi)},
    }
    # The polytope's entries are central differences of the model (steps 1e-4 m/s, 1e-6 rad): their
    # round-off is about eps |y_L'| / step < 2e-16 * 20 / 1e-6 = 4e-9 (the truncation error is smaller).
    tolerance = 1e-8
    a_vertices = arrays["A_vertices"]
    varied = 0
    for row, entries in rows.items():
        i = names.index(row)
        for column, exact in entries.items():
            j = names.index(column)
            low, high = a_vertices[:, i, j].min(), a_vertices[:, i, j].max()
            if high > low:
                varied += 1
                assert low - tolerance <= exact.min() and exact.max() <= high + tolerance, (row, column)
            else:
                assert low == pytest.approx(exact.mean(), abs=tolerance), (row, column)
        others = [names.index(n) for n in names if n not in entries]
        assert np.all(a_vertices[:, i, others] == 0.0)
        assert np.all(arrays["B_vertices"][:, i] == 0.0)
    assert varied >= 2  # the paper's two kinematic parameters, y_L'/dv and y_L'/dpsi, at least


@pytest.mark.slow
def test_paper_as_printed_is_reported_infeasible(params):
    # Full model with wheel spin and the strip [-40, -2]: the wheel modes near -400 1/s
    # cannot be pulled into the strip over the whole polytope.
    from swerve.control.design import PAPER_AS_PRINTED, design_controller

    with pytest.raises(SynthesisInfeasible, match=r"infeasible for the strip \[-40, -2\] 1/s over 256 vertices"):
        design_controller(params=params, options=PAPER_AS_PRINTED)


# --- Points accepted by their residuals (`check_lmis`) ----------------------------------------------------
#
# A hand-made point with Q = I, B = I and symmetric closed loops S_i = A_i + K: He((A_i + K) Q) = 2 S_i, so
# the right-edge matrix is 2 (S_i - b I) and the left-edge one 2 (S_i - a I), whose eigenvalues are known
# in closed form. Vertex 1 is p I, vertex 2 [[p, c], [c, p]] (eigenvalues p +- c).

STRIP = (-10.0, -1.0)


def _hand_made(p, c):
    a = np.array([np.zeros((2, 2)), [[0.0, c], [c, 0.0]]])
    return a, np.array([np.eye(2)] * 2), p * np.eye(2)


def test_the_residual_check_accepts_a_point_whose_lmis_hold():
    a, b, k = _hand_made(-3.0, 1.0)
    measured = check_lmis(a, b, STRIP, np.eye(2), k)
    assert measured.right_max == pytest.approx(2.0 * (-3.0 + 1.0 - STRIP[1]))  # -2
    assert measured.left_min == pytest.approx(2.0 * (-3.0 - 1.0 - STRIP[0]))  # 12
    assert measured.q_min == 1.0 and measured.q_condition == 1.0
    assert measured.holds and measured.violations == []


@pytest.mark.parametrize(("shift", "holds"), [(-1e-6, True), (1e-6, False)])
def test_a_pole_inside_the_strip_but_past_the_strictness_margin_is_refused(shift, holds):
    # The largest pole p + c = b - STRICTNESS / 2 + shift: inside the strip either way, but the right-edge
    # LMI's eigenvalue 2 (p + c - b) = -STRICTNESS + 2 shift misses its bound by 2e-6 (200 times the
    # tolerance) when shift > 0.
    p = -3.0
    a, b, k = _hand_made(p, STRIP[1] - STRICTNESS / 2 + shift - p)
    measured = check_lmis(a, b, STRIP, np.eye(2), k)
    assert measured.right_max == pytest.approx(-STRICTNESS + 2.0 * shift, abs=1e-12)
    assert measured.holds is holds
    if not holds:
        assert measured.violations == [f"right edge {measured.right_max:.6g} > -{STRICTNESS:g}"]


def test_a_pole_past_the_left_edge_is_refused():
    a, b, k = _hand_made(-9.0, 2.0)  # poles -7 and -11 < a = -10
    measured = check_lmis(a, b, STRIP, np.eye(2), k)
    assert measured.left_min == pytest.approx(2.0 * (-11.0 - STRIP[0]))
    assert [v.split()[0] for v in measured.violations] == ["left"]


def test_q_below_the_identity_or_ill_conditioned_is_refused():
    a, b, k = _hand_made(-3.0, 0.0)  # closed loops -3 I: 2 (-3 - b) Q < 0 < 2 (-3 - a) Q for any Q > 0
    below = check_lmis(a, b, STRIP, np.diag([1.0 - 100 * RESIDUAL_TOLERANCE, 2.0]), k)
    assert [v.split()[2] for v in below.violations] == ["Q"] and below.q_min == pytest.approx(1.0 - 1e-6)
    within = check_lmis(a, b, STRIP, np.diag([1.0 - 0.5 * RESIDUAL_TOLERANCE, 2.0]), k)
    assert within.holds  # short of Q >= I by less than the solver's promise
    stretched = check_lmis(a, b, STRIP, np.diag([1.0, 10.0 * MAX_CONDITION]), k)
    assert stretched.q_condition == pytest.approx(10.0 * MAX_CONDITION)
    assert [v.split()[0] for v in stretched.violations] == ["cond"]


def test_a_non_finite_point_is_refused():
    a, b, k = _hand_made(-3.0, 0.0)
    measured = check_lmis(a, b, STRIP, np.full((2, 2), np.nan), k)
    assert not measured.holds and len(measured.violations) == 4
    assert set(measured.as_dict().values()) == {None, RESIDUAL_TOLERANCE, False}


# The flow of `synthesize` on the double integrator of the first test, with the solver's status (and point)
# replaced through its seam `_solve`: the real solver runs, then reports "optimal_inaccurate", as CLARABEL's
# "AlmostSolved" does for the iso3888-1 dry-road design.

DOUBLE_A = np.array([[[0.0, 1.0], [0.0, 0.0]]] * 2)
DOUBLE_B = np.array([[[0.0], [0.5]], [[0.0], [2.0]]])
# A gain with poles -0.99 and -5 at the vertex k = 2 (s^2 + 5.99 s + 4.95): right of the edge b = -1, so no
# Q > 0 satisfies He((A + B K) Q) - 2 b Q < 0 (Lyapunov: that inequality puts every pole left of b).
PAST_THE_EDGE = np.array([[-4.95 / 2.0, -5.99 / 2.0]])


def _inaccurate(monkeypatch, perturb_attempts=()):
    """Make `synthesize` see "optimal_inaccurate" on every attempt; on the attempts numbered in
    `perturb_attempts` its R is replaced by PAST_THE_EDGE Q. Returns the list of attempts made."""
    real, made = synthesis._solve, []

    def solve(problem, solver, settings):
        real(problem, solver, settings)
        if len(made) in perturb_attempts:
            q, r = (next(v for v in problem.variables() if v.shape == shape) for shape in ((2, 2), (1, 2)))
            r.value = PAST_THE_EDGE @ q.value
        made.append(solver)
        return "optimal_inaccurate"

    monkeypatch.setattr(synthesis, "_solve", solve)
    return made


def _poles(gain):
    return np.linalg.eigvals(DOUBLE_A + DOUBLE_B @ gain).real


def test_an_inaccurate_status_whose_point_holds_is_accepted_and_recorded(monkeypatch):
    made = _inaccurate(monkeypatch)
    result = synthesize(DOUBLE_A, DOUBLE_B, STRIP, np.ones(2), np.ones(1))
    assert made == ["CLARABEL"]  # accepted at once, not re-solved
    assert (result.status, result.acceptance) == ("optimal_inaccurate", "residuals")
    residuals = result.residuals
    assert residuals["holds"] and residuals["status"] == "optimal_inaccurate"
    assert residuals["right_max"] <= -STRICTNESS + RESIDUAL_TOLERANCE and residuals["q_min"] >= 1 - RESIDUAL_TOLERANCE
    assert [attempt["status"] for attempt in residuals["attempts"]] == ["optimal_inaccurate"]
    real = _poles(result.K)  # what the LMIs certify, seen independently: every vertex pole in the strip
    assert np.all(real < STRIP[1]) and np.all(real > STRIP[0])


def test_an_inaccurate_point_that_violates_an_lmi_is_refused_with_its_margins(monkeypatch):
    assert _poles(PAST_THE_EDGE).max() > STRIP[1]  # the perturbation does cross the edge
    attempts = synthesis.ATTEMPTS["CLARABEL"]
    made = _inaccurate(monkeypatch, perturb_attempts=range(len(attempts)))
    with pytest.raises(SynthesisInfeasible) as raised:
        synthesize(DOUBLE_A, DOUBLE_B, STRIP, np.ones(2), np.ones(1))
    assert made == [solver for solver, *_ in attempts]  # every attempt tried before refusing
    message = str(raised.value)
    assert "\n" not in message
    assert "optimal_inaccurate for the strip [-10, -1] 1/s over 2 vertices and its point fails its LMIs" in message
    right = float(message.split("right edge max eig ")[1].split()[0])
    assert right > -STRICTNESS + RESIDUAL_TOLERANCE
    assert f"after {len(attempts)} attempts" in message


def test_a_later_attempt_is_used_when_the_first_point_fails(monkeypatch):
    made = _inaccurate(monkeypatch, perturb_attempts=(0,))
    result = synthesize(DOUBLE_A, DOUBLE_B, STRIP, np.ones(2), np.ones(1))
    assert made == [solver for solver, *_ in synthesis.ATTEMPTS["CLARABEL"][:2]]
    assert result.acceptance == "residuals" and result.residuals["settings"] == synthesis.ATTEMPTS["CLARABEL"][1][1]
    first, second = result.residuals["attempts"]
    assert not first["residuals"]["holds"] and second["residuals"]["holds"]
    real = _poles(result.K)
    assert np.all(real < STRIP[1]) and np.all(real > STRIP[0])


def test_clarabel_almost_solved_is_accepted_by_its_residuals(monkeypatch):
    # No seam: tolerances CLARABEL cannot reach make it stop "AlmostSolved" (cvxpy's optimal_inaccurate) at
    # a point that is in fact fine, the iso3888-1 situation in miniature.
    tight = {"tol_gap_abs": 1e-12, "tol_gap_rel": 1e-12, "tol_feas": 1e-12}
    monkeypatch.setitem(synthesis.ATTEMPTS, "CLARABEL", (("CLARABEL", tight, 0.0),))
    result = synthesize(DOUBLE_A, DOUBLE_B, STRIP, np.ones(2), np.ones(1))
    assert (result.status, result.acceptance) == ("optimal_inaccurate", "residuals")
    real = _poles(result.K)
    assert np.all(real < STRIP[1]) and np.all(real > STRIP[0])


def test_an_optimal_solution_is_used_as_it_is_and_its_residuals_recorded():
    result = synthesize(DOUBLE_A, DOUBLE_B, STRIP, np.ones(2), np.ones(1))
    assert (result.status, result.acceptance) == ("optimal", "optimal")
    assert result.residuals["holds"] and len(result.residuals["attempts"]) == 1
