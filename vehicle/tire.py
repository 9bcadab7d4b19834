"""Tire model: slips (eq. 4), Kissai's combined-slip Dugoff variant (eq. 3, 5, 6),
and the friction-circle saturation (eq. 7) built from the logistic function (eq. 8).

All functions are compiled scalar kernels (numba); they are also callable from
Python on floats. `tire_forces` is the vectorised public entry point.
"""

from __future__ import annotations

import math

import numpy as np

from swerve.vehicle.jit import numba

_TINY_FORCE = 1e-9  # [N] below this a force vector has no direction


@numba.njit(cache=True, error_model="numpy")
def logistic(x, upper, lower):
    """Logistic saturation between `lower` and `upper` (eq. 8, centre corrected).

    The paper prints the centre as (u - l)/2; the function is only centred, with
    unit slope at the centre, for (u + l)/2 (docs/model-notes.md M1). With lower = -upper
    this is upper * tanh(x / upper).
    """
    span = upper - lower
    z = -4.0 / span * (x - 0.5 * (upper + lower))
    if z > 700.0:  # exp overflows: the function is at its lower bound
        return lower
    return span / (1.0 + math.exp(z)) + lower


@numba.njit(cache=True, error_model="numpy")
def logistic_slope(x, upper, lower):
    """d logistic(x, upper, lower) / dx: the tangent slope of the saturation (docs/model-notes.md M12)."""
    span = upper - lower
    z = -4.0 / span * (x - 0.5 * (upper + lower))
    if abs(z) > 700.0:
        return 0.0
    e = math.exp(z)
    return 4.0 * e / (1.0 + e) ** 2


@numba.njit(cache=True, error_model="numpy")
def slips(v, u, r, omega_f, omega_r, delta, lf, lr, wheel_radius, speed_floor):
    """Longitudinal slips and slip angles of eq. 4: (kappa_f, kappa_r, alpha_f, alpha_r).

    kappa > 0 when the wheel drives (docs/model-notes.md M10). The denominators are the
    wheel-heading speeds, held at `speed_floor` when smaller: eq. 4 is singular at
    standstill. Forward driving (v >= 0) is assumed.

    Parameters
    ----------
    v, u : float
        Longitudinal and lateral speed in the body frame [m/s].
    r : float
        Yaw rate [rad/s].
    omega_f, omega_r : float
        Front and rear wheel spin [rad/s].
    delta : float
        Front steering angle [rad].
    lf, lr : float
        Distances from the centre of gravity to the front and rear axles [m].
    wheel_radius : float
        Effective rolling radius r_e [m].
    speed_floor : float
        Smallest denominator [m/s] (`VehicleParams.slip_speed_floor`).

    Returns
    -------
    (kappa_f, kappa_r, alpha_f, alpha_r) : tuple of float
        Slips [-] and slip angles [rad].
    """
    vw_f = v * math.cos(delta) + (u + lf * r) * math.sin(delta)
    den_f = max(abs(vw_f), speed_floor)
    den_r = max(abs(v), speed_floor)
    kappa_f = (omega_f * wheel_radius - vw_f) / den_f
    kappa_r = (omega_r * wheel_radius - v) / den_r
    v_axial = max(v, speed_floor)
    alpha_f = delta - math.atan((u + lf * r) / v_axial)
    alpha_r = -math.atan((u - lr * r) / v_axial)
    return kappa_f, kappa_r, alpha_f, alpha_r


