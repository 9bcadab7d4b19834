"""D-stability LMIs (eq. 22): regional pole placement, infeasibility reported, the paper's polytope."""

import numpy as np
import pytest

from swerve.control.synthesis import SynthesisInfeasible, synthesize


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
