"""The closed loop on the nonlinear model: a law tracks a reference through the actuator layer.

The law runs every control tick (`per_tick` integration steps); between two
ticks the command is held. A static-gain law (`swerve.control.laws`) runs in
the compiled loop `track`, which serves the single run of a figure, an
episode's ego and the batches of a region-of-attraction study alike; any other
law is called from Python once per tick and integrated by the same kernel.
"""

from __future__ import annotations

import dataclasses
import enum
import math

import numpy as np

from swerve.vehicle import N_INPUTS, N_SATURATIONS, N_STATES, VehicleParams
from swerve.vehicle.integrate import copy_row, rk4_step_inplace
from swerve.vehicle.jit import numba
from swerve.vehicle.state import PSI, Y

from .actuators import ActuatorLimits, actuate, delay_command, init_actuator
from .laws import Law, StaticGainLaw


class Status(enum.IntEnum):
    """How a closed-loop run ended: the integer the compiled kernels return."""

    RAN = 0  # to the end of its reference
    DIVERGED = 1  # a non-finite state or a load-transfer loop that did not converge
    LOST = 2  # spun or left the corridor: it cannot come back onto the reference


RAN, DIVERGED, LOST = Status.RAN.value, Status.DIVERGED.value, Status.LOST.value

LOST_HEADING_RAD = 1.0
LOST_LATERAL_M = 10.0


@numba.njit(cache=True, error_model="numpy")
def track(x_init, ref_states, ref_inputs, gain, limits, per_tick, dt, p, states, commands, actuator):
    """Closed loop along a reference sampled at every integration step.

    A run is stopped as lost when the car has spun (|d psi| > LOST_HEADING_RAD) or
    left the corridor (|y_L| > LOST_LATERAL_M): it cannot come back onto the reference.

    Parameters
    ----------
    x_init : ndarray, shape (8,)
        Initial state [SI units, rad].
    ref_states, ref_inputs : ndarray, shape (T + 1, 8), (T + 1, 3)
        The reference x0(t), u0(t) at every integration step; T steps are run.
    gain : ndarray, shape (3, 8)
        K of u = u0 + K (x - x0) [SI units].
    limits : ndarray
        `ActuatorLimits.as_array()`.
    per_tick : int
        Integration steps per control tick (the command is held in between).
    dt : float
        Integration step [s].
    p : ndarray
        `VehicleParams.kernel_array`.
    states, commands : ndarray, shape (T + 1, 8), (T, 3)
        Receive the run when they have those lengths; pass (1, 8) and (1, 3)
        arrays to record nothing.
    actuator : ndarray, shape (4 + 3 d,)
        The actuator memory, [applied delta, tau_f, tau_r, previous steering
        command, then a delay line of d commands], read at the start and
        written as the run goes, so that a long run can be cut into blocks
        (`init_actuator`). Each raw command goes through the delay line before
        the actuator limits.

    Returns
    -------
    (status, stop_step, limit_hit, final_error)
        status RAN (0, ran to the end), DIVERGED (1, non-finite state) or LOST
        (2); the step where the run stopped; whether an actuator limit or the
        anti-lock was ever active; the error x - x0 (8,) at the end.
    """
    steps = ref_inputs.shape[0] - 1
    record = states.shape[0] == steps + 1
    work = np.empty((5, N_STATES))
    h = np.empty(N_SATURATIONS)
    sigma = np.empty(N_SATURATIONS)
    x = x_init.copy()
    raw = np.empty(N_INPUTS)
    applied = actuator[:3].copy()
    previous_steer = actuator[3]
    limit_hit = False
    ax = 0.0
    if record:
        copy_row(x, states, 0)
    for k in range(steps):
        if k % per_tick == 0:
            for i in range(N_INPUTS):
                acc = ref_inputs[k, i]
                for j in range(N_STATES):
                    acc += gain[i, j] * (x[j] - ref_states[k, j])
                raw[i] = acc
            delay_command(raw, actuator)
            if actuate(raw, x, previous_steer, per_tick * dt, limits, p, applied):
                limit_hit = True
            previous_steer = applied[0]
        ax, ok = rk4_step_inplace(x, applied, dt, p, work, h, sigma, ax)
        if record:
            copy_row(applied, commands, k)
        if not ok:
            if record:
                states[k + 1 :] = np.nan
            return DIVERGED, k, limit_hit, np.full(N_STATES, np.nan)
        for i in range(N_INPUTS):
            actuator[i] = applied[i]
        actuator[3] = previous_steer
        if record:
            copy_row(x, states, k + 1)
        if abs(x[PSI] - ref_states[k + 1, PSI]) > LOST_HEADING_RAD or abs(x[Y] - ref_states[k + 1, Y]) > LOST_LATERAL_M:
            if record:
                states[k + 2 :] = np.nan
                commands[k + 1 :] = np.nan
            return LOST, k + 1, limit_hit, x - ref_states[k + 1]
    return RAN, steps, limit_hit, x - ref_states[steps]


