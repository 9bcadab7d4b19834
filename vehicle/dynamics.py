"""Equations of motion of the nonlinear bicycle model (eq. 1, 2) and their LFT form (eq. 11-13).

State  x = [v, u, r, omega_f, omega_r, x, y, psi]  (m/s, m/s, rad/s, rad/s, rad/s, m, m, rad)
Input  u = [delta_f, tau_f, tau_r]                  (rad, N m per axle, N m per axle)

v and u are the longitudinal and lateral speeds in the body frame, (x, y, psi)
the pose in an inertial frame with y to the left of x and psi counter-clockwise.

The model is implicit (the loads depend on the acceleration, eq. 9). In the
paper's LFT form (eq. 11)

    x' = g(x, u) + B_sigma(x, u) sigma(h),   h = h(x', x, u, sigma)   (eq. 12, 13)

with h = [N^_f, N^_r, F^_xf, F^_xr, F^_yf, F^_yr] the unsaturated loads and forces
and sigma(h) their saturations. B_sigma depends on x only through the
rolling-resistance switch tanh(v / v_s), equal to 1 above walking pace. A braking
(negative) torque acts against the wheel's spin (`wheel_torque`), identical to the
paper's signed torque while the wheel rolls.

The loop is closed by a scalar equation in the body acceleration a_x = v' - r u
(docs/model-notes.md M6): given a_x the loads follow in closed form (vehicle.loads), then
the forces, then a new a_x. The fixed point contracts by about (h / L)|dF_xr/dN - dF_xf/dN|,
below 0.5 for mu <= 1 but up to 0.83 at mu = 2; the loop takes plain passes, then secant
steps, and stops when |a_x change| < 1e-10 m/s^2, along a smooth reference after 1-3
passes warm-started and 2-4 cold (more in hard closed-loop transients); at most 60 are made.
"""

from __future__ import annotations

import math

import numpy as np

from swerve.vehicle.jit import numba

from .loads import saturated_load, unsaturated_loads
from .state import INPUT_NAMES, N_INPUTS, N_STATES, STATE_NAMES  # noqa: F401 (re-exported)
from .tire import friction_circle, slips, unsaturated_forces

SATURATION_NAMES = ("N_f", "N_r", "F_xf", "F_xr", "F_yf", "F_yr")
N_SATURATIONS = len(SATURATION_NAMES)

# Indices into VehicleParams.kernel_array (order of params.KERNEL_FIELDS).
_M, _IZZ, _LF, _LR, _H, _RE, _IW, _CK, _CA, _MU, _FR, _CDA, _RHO, _G, _VFLOOR, _VROLL, _WLOCK = range(17)

AX_TOLERANCE = 1e-10  # [m/s^2]
AX_MAX_ITERATIONS = 60
PLAIN_PASSES = 8  # fixed-point passes before the loop turns to secant steps (`_evaluate`)


@numba.njit(cache=True, error_model="numpy")
def _aero_drag(v, p):
    return 0.5 * p[_RHO] * p[_CDA] * v * abs(v)


@numba.njit(cache=True, error_model="numpy")
def _rolling_switch(v, p):
    return math.tanh(v / p[_VROLL])


@numba.njit(cache=True, error_model="numpy")
def wheel_torque(tau, omega, p):
    """The torque reaching the wheel [N m]: drive as commanded, braking only against the spin.

    `tau` is the axle's command [N m] (negative brakes), `omega` the wheel's spin
    [rad/s]; a brake torque is scaled by tanh(omega / brake_lock_speed)
    (docs/model-notes.md M18).
    """
    if tau >= 0.0:
        return tau
    return tau * math.tanh(omega / p[_WLOCK])


@numba.njit(cache=True, error_model="numpy")
def _unsaturated(ax, x, u, p, sigma_nf, sigma_nr, use_sigma, h):
    """h of eq. 13 given the body acceleration; tire forces use the saturated loads.

    When `use_sigma` is False the saturated loads are computed from h_1, h_2;
    otherwise the given (sigma_nf, sigma_nr) are used (the LFT's explicit sigma input).
    """
    v, lat, r, om_f, om_r = x[0], x[1], x[2], x[3], x[4]
    delta = u[0]
    h[0], h[1] = unsaturated_loads(
        ax, _aero_drag(v, p), delta, _rolling_switch(v, p), p[_M], p[_G], p[_LF], p[_LR], p[_H], p[_RE], p[_FR]
    )
    if not use_sigma:
        bound = 0.5 * p[_M] * p[_G]
        sigma_nf = saturated_load(h[0], bound)
        sigma_nr = saturated_load(h[1], bound)
    kf, kr, af, ar = slips(v, lat, r, om_f, om_r, delta, p[_LF], p[_LR], p[_RE], p[_VFLOOR])
    h[2], h[4] = unsaturated_forces(kf, af, sigma_nf, p[_MU], p[_CK], p[_CA])
    h[3], h[5] = unsaturated_forces(kr, ar, sigma_nr, p[_MU], p[_CK], p[_CA])
    return sigma_nf, sigma_nr


