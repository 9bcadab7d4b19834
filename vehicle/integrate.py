"""Fixed-step RK4 integration of the model, single states and batches, open loop or with a law.

Explicit RK4 is stable on the negative real axis for |lambda| dt < 2.78. The
fastest mode of the model is the wheel spin, lambda ~ -2 c_kappa r_e^2 / (I_wy v),
about -400 1/s at 70 km/h and growing as 1/v. Each step is therefore split into
the fewest equal sub-steps that keep |lambda| dt_sub <= 2.5 (one sub-step at
1 ms above about 3 m/s; a braked wheel near lock-up adds its own fast mode);
the caller's step is kept otherwise. A non-finite
state or a load-transfer loop that fails to converge stops the run and is
reported in `SimulationResult.diverged`, never raised.

Every compiled kernel of `vehicle/` and `control/` uses numba's
error_model="numpy": a division by zero yields inf or NaN, which the runs
report as a divergence, instead of raising from inside the kernel; it also
spares a branch per division (measured: the region-of-attraction grid 18 %
faster).
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable

import numpy as np

from swerve.vehicle.jit import numba

from .dynamics import (
    _CK,
    _IW,
    _RE,
    _VFLOOR,
    _WLOCK,
    AX_MAX_ITERATIONS,
    N_INPUTS,
    N_SATURATIONS,
    N_STATES,
    _evaluate,
    check_state_input,
)
from .params import VehicleParams

RK4_STABILITY_MARGIN = 2.5


@numba.njit(cache=True, error_model="numpy")
def substeps_needed(x, u, dt, p):
    """Number of equal RK4 sub-steps over `dt` [s] keeping the wheel-spin mode stable (module docstring).

    `x` is the state (8,) and `u` the input (3,) held over the step.
    """
    vw = max(abs(x[0] * math.cos(u[0])), p[_VFLOOR])
    wheel_pole = 2.0 * p[_CK] * p[_RE] * p[_RE] / (p[_IW] * vw)
    brake_pole = 0.0  # a braked wheel near lock-up: d(tau tanh(omega/w))/d omega
    for tau, omega in ((u[1], x[3]), (u[2], x[4])):
        if tau < 0.0:
            brake_pole = max(brake_pole, -tau / (p[_IW] * p[_WLOCK] * math.cosh(min(omega / p[_WLOCK], 50.0)) ** 2))
    return max(1, int(math.ceil(dt * (wheel_pole + brake_pole) / RK4_STABILITY_MARGIN)))


@numba.njit(cache=True, error_model="numpy")
def _stage(x, k, scale, out):
    for j in range(N_STATES):
        out[j] = x[j] + scale * k[j]


@numba.njit(cache=True, error_model="numpy")
def rk4_step_inplace(x, u, dt, p, work, h, sigma, ax):
    """Advance x (in place) by dt with constant input u; the compiled step every run uses.

    Parameters
    ----------
    x : ndarray, shape (8,)
        State, overwritten with the state after the step.
    u : ndarray, shape (3,)
        Input held over the step [rad, N m, N m].
    dt : float
        Step [s], split into `substeps_needed` equal sub-steps.
    p : ndarray
        `VehicleParams.kernel_array`.
    work : ndarray, shape (5, 8)
        Scratch space for the RK4 stages.
    h, sigma : ndarray, shape (6,)
        Scratch space for the saturation inputs and their saturations.
    ax : float
        Body acceleration a_x [m/s^2] that warm-starts the load-transfer loop
        (the one returned by the previous step, or 0).

    Returns
    -------
    (ax, ok) : (float, bool)
        The last a_x [m/s^2], and False when the state became non-finite or the
        load-transfer loop did not converge (x is then not usable).
    """
    n = substeps_needed(x, u, dt, p)
    step = dt / n
    k1, k2, k3, k4, tmp = work[0], work[1], work[2], work[3], work[4]
    for _ in range(n):
        ax, it1 = _evaluate(x, u, p, ax, k1, h, sigma)
        _stage(x, k1, 0.5 * step, tmp)
        ax, it2 = _evaluate(tmp, u, p, ax, k2, h, sigma)
        _stage(x, k2, 0.5 * step, tmp)
        ax, it3 = _evaluate(tmp, u, p, ax, k3, h, sigma)
        _stage(x, k3, step, tmp)
        ax, it4 = _evaluate(tmp, u, p, ax, k4, h, sigma)
        finite = True
        for j in range(N_STATES):
            x[j] += step / 6.0 * (k1[j] + 2.0 * k2[j] + 2.0 * k3[j] + k4[j])
            if not math.isfinite(x[j]):
                finite = False
        if not finite or max(it1, it2, it3, it4) > AX_MAX_ITERATIONS:
            return ax, False
    return ax, True


@numba.njit(cache=True, error_model="numpy")
def _integrate_one(x0, inputs, dt, p, states):
    """Open-loop run: states[0] = x0, states[k+1] after inputs[k]. Returns the failed step or -1."""
    work = np.empty((5, N_STATES))
    h = np.empty(N_SATURATIONS)
    sigma = np.empty(N_SATURATIONS)
    x = x0.copy()
    copy_row(x, states, 0)
    ax = 0.0
    for k in range(inputs.shape[0]):
        ax, ok = rk4_step_inplace(x, inputs[k], dt, p, work, h, sigma, ax)
        if not ok:
            states[k + 1 :] = np.nan
            return k
        copy_row(x, states, k + 1)
    return -1


@numba.njit(cache=True, error_model="numpy")
def copy_row(x, rows, k):
    """rows[k] = x, element by element: numba's array-into-row assignment compiles a shape check that raises
    with a formatted message, seconds of a fresh machine's first run for each kernel that uses it."""
    for j in range(x.shape[0]):
        rows[k, j] = x[j]