@numba.njit(cache=True, error_model="numpy", parallel=True)
def track_batch(
    x_inits, ref_states, ref_inputs, gain, limits, per_tick, dt, p, delay_ticks, status, limit_hit, final_error
):
    """`track` for many initial states in parallel, recording only the outcome.

    `x_inits` (N, 8) are the initial states; `ref_states`, `ref_inputs`, `gain`,
    `limits`, `per_tick`, `dt` and `p` are as in `track`; every run has a
    transport delay of `delay_ticks` control ticks. The outcome of run n is
    written to `status[n]`, `limit_hit[n]` and `final_error[n]` (arrays of N,
    N and (N, 8)).
    """
    for n in numba.prange(x_inits.shape[0]):
        no_states = np.empty((1, N_STATES))
        no_commands = np.empty((1, N_INPUTS))
        status[n], _, limit_hit[n], final_error[n] = track(
            x_inits[n],
            ref_states,
            ref_inputs,
            gain,
            limits,
            per_tick,
            dt,
            p,
            no_states,
            no_commands,
            init_actuator(ref_inputs[0], delay_ticks),
        )


def run_law(x_init, ref_states, ref_inputs, law: Law, start_s, limits, per_tick, dt, p, states, commands, actuator):
    """`track` for any law: the same arguments and returns, with a `Law` instead of a gain.

    A static-gain law runs in the compiled loop as it is. Any other law is asked
    for its raw command once per control tick (time `start_s` + k dt), and the
    held command goes through the same kernel with a zero gain, so that the
    actuator layer, the integration and the stop rules are the very same.

    Parameters
    ----------
    x_init, ref_states, ref_inputs, limits, per_tick, dt, p, states, commands, actuator
        As in `track`.
    law : Law
        The feedback law.
    start_s : float
        Time of the reference's first sample [s], handed to `Law.command`.

    Raises
    ------
    ValueError
        The law returned something other than 3 finite numbers.
    """
    if law.static_gain is not None:
        return track(
            x_init, ref_states, ref_inputs, law.static_gain, limits, per_tick, dt, p, states, commands, actuator
        )
    steps = ref_inputs.shape[0] - 1
    record = states.shape[0] == steps + 1
    x = np.array(x_init, dtype=np.float64)
    if record:
        states[0] = x
    limit_hit = False
    for k in range(0, steps, per_tick):
        block = min(per_tick, steps - k)
        raw = np.asarray(
            law.command(start_s + k * dt, x.copy(), ref_states[k].copy(), ref_inputs[k].copy()), dtype=np.float64
        )
        if raw.shape != (N_INPUTS,) or not np.all(np.isfinite(raw)):
            raise ValueError(
                f"the control law returned {raw!r} at t = {start_s + k * dt:.3f} s; expected 3 finite numbers"
            )
        block_states, block_commands = np.empty((block + 1, N_STATES)), np.empty((block, N_INPUTS))
        status, stop, hit, error = track(
            x,
            ref_states[k : k + block + 1],
            np.repeat(raw[None], block + 1, axis=0),
            _ZERO_GAIN,
            limits,
            per_tick,
            dt,
            p,
            block_states,
            block_commands,
            actuator,
        )
        limit_hit |= bool(hit)
        if record:
            states[k + 1 : k + block + 1] = block_states[1:]
            commands[k : k + block] = block_commands
        if status != RAN:
            if record:
                states[k + block + 1 :] = np.nan
                commands[k + block :] = np.nan
            return status, k + stop, limit_hit, error
        x = block_states[block]
    return RAN, steps, limit_hit, x - ref_states[steps]


_ZERO_GAIN = np.zeros((N_INPUTS, N_STATES))