@numba.njit(cache=True, error_model="numpy")
def _saturate(h, p, sigma):
    """sigma(h) of eq. 12: smoothly clamped loads, friction-circle forces."""
    bound = 0.5 * p[_M] * p[_G]
    sigma[0] = saturated_load(h[0], bound)
    sigma[1] = saturated_load(h[1], bound)
    sigma[2], sigma[4] = friction_circle(h[2], h[4], p[_MU] * sigma[0])
    sigma[3], sigma[5] = friction_circle(h[3], h[5], p[_MU] * sigma[1])


@numba.njit(cache=True, error_model="numpy")
def _assemble(x, u, sigma, p, xdot):
    """x' = g(x, u) + B_sigma(x, u) sigma: eq. 1 (per tire, hence the 2s) and eq. 2."""
    v, lat, r, psi = x[0], x[1], x[2], x[7]
    delta, tau_f, tau_r = u[0], u[1], u[2]
    n_f, n_r, fx_f, fx_r, fy_f, fy_r = sigma[0], sigma[1], sigma[2], sigma[3], sigma[4], sigma[5]
    cd, sd = math.cos(delta), math.sin(delta)
    switch = _rolling_switch(v, p)
    roll_f = p[_FR] * switch * n_f
    roll_r = p[_FR] * switch * n_r
    front_x = fx_f * cd - fy_f * sd - roll_f * cd  # F_xxf - F_xyf - R_xxf
    front_y = fx_f * sd + fy_f * cd - roll_f * sd  # F_yxf + F_yyf - R_yxf
    xdot[0] = r * lat + (2.0 * (front_x + fx_r - roll_r) - _aero_drag(v, p)) / p[_M]
    xdot[1] = -r * v + 2.0 * (front_y + fy_r) / p[_M]
    xdot[2] = 2.0 * (front_y * p[_LF] - fy_r * p[_LR]) / p[_IZZ]
    xdot[3] = (wheel_torque(tau_f, x[3], p) - 2.0 * fx_f * p[_RE]) / p[_IW]
    xdot[4] = (wheel_torque(tau_r, x[4], p) - 2.0 * fx_r * p[_RE]) / p[_IW]
    cp, sp = math.cos(psi), math.sin(psi)
    xdot[5] = v * cp - lat * sp
    xdot[6] = lat * cp + v * sp
    xdot[7] = r


@numba.njit(cache=True, error_model="numpy")
def _pass(ax, x, u, p, xdot, h, sigma):
    """One pass of the loop: the loads at `ax`, the forces, x'; returns the a_x that x' implies."""
    sigma[0], sigma[1] = _unsaturated(ax, x, u, p, 0.0, 0.0, False, h)
    # sigma(h) of eq. 12 with the loads just saturated (as `_saturate`, without redoing them)
    sigma[2], sigma[4] = friction_circle(h[2], h[4], p[_MU] * sigma[0])
    sigma[3], sigma[5] = friction_circle(h[3], h[5], p[_MU] * sigma[1])
    _assemble(x, u, sigma, p, xdot)
    return xdot[0] - x[2] * x[1]


@numba.njit(cache=True, error_model="numpy")
def _secant(x, u, p, ax, previous, previous_residual, passes, xdot, h, sigma):
    """Secant steps on F(a) - a from two points, after `passes` plain passes (`_evaluate`)."""
    for iteration in range(passes + 1, AX_MAX_ITERATIONS + 1):
        implied = _pass(ax, x, u, p, xdot, h, sigma)
        residual = implied - ax
        if abs(residual) < AX_TOLERANCE:
            return implied, iteration
        slope = (residual - previous_residual) / (ax - previous) if ax != previous else 0.0
        previous, previous_residual = ax, residual
        ax = ax - residual / slope if abs(slope) > 1e-6 else implied
    return ax, AX_MAX_ITERATIONS + 1


