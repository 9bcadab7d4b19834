"""Region of attraction: at least the paper's, and the square measure is right."""

import numpy as np
import pytest

from swerve.control.roa import RegionOfAttraction, region_of_attraction


def test_the_paper_region_converges(default_design, params):
    # The paper reports |dv0| <= 0.4, |du0| <= 0.64 m/s; check a lattice over that box.
    roa = region_of_attraction(default_design.reference, default_design.K, params, grid=5, range_mps=0.64)
    inside = np.abs(roa.dv0) <= 0.4 + 1e-9
    assert np.all(roa.converged[inside])


def test_region_reaches_two_metres_per_second(default_design, params):
    # The README's measured claim (+-2 m/s on the 33 x 33 grid), checked on a coarser lattice.
    roa = region_of_attraction(default_design.reference, default_design.K, params, grid=9, range_mps=2.0)
    assert roa.converged.all(), roa.summary()
    assert roa.largest_converged_square_mps == pytest.approx(2.0)


def test_open_loop_region_is_empty_but_for_the_centre(default_design, params):
    roa = region_of_attraction(default_design.reference, np.zeros((3, 8)), params, grid=3, range_mps=1.0)
    assert roa.converged.sum() == 1 and roa.converged[4]


def test_largest_square_on_a_hand_made_grid():
    axis = np.array([-2.0, -1.0, 0.0, 1.0, 2.0])
    dv0, du0 = (a.ravel() for a in np.meshgrid(axis, axis, indexing="ij"))
    converged = np.maximum(np.abs(dv0), np.abs(du0)) <= 1.0
    converged[(dv0 == 2.0) & (du0 == 2.0)] = True  # an island outside does not count
    empty = np.zeros_like(converged)
    roa = RegionOfAttraction(dv0, du0, converged, empty, empty, empty, np.zeros((25, 8)), 6.0, 0.0)
    assert roa.largest_converged_square_mps == 1.0
    assert roa.converged_fraction == pytest.approx(10 / 25)


class _PythonGainController:
    """The default design's gain as a Python law: the point-by-point path of the region study."""

    name = "python-gain"

    def __init__(self, gain):
        self.gain = gain

    def design(self, reference, params):
        from swerve.control.laws import Law

        gain = self.gain

        class PythonGain(Law):
            def command(self, time_s, state, reference_state, reference_input):
                return reference_input + gain @ (state - reference_state)

        return PythonGain()


def test_any_law_gets_the_same_region_point_by_point_as_the_compiled_batch(default_design, params):
    from swerve.control.roa import controller_region_of_attraction, region_of_attraction

    reference, gain = default_design.reference, default_design.K
    compiled = region_of_attraction(reference, gain, params, grid=3, range_mps=4.0, control_dt=1e-2)
    generic = controller_region_of_attraction(
        _PythonGainController(gain), reference, params, params, grid=3, range_mps=4.0, control_dt=1e-2
    )
    np.testing.assert_array_equal(generic.dv0, compiled.dv0)
    np.testing.assert_array_equal(generic.converged, compiled.converged)
    np.testing.assert_allclose(generic.final_error, compiled.final_error, atol=1e-9)