@dataclasses.dataclass(frozen=True)
class ClosedLoopRun:
    """A recorded closed-loop run: time, states, reference, commands and errors."""

    t: np.ndarray
    states: np.ndarray
    reference_states: np.ndarray
    commands: np.ndarray
    status: Status
    stopped_at_s: float
    limit_hit: bool

    @property
    def errors(self) -> np.ndarray:
        """dx(t) = x(t) - x0(t), shape (T + 1, 8)."""
        return self.states - self.reference_states

    @property
    def diverged(self) -> bool:
        """The integration failed (non-finite state)."""
        return self.status == Status.DIVERGED

    @property
    def lost(self) -> bool:
        """The car spun or left the corridor and the run was stopped."""
        return self.status == Status.LOST

    def summary(self, settle_s: float = 2.0) -> dict:
        """JSON-ready tracking figures: status, lateral error (overall, after `settle_s` [s], final), peak commands."""
        lateral = self.errors[:, Y]
        finite = np.isfinite(lateral)
        ran = self.status == Status.RAN
        settled = finite & (self.t >= settle_s)
        return {
            "status": self.status.name.lower(),
            "stopped_at_s": None if ran else float(self.stopped_at_s),
            "max_lateral_error_m": float(np.max(np.abs(lateral[finite]))),
            f"max_lateral_error_after_{settle_s:g}s_m": float(np.max(np.abs(lateral[settled]))) if ran else None,
            "rms_lateral_error_m": float(np.sqrt(np.mean(lateral[finite] ** 2))),
            "final_lateral_error_m": float(lateral[-1]) if ran else None,
            "max_abs_steer_rad": float(np.nanmax(np.abs(self.commands[:, 0]))),
            "max_abs_torque_nm": float(np.nanmax(np.abs(self.commands[:, 1:]))),
            "duration_s": float(self.t[-1]),
        }


def _ticks(control_dt, dt):
    per_tick = int(round(control_dt / dt))
    if per_tick < 1 or abs(per_tick * dt - control_dt) > 1e-9:
        raise ValueError(f"control_dt {control_dt} s must be a whole multiple of the reference step {dt} s")
    return per_tick


MAX_DELAY_S = 0.5


def delay_ticks(delay_s, control_dt):
    """The transport delay `delay_s` [s] in control ticks of `control_dt` [s]; it must be a whole number of them."""
    delay_s = float(delay_s)
    if not 0.0 <= delay_s <= MAX_DELAY_S:
        raise ValueError(f"the actuator delay must lie in [0, {MAX_DELAY_S * 1e3:g}] ms, got {delay_s * 1e3:g} ms")
    ticks = int(round(delay_s / control_dt))
    if abs(ticks * control_dt - delay_s) > 1e-9:
        raise ValueError(
            f"the delay {delay_s * 1e3:g} ms must be a whole number of control periods ({control_dt * 1e3:g} ms)"
        )
    return ticks


def as_law(law_or_gain) -> Law:
    """`law_or_gain` as a `Law`: a `Law` as it is, a (3, 8) array K as the static gain law u = u0 + K dx."""
    return law_or_gain if isinstance(law_or_gain, Law) else StaticGainLaw(law_or_gain)


def simulate_tracking(reference, law, initial_error, params: VehicleParams, limits=None, control_dt=None, delay_s=0.0):
    """One closed-loop run from x0(0) + initial_error (8,), recorded.

    Parameters
    ----------
    reference : swerve.control.reference.Reference
    law : Law, or a (3, 8) static gain K
    initial_error : (8,) array_like
        Added to the reference's initial state [SI units, rad].
    params : VehicleParams
        The plant (it may differ from the car the law was designed for).
    limits : ActuatorLimits, default ActuatorLimits(); ActuatorLimits.unlimited() for none
    control_dt : float, default the reference step [s]
    delay_s : float
        Transport delay between the law and the actuators [s], a whole number of
        control periods, at most `MAX_DELAY_S`.

    Returns
    -------
    ClosedLoopRun
    """
    limits = limits or ActuatorLimits()
    dt = reference.spec.dt_s
    per_tick = _ticks(control_dt or dt, dt)
    ticks = delay_ticks(delay_s, per_tick * dt)
    initial = reference.states[0] + np.asarray(initial_error, dtype=np.float64)
    steps = reference.inputs.shape[0] - 1
    states = np.empty((steps + 1, N_STATES))
    commands = np.empty((steps, N_INPUTS))
    status, stop, hit, _ = run_law(
        initial,
        reference.states,
        reference.inputs,
        as_law(law),
        float(reference.t[0]),
        limits.as_array(),
        per_tick,
        dt,
        params.kernel_array,
        states,
        commands,
        init_actuator(reference.inputs[0], ticks),
    )
    status = Status(int(status))
    stopped_at = stop * dt if status != Status.RAN else math.nan
    return ClosedLoopRun(reference.t, states, reference.states, commands, status, stopped_at, bool(hit))