@numba.njit(cache=True, error_model="numpy", parallel=True)
def _integrate_batch(x0s, inputs, dt, p, states, failed):
    for i in numba.prange(x0s.shape[0]):
        failed[i] = _integrate_one(x0s[i], inputs[i], dt, p, states[i])


@dataclasses.dataclass(frozen=True)
class SimulationResult:
    """A simulated run.

    Attributes
    ----------
    t : ndarray, shape (T + 1,)
        Time [s].
    states : ndarray, shape (T + 1, 8) or (N, T + 1, 8)
        States; NaN after a divergence.
    inputs : ndarray, shape (T, 3) or (N, T, 3)
        Input held over each step.
    diverged_at_s : ndarray or float
        Time [s] of the step where the run diverged, NaN where it did not.
    """

    t: np.ndarray
    states: np.ndarray
    inputs: np.ndarray
    diverged_at_s: np.ndarray | float

    @property
    def diverged(self):
        """True (per run) where integration stopped on a non-finite state."""
        return np.isfinite(self.diverged_at_s)


def _check_step(dt):
    if not (isinstance(dt, (int, float)) and math.isfinite(dt) and dt > 0.0):
        raise ValueError(f"dt must be a positive number of seconds, got {dt!r}")
    return float(dt)


def simulate(x0, inputs, dt, params: VehicleParams) -> SimulationResult:
    """Integrate open loop with inputs held constant over each step (zero-order hold).

    Parameters
    ----------
    x0 : array_like, shape (8,) or (N, 8)
        Initial state(s).
    inputs : array_like, shape (T, 3) or (N, T, 3)
        Input sequence; a single (T, 3) sequence is shared by a batch of states.
    dt : float
        Step [s].
    params : VehicleParams
    """
    dt = _check_step(dt)
    x0 = np.asarray(x0, dtype=np.float64)
    inputs = np.asarray(inputs, dtype=np.float64)
    single = x0.ndim == 1
    if inputs.ndim not in (2, 3) or inputs.shape[-1] != N_INPUTS:
        raise ValueError(f"inputs must have shape (T, 3) or (N, T, 3), got {inputs.shape}")
    states0, _, _ = check_state_input(x0, np.zeros(N_INPUTS))
    if not np.all(np.isfinite(inputs)):
        raise ValueError("inputs contains NaN or inf")
    n, steps = states0.shape[0], inputs.shape[-2]
    if inputs.ndim == 2:
        inputs = np.broadcast_to(inputs, (n, steps, N_INPUTS))
    elif inputs.shape[0] != n:
        raise ValueError(f"inputs batch of {inputs.shape[0]} does not match state batch of {n}")
    inputs = np.ascontiguousarray(inputs)
    if not inputs.flags.writeable:  # a broadcast (T, 3): read-only is another type to numba, which would compile
        inputs = inputs.copy()  # the model a second time beside the closed loop's and the derivatives' kernels
    states = np.empty((n, steps + 1, N_STATES))
    failed = np.empty(n, dtype=np.int64)
    if n == 1:  # the parallel kernel would cost a thread launch per call and seconds of compilation on a fresh machine
        failed[0] = _integrate_one(states0[0], inputs[0], dt, params.kernel_array, states[0])
    else:
        _integrate_batch(states0, inputs, dt, params.kernel_array, states, failed)
    t = dt * np.arange(steps + 1)
    diverged_at = np.where(failed >= 0, failed * dt, np.nan)
    if single:
        return SimulationResult(t, states[0], inputs[0], float(diverged_at[0]))
    return SimulationResult(t, states, inputs, diverged_at)