@numba.njit(cache=True, error_model="numpy")
def _evaluate(x, u, p, ax_guess, xdot, h, sigma):
    """Solve the algebraic loop a_x = F(a_x) and write x', h, sigma. Returns (a_x, iterations).

    Up to PLAIN_PASSES fixed-point passes, then secant steps on F(a) - a: the
    plain iteration contracts by about (h / L)|dF_xr/dN - dF_xf/dN|, tiny on a
    smooth run (1-3 passes) but close to 1 with mu near 2 and both wheels at
    their grip (one spinning, one locked), where the secant still converges in
    a few steps (docs/model-notes.md M6). iterations == AX_MAX_ITERATIONS + 1
    flags a loop that did not converge.
    """
    ax = ax_guess
    for iteration in range(1, PLAIN_PASSES + 1):
        # `_pass`, written out: calling it here made a 6 s run 20 % slower (9.6 -> 12 ms, measured)
        sigma[0], sigma[1] = _unsaturated(ax, x, u, p, 0.0, 0.0, False, h)
        sigma[2], sigma[4] = friction_circle(h[2], h[4], p[_MU] * sigma[0])
        sigma[3], sigma[5] = friction_circle(h[3], h[5], p[_MU] * sigma[1])
        _assemble(x, u, sigma, p, xdot)
        ax_new = xdot[0] - x[2] * x[1]
        if abs(ax_new - ax) < AX_TOLERANCE:
            return ax_new, iteration
        if iteration == PLAIN_PASSES:
            return _secant(x, u, p, ax_new, ax, ax_new - ax, PLAIN_PASSES, xdot, h, sigma)
        ax = ax_new
    return ax, AX_MAX_ITERATIONS + 1


@numba.njit(cache=True, error_model="numpy")
def _derivatives_batch(states, inputs, p, out, ax_out, iterations_out, h_out, sigma_out):
    """x' of each row into `out`, with its a_x, iterations and the saturation inputs h and saturations sigma."""
    for i in range(states.shape[0]):
        ax_out[i], iterations_out[i] = _evaluate(states[i], inputs[i], p, 0.0, out[i], h_out[i], sigma_out[i])


@numba.njit(cache=True, error_model="numpy")
def _lft_batch(states, inputs, p, xdot, h, sigma, g, b_sigma):
    unit = np.zeros(N_SATURATIONS)
    for i in range(states.shape[0]):
        _evaluate(states[i], inputs[i], p, 0.0, xdot[i], h[i], sigma[i])
        unit[:] = 0.0
        _assemble(states[i], inputs[i], unit, p, g[i])
        column = np.empty(N_STATES)
        for j in range(N_SATURATIONS):
            unit[:] = 0.0
            unit[j] = 1.0
            _assemble(states[i], inputs[i], unit, p, column)
            for k in range(N_STATES):
                b_sigma[i, k, j] = column[k] - g[i, k]  # exact: x' is affine in sigma


def free_rolling_state(speed_mps: float, params, y_m: float = 0.0) -> np.ndarray:
    """Straight driving at `speed_mps` [m/s] along y = `y_m` with the wheels rolling freely (zero slip)."""
    omega = speed_mps / params.wheel_radius
    return np.array([speed_mps, 0.0, 0.0, omega, omega, 0.0, y_m, 0.0])


def _as_batch(array, width, name):
    """(batch, single) for an input of shape (width,) or (N, width); rejects anything else."""
    array = np.asarray(array, dtype=np.float64)
    if array.ndim == 1 and array.shape[0] == width:
        return np.ascontiguousarray(array[None, :]), True
    if array.ndim == 2 and array.shape[1] == width:
        return np.ascontiguousarray(array), False
    raise ValueError(f"{name} must have shape ({width},) or (N, {width}), got {array.shape}")


def check_state_input(state, inputs):
    """Validate and broadcast a state and an input to batches (N, 8), (N, 3).

    Returns (states, inputs, single) where single tells that both were 1-D.
    Raises ValueError naming the argument for a wrong shape or a non-finite value.
    """
    states, single_state = _as_batch(state, N_STATES, "state")
    ins, single_input = _as_batch(inputs, N_INPUTS, "inputs")
    if states.shape[0] != ins.shape[0]:
        if ins.shape[0] == 1:
            ins = np.ascontiguousarray(np.broadcast_to(ins, (states.shape[0], N_INPUTS)))
        elif states.shape[0] == 1:
            states = np.ascontiguousarray(np.broadcast_to(states, (ins.shape[0], N_STATES)))
        else:
            raise ValueError(f"state batch of {states.shape[0]} does not match inputs batch of {ins.shape[0]}")
    for name, array in (("state", states), ("inputs", ins)):
        if not np.all(np.isfinite(array)):
            raise ValueError(f"{name} contains NaN or inf")
    return states, ins, single_state and single_input


