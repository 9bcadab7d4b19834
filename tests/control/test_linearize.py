"""The LFT linearization (eq. 14, 15) against finite differences of the nonlinear model."""

import numpy as np
import pytest

from swerve.control.linearize import linearize, reduce_wheels
from swerve.vehicle import derivatives


@pytest.fixture(scope="module")
def linearization(paper_reference, params):
    return linearize(paper_reference, params, stride=100)


def _finite_difference_jacobians(state, inputs, params):
    a = np.empty((8, 8))
    b = np.empty((8, 3))
    for j, step in enumerate([1e-5, 1e-5, 1e-6, 1e-4, 1e-4, 1e-3, 1e-3, 1e-7]):
        e = np.zeros(8)
        e[j] = step
        a[:, j] = (derivatives(state + e, inputs, params) - derivatives(state - e, inputs, params)) / (2 * step)
    for j, step in enumerate([1e-7, 1e-1, 1e-1]):
        e = np.zeros(3)
        e[j] = step
        b[:, j] = (derivatives(state, inputs + e, params) - derivatives(state, inputs - e, params)) / (2 * step)
    return a, b


def test_exact_sector_closure_is_the_jacobian_of_the_model(linearization, paper_reference, params):
    a_tilde, b_tilde = linearization.exact()
    for k in range(0, linearization.t.size, 7):
        i = int(round(linearization.t[k] / paper_reference.spec.dt_s))
        a_fd, b_fd = _finite_difference_jacobians(paper_reference.states[i], paper_reference.inputs[i], params)
        np.testing.assert_allclose(a_tilde[k], a_fd, rtol=1e-5, atol=1e-5 * np.abs(a_fd).max())
        np.testing.assert_allclose(b_tilde[k], b_fd, rtol=1e-5, atol=1e-5 * np.abs(b_fd).max())


def test_error_kinematics_are_the_exact_linearization(linearization, paper_reference):
    a_tilde, _ = linearization.exact()
    index = np.round(linearization.t / paper_reference.spec.dt_s).astype(int)
    v, u, psi = (paper_reference.states[index, k] for k in (0, 1, 7))
    np.testing.assert_allclose(a_tilde[:, 5, 0], np.cos(psi), atol=1e-8)
    np.testing.assert_allclose(a_tilde[:, 6, 0], np.sin(psi), atol=1e-8)
    np.testing.assert_allclose(a_tilde[:, 6, 1], np.cos(psi), atol=1e-8)
    np.testing.assert_allclose(a_tilde[:, 6, 7], v * np.cos(psi) - u * np.sin(psi), rtol=1e-7)
    np.testing.assert_allclose(a_tilde[:, 5, 7], -v * np.sin(psi) - u * np.cos(psi), atol=1e-6)
    np.testing.assert_allclose(a_tilde[:, 7, 2], 1.0, atol=1e-9)


def test_slopes_are_those_of_the_saturations(linearization, paper_reference, params):
    slopes = linearization.slopes
    assert np.all(slopes > 0.0) and np.all(slopes <= 1.0 + 1e-9)
    index = np.round(linearization.t / paper_reference.spec.dt_s).astype(int)
    # Loads: the smooth clamp w softplus(N/w) - w softplus((N - B)/w), B = mg/2, w = B/100, has
    # the slope s(N/w) - s((N - B)/w) with s the standard logistic 1 / (1 + e^-z).
    bound = params.mass * params.g / 2
    width = bound / 100
    loads = paper_reference.h[index, :2]
    expected = 1 / (1 + np.exp(-loads / width)) - 1 / (1 + np.exp(-(loads - bound) / width))
    np.testing.assert_allclose(slopes[:, :2], expected, rtol=1e-6)
    # Lateral forces (longitudinal ones are ~0 on the reference): the radial saturation
    # b tanh(|F|/b) has slope 1 - tanh^2(|F^|/b) along the force, b = mu N.
    grip = params.mu * paper_reference.sigma[index, :2]
    lateral = np.abs(paper_reference.h[index, 4:6])
    np.testing.assert_allclose(slopes[:, 4:6], 1 - np.tanh(lateral / grip) ** 2, rtol=1e-3, atol=1e-4)


def test_singular_perturbation_on_a_known_system():
    # Slow state s, fast state f: s' = -s + 2 f + u, f' = -100 f + 50 s + 10 u.
    # With f' = 0: f = (50 s + 10 u)/100, so s' = (-1 + 1) s + (1 + 0.2) u.
    a = np.zeros((8, 8))
    b = np.zeros((8, 3))
    a[0, 0], a[0, 3], a[3, 3], a[3, 0] = -1.0, 2.0, -100.0, 50.0
    a[4, 4] = -100.0
    b[0, 0], b[3, 0] = 1.0, 10.0
    a_slow, b_slow = reduce_wheels(a, b)
    assert a_slow[0, 0] == pytest.approx(0.0, abs=1e-12)
    assert b_slow[0, 0] == pytest.approx(1.2, rel=1e-12)