@numba.njit(cache=True, error_model="numpy")
def kissai_stiffnesses(kappa, alpha, load, mu, c_kappa, c_alpha):
    """Combined-slip stiffnesses (c*_kappa, c*_alpha) of eq. 5 with kappa*, alpha* of eq. 6.

    They reduce to (c_kappa, c_alpha) in pure slip and fall as the other slip grows
    (but for Dugoff's 1/(1 - s) factor, which lets c*_alpha exceed c_alpha by a
    fraction of a percent at small braking slip).
    A tire with (practically) no load has no stiffness: the formulas divide by
    grip^2, so grip = mu N below 1e-9 N is treated as zero.
    """
    grip = load * mu
    if grip <= _TINY_FORCE:
        return 0.0, 0.0
    kappa_star = (
        grip * (4.0 * c_kappa + math.sqrt(grip * grip + 8.0 * c_kappa * grip) + grip) / (8.0 * c_kappa * c_kappa)
    )
    alpha_star = grip / (2.0 * c_alpha)
    tan_alpha = math.tan(alpha)
    s_kappa_sq = c_alpha * c_alpha * tan_alpha * tan_alpha + c_kappa * c_kappa * kappa_star * kappa_star
    c_kappa_star = load * c_kappa * mu * (4.0 * math.sqrt(s_kappa_sq) + grip * (kappa_star - 1.0)) / (4.0 * s_kappa_sq)
    s_alpha_sq = alpha_star * alpha_star * c_alpha * c_alpha + c_kappa * c_kappa * kappa * kappa
    # Eq. 5b is Dugoff's reduction written in his slip s, positive when braking (the
    # paper's prose); our kappa is positive when driving (eq. 4), so s = -kappa here
    # (docs/model-notes.md M11, README departure 16).
    braking_slip = -kappa
    c_alpha_star = (
        load * c_alpha * mu * (4.0 * math.sqrt(s_alpha_sq) + grip * (braking_slip - 1.0)) / (4.0 * s_alpha_sq)
    )
    return c_kappa_star, c_alpha_star


@numba.njit(cache=True, error_model="numpy")
def unsaturated_forces(kappa, alpha, load, mu, c_kappa, c_alpha):
    """Forces before saturation, eq. 3: (F^_x, F^_y) = (c*_kappa kappa, c*_alpha alpha) [N].

    For slip `kappa` [-] and slip angle `alpha` [rad] of one tire under normal
    `load` [N], with friction coefficient `mu` and the tire's stiffnesses
    `c_kappa` [N] and `c_alpha` [N/rad] (see `kissai_stiffnesses`).
    """
    ck, ca = kissai_stiffnesses(kappa, alpha, load, mu, c_kappa, c_alpha)
    return ck * kappa, ca * alpha


@numba.njit(cache=True, error_model="numpy")
def friction_circle(fx_hat, fy_hat, bound):
    """Saturate (F^_x, F^_y) = (`fx_hat`, `fy_hat`) [N] into the circle of radius `bound` = mu N [N] (eq. 7).

    Each component goes through the logistic of eq. 8 with bounds
    +-bound |F^_i| / |F^| (docs/model-notes.md M2): a radial saturation,
    F = F^ (bound / |F^|) tanh(|F^| / bound), so |F| < bound and dF/dF^ = I at 0.
    """
    norm = math.sqrt(fx_hat * fx_hat + fy_hat * fy_hat)
    if bound <= 0.0:
        return 0.0, 0.0
    if norm < _TINY_FORCE:
        return fx_hat, fy_hat
    # logistic(F_i, b_i, -b_i) = b_i tanh(F_i / b_i) with b_i = bound |F_i| / norm, which is
    # F_i (bound / norm) tanh(norm / bound) for both components: one tanh instead of two logistics.
    scale = bound / norm * math.tanh(norm / bound)
    return fx_hat * scale, fy_hat * scale


@numba.njit(cache=True, error_model="numpy")
def _tire_forces_kernel(kappa, alpha, load, mu, c_kappa, c_alpha, fx, fy):
    for i in range(kappa.shape[0]):
        fxh, fyh = unsaturated_forces(kappa[i], alpha[i], load[i], mu, c_kappa, c_alpha)
        fx[i], fy[i] = friction_circle(fxh, fyh, mu * load[i])


def tire_forces(kappa, alpha, load, params):
    """Saturated tire forces (F_x, F_y) [N] of one tire for arrays of slips and loads.

    Parameters
    ----------
    kappa : array_like
        Longitudinal slip [-].
    alpha : array_like
        Slip angle [rad].
    load : array_like
        Normal load on the tire [N].
    params : VehicleParams
        Supplies mu, c_kappa, c_alpha.

    Returns
    -------
    (fx, fy) : tuple of ndarray
        Arrays of the broadcast shape of the inputs [N].
    """
    kappa, alpha, load = np.broadcast_arrays(
        np.asarray(kappa, dtype=np.float64), np.asarray(alpha, dtype=np.float64), np.asarray(load, dtype=np.float64)
    )
    shape = kappa.shape
    flat = [np.ascontiguousarray(a).ravel() for a in (kappa, alpha, load)]
    fx = np.empty(flat[0].size)
    fy = np.empty(flat[0].size)
    _tire_forces_kernel(*flat, params.mu, params.c_kappa, params.c_alpha, fx, fy)
    return fx.reshape(shape), fy.reshape(shape)