def rk4_step(state, inputs, dt, params: VehicleParams):
    """One RK4 step (with the stability sub-steps) for a state (8,) or a batch (N, 8).

    Parameters
    ----------
    state : array_like, shape (8,) or (N, 8)
        State(s) [SI units, rad].
    inputs : array_like, shape (3,) or (N, 3)
        Input held over the step [rad, N m, N m].
    dt : float
        Step [s].
    params : VehicleParams

    Returns
    -------
    ndarray, shape (8,) or (N, 8)
        The new state(s); NaN rows where the step diverged.
    """
    dt = _check_step(dt)
    states, ins, single = check_state_input(state, inputs)
    result = simulate(states, ins[:, None, :], dt, params)
    out = result.states[:, -1]
    return out[0] if single else out


ControlLaw = Callable[[float, np.ndarray], np.ndarray]


def simulate_closed_loop(
    x0, law: ControlLaw, duration: float, dt: float, params: VehicleParams, control_dt: float | None = None
) -> SimulationResult:
    """Integrate one state with a control law in the loop.

    The law ``u = law(t, state)`` is evaluated every `control_dt` seconds (a
    multiple of `dt`; default `dt`) and held in between.

    Parameters
    ----------
    x0 : array_like, shape (8,)
        Initial state [SI units, rad].
    law : callable (t [s], state (8,)) -> input (3,) [rad, N m, N m]
    duration : float
        Length of the run [s].
    dt : float
        Integration step [s].
    params : VehicleParams
    control_dt : float, optional
        Period of the law [s], a whole multiple of `dt`; default `dt`.

    Returns
    -------
    SimulationResult
        Single run: states (T + 1, 8), inputs (T, 3); NaN after a divergence.

    Raises
    ------
    ValueError
        Bad arguments, or a law that returns a wrong shape or a non-finite input.
    """
    dt = _check_step(dt)
    control_dt = dt if control_dt is None else _check_step(control_dt)
    ratio = control_dt / dt
    per_tick = int(round(ratio))
    if per_tick < 1 or abs(ratio - per_tick) > 1e-9 * ratio:
        raise ValueError(f"control_dt {control_dt} s must be a whole multiple of dt {dt} s")
    steps = int(round(duration / dt))
    if steps < 1:
        raise ValueError(f"duration must be at least one step, got {duration!r}")
    x, _, _ = check_state_input(x0, np.zeros(N_INPUTS))
    states = np.full((steps + 1, N_STATES), np.nan)
    inputs = np.full((steps, N_INPUTS), np.nan)
    states[0] = x[0]
    diverged_at = math.nan
    for k in range(0, steps, per_tick):
        u = np.asarray(law(k * dt, states[k].copy()), dtype=np.float64)
        if u.shape != (N_INPUTS,) or not np.all(np.isfinite(u)):
            raise ValueError(f"the control law returned {u!r} at t = {k * dt:.3f} s; expected 3 finite numbers")
        block = min(per_tick, steps - k)
        inputs[k : k + block] = u
        failed = _integrate_one(states[k], inputs[k : k + block], dt, params.kernel_array, states[k : k + block + 1])
        if failed >= 0:
            diverged_at = (k + failed) * dt
            break
    return SimulationResult(dt * np.arange(steps + 1), states, inputs, diverged_at)