def derivatives(state, inputs, params, return_saturations=False, check_convergence=True):
    """Time derivative of the state, eq. 1 and 2, with the algebraic loop of eq. 9 solved.

    Parameters
    ----------
    state : array_like, shape (8,) or (N, 8)
        [v, u, r, omega_f, omega_r, x, y, psi] in SI units and radians.
    inputs : array_like, shape (3,) or (N, 3)
        [delta_f (rad), tau_f (N m per axle), tau_r (N m per axle)].
    params : VehicleParams
    return_saturations : bool
        Also return the saturation inputs h and their saturations sigma (6,) or
        (N, 6), as `lft_terms` gives them (the same `_evaluate`, the same numbers), without its kernel: the
        library's model probe and the references need no other, and a fresh machine's first run compiles one
        kernel of the model fewer.
    check_convergence : bool
        False: a row whose algebraic loop did not converge keeps its last iterate, as in `lft_terms`, instead
        of the RuntimeError.

    Returns
    -------
    ndarray, shape (8,) or (N, 8)
        dx/dt, in the shape of `state` (a batch if either argument is one);
        with `return_saturations`, (dx/dt, h, sigma).

    Raises
    ------
    ValueError
        Wrong shapes, NaN or inf in the arguments.
    RuntimeError
        The algebraic loop did not converge (outside the model's validity), unless `check_convergence` is False.
    """
    states, ins, single = check_state_input(state, inputs)
    out = np.empty_like(states)
    ax = np.empty(states.shape[0])
    iterations = np.empty(states.shape[0], dtype=np.int64)
    h, sigma = np.empty((states.shape[0], N_SATURATIONS)), np.empty((states.shape[0], N_SATURATIONS))
    _derivatives_batch(states, ins, params.kernel_array, out, ax, iterations, h, sigma)
    if check_convergence and np.any(iterations > AX_MAX_ITERATIONS):
        raise RuntimeError("the load-transfer fixed point did not converge for some states")
    if return_saturations:
        return (out[0], h[0], sigma[0]) if single else (out, h, sigma)
    return out[0] if single else out


def lft_terms(state, inputs, params):
    """The model in the LFT form of eq. 11-13 at given states and inputs.

    Parameters
    ----------
    state : array_like, shape (8,) or (N, 8)
        [v, u, r, omega_f, omega_r, x, y, psi] in SI units and radians.
    inputs : array_like, shape (3,) or (N, 3)
        [delta_f (rad), tau_f (N m per axle), tau_r (N m per axle)].
    params : VehicleParams

    Returns
    -------
    dict of ndarray (leading batch axis dropped for 1-D arguments)
        ``xdot`` (8,), ``h`` (6,) saturation inputs [N^_f, N^_r, F^_xf, F^_xr, F^_yf, F^_yr],
        ``sigma`` (6,) their saturations, ``g`` (8,) and ``b_sigma`` (8, 6) with
        xdot = g + b_sigma @ sigma exactly.
    """
    states, ins, single = check_state_input(state, inputs)
    n = states.shape[0]
    result = {
        "xdot": np.empty((n, N_STATES)),
        "h": np.empty((n, N_SATURATIONS)),
        "sigma": np.empty((n, N_SATURATIONS)),
        "g": np.empty((n, N_STATES)),
        "b_sigma": np.empty((n, N_STATES, N_SATURATIONS)),
    }
    _lft_batch(states, ins, params.kernel_array, *result.values())
    return {k: v[0] for k, v in result.items()} if single else result


@numba.njit(cache=True, error_model="numpy")
def _h_explicit_batch(xdot, states, inputs, sigma, p, h):
    for i in range(states.shape[0]):
        ax = xdot[i, 0] - states[i, 2] * states[i, 1]
        _unsaturated(ax, states[i], inputs[i], p, sigma[i, 0], sigma[i, 1], True, h[i])


@numba.njit(cache=True, error_model="numpy")
def _sigma_batch(h, p, sigma):
    for i in range(h.shape[0]):
        _saturate(h[i], p, sigma[i])


def saturation_inputs(xdot, state, inputs, sigma, params):
    """h(x', x, u, sigma) of eq. 13 with sigma an explicit argument (for linearization).

    All arguments are batches: xdot (N, 8), state (N, 8), inputs (N, 3), sigma (N, 6).
    Returns h of shape (N, 6).
    """
    arrays = [np.ascontiguousarray(a, dtype=np.float64) for a in (xdot, state, inputs, sigma)]
    h = np.empty((arrays[0].shape[0], N_SATURATIONS))
    _h_explicit_batch(*arrays, params.kernel_array, h)
    return h


def saturations(h, params):
    """sigma(h) of eq. 12 for a batch h of shape (N, 6)."""
    h = np.ascontiguousarray(h, dtype=np.float64)
    sigma = np.empty_like(h)
    _sigma_batch(h, params.kernel_array, sigma)
    return sigma
