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


def test_default_design_has_every_vertex_in_the_strip(default_design):
    arrays = default_design.arrays
    assert arrays["A_vertices"].shape[0] == 256
    poles = np.linalg.eigvals(arrays["A_vertices"] + arrays["B_vertices"] @ arrays["K_design"])
    left, right = default_design.options.strip
    assert np.all(poles.real > left) and np.all(poles.real < right)


def test_paper_as_printed_is_reported_infeasible(params):
    # Full model with wheel spin and the strip [-40, -2]: the wheel modes near -400 1/s
    # cannot be pulled into the strip over the whole polytope.
    from swerve.control.design import PAPER_AS_PRINTED, design_controller

    with pytest.raises(SynthesisInfeasible, match=r"infeasible for the strip \[-40, -2\] 1/s over 256 vertices"):
        design_controller(params=params, options=PAPER_AS_PRINTED)
