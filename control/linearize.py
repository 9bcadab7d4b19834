"""Linearization along the reference in the paper's LFT form (eq. 14, 15) and the error states (eq. 16-18).

The error state is dx = [dv, du, dr, d omega_f, d omega_r, x_L, y_L, d psi]
with x_L = x - x0, y_L = y - y0, d psi = psi - psi0 (eq. 16). Its last three
rows are the exact linearization of eq. 2 (docs/model-notes.md M13: the paper drops
the lateral speed; keeping it costs nothing):

    x_L' = cos psi0 dv - sin psi0 du - (v0 sin psi0 + u0 cos psi0) d psi
    y_L' = sin psi0 dv + cos psi0 du + (v0 cos psi0 - u0 sin psi0) d psi
    d psi' = dr

Every partial derivative is a central finite difference of the compiled model
pieces (g, B_sigma, h, sigma of vehicle.dynamics), all smooth along a reference.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from swerve.vehicle import (
    N_INPUTS,
    N_SATURATIONS,
    N_STATES,
    VehicleParams,
    lft_terms,
    saturation_inputs,
    saturations,
)

from .reference import Reference

#: Relative finite-difference steps per state / input / saturation input (their typical sizes).
STATE_STEPS = np.array([1e-4, 1e-4, 1e-5, 1e-3, 1e-3, 1e-3, 1e-3, 1e-6])
INPUT_STEPS = np.array([1e-6, 1e-2, 1e-2])
FORCE_STEP = 1e-2  # [N]

#: Indices of the slow states (wheel spin eliminated) of the reduced model.
SLOW = np.array([0, 1, 2, 5, 6, 7])
FAST = np.array([3, 4])


@dataclasses.dataclass(frozen=True)
class Linearization:
    """LFT matrices of eq. 14 at each sample of a reference, and the derived models.

    Shapes carry a leading time axis of length T.

    Attributes
    ----------
    t : (T,)
    A, B, B_sigma : (T, 8, 8), (T, 8, 3), (T, 8, 6)
    C, D, D_sigma : (T, 6, 8), (T, 6, 3), (T, 6, 6)
    sigma_jacobian : (T, 6, 6)
        d sigma / d h, the exact tangent of the saturations.
    """

    t: np.ndarray
    A: np.ndarray
    B: np.ndarray
    B_sigma: np.ndarray
    C: np.ndarray
    D: np.ndarray
    D_sigma: np.ndarray
    sigma_jacobian: np.ndarray

    @property
    def slopes(self) -> np.ndarray:
        """(T, 6) tangent slope of each saturation on its own input: diag(d sigma / d h)."""
        return np.diagonal(self.sigma_jacobian, axis1=1, axis2=2).copy()

    def paper_slopes(self) -> np.ndarray:
        """The paper's constant K_sigma (section II-D): the midpoint of each slope's range."""
        slopes = self.slopes
        return 0.5 * (slopes.min(axis=0) + slopes.max(axis=0))

    def closed_sector(self, k_sigma) -> tuple[np.ndarray, np.ndarray]:
        """A~(t), B~(t) of eq. 15 for a sector slope matrix: (6,), (6, 6) or (T, 6, 6)."""
        k_sigma = np.asarray(k_sigma, dtype=np.float64)
        if k_sigma.ndim == 1:
            k_sigma = np.diag(k_sigma)
        k_sigma = np.broadcast_to(k_sigma, (self.t.size, N_SATURATIONS, N_SATURATIONS))
        loop = np.linalg.solve(np.eye(N_SATURATIONS) - self.D_sigma @ k_sigma, np.concatenate([self.C, self.D], 2))
        gain = self.B_sigma @ k_sigma
        closed = gain @ loop
        return self.A + closed[:, :, :N_STATES], self.B + closed[:, :, N_STATES:]

    def exact(self) -> tuple[np.ndarray, np.ndarray]:
        """A~(t), B~(t) with the exact saturation tangents: the Jacobians of the nonlinear model."""
        return self.closed_sector(self.sigma_jacobian)


def reduce_wheels(a, b):
    """Eliminate the wheel spin (singular perturbation, omega' = 0) from batches of (A, B).

    Returns the (.., 6, 6), (.., 6, 3) slow model on [dv, du, dr, x_L, y_L, d psi].
    """
    a_ss = a[..., SLOW[:, None], SLOW]
    a_sf = a[..., SLOW[:, None], FAST]
    a_fs = a[..., FAST[:, None], SLOW]
    a_ff = a[..., FAST[:, None], FAST]
    b_s, b_f = a_sf @ np.linalg.solve(a_ff, a_fs), a_sf @ np.linalg.solve(a_ff, b[..., FAST, :])
    return a_ss - b_s, b[..., SLOW, :] - b_f


def _central(function, base, steps, width):
    """Central differences of function(batch) -> (n, width) over each column of `base` (n, m)."""
    n, m = base.shape
    plus = np.repeat(base[:, None, :], m, axis=1)
    minus = plus.copy()
    index = np.arange(m)
    plus[:, index, index] += steps
    minus[:, index, index] -= steps
    diff = function(plus.reshape(n * m, -1)).reshape(n, m, width) - function(minus.reshape(n * m, -1)).reshape(
        n, m, width
    )
    return np.transpose(diff / (2.0 * steps)[None, :, None], (0, 2, 1))


def linearize(reference: Reference, params: VehicleParams, stride: int = 10) -> Linearization:
    """The LFT linearization (eq. 14) of the car `params` at every `stride`-th sample of `reference`.

    The car need not be the one the reference was computed for (a robust
    design linearizes a family of cars along one reference): the loads,
    forces and derivatives at the reference's states and inputs are those of
    `params`.
    """
    index = np.arange(0, reference.t.size, stride)
    x0, u0 = reference.states[index], reference.inputs[index]
    at_reference = lft_terms(x0, u0, params)
    xdot0, sigma0, h0 = at_reference["xdot"], at_reference["sigma"], at_reference["h"]
    n = index.size

    def g_plus_b_sigma0(x, u, sigma):
        terms = lft_terms(x, u, params)
        return terms["g"] + np.einsum("nij,nj->ni", terms["b_sigma"], sigma)

    rep_x = lambda arr: np.repeat(arr, N_STATES, axis=0)  # noqa: E731
    rep_u = lambda arr: np.repeat(arr, N_INPUTS, axis=0)  # noqa: E731
    a = _central(lambda x: g_plus_b_sigma0(x, rep_x(u0), rep_x(sigma0)), x0, STATE_STEPS, N_STATES)
    b = _central(lambda u: g_plus_b_sigma0(rep_u(x0), u, rep_u(sigma0)), u0, INPUT_STEPS, N_STATES)
    b_sigma = at_reference["b_sigma"]

    def h_of(xdot, x, u, sigma):
        return saturation_inputs(xdot, x, u, sigma, params)

    h_xdot = _central(lambda xd: h_of(xd, rep_x(x0), rep_x(u0), rep_x(sigma0)), xdot0, STATE_STEPS, N_SATURATIONS)
    h_x = _central(lambda x: h_of(rep_x(xdot0), x, rep_x(u0), rep_x(sigma0)), x0, STATE_STEPS, N_SATURATIONS)
    h_u = _central(lambda u: h_of(rep_u(xdot0), rep_u(x0), u, rep_u(sigma0)), u0, INPUT_STEPS, N_SATURATIONS)
    rep_s = lambda arr: np.repeat(arr, N_SATURATIONS, axis=0)  # noqa: E731
    force_steps = np.full(N_SATURATIONS, FORCE_STEP)
    h_sigma = _central(lambda s: h_of(rep_s(xdot0), rep_s(x0), rep_s(u0), s), sigma0, force_steps, N_SATURATIONS)
    jacobian = _central(lambda h: saturations(h, params), h0, force_steps, N_SATURATIONS)

    c = h_xdot @ a + h_x
    d = h_xdot @ b + h_u
    d_sigma = h_xdot @ b_sigma + h_sigma
    assert a.shape == (n, N_STATES, N_STATES)
    return Linearization(reference.t[index], a, b, b_sigma, c, d, d_sigma, jacobian)
