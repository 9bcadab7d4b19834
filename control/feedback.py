"""The feedback law u = u0(t) + K dx with actuator limits, and the closed loop on the nonlinear model.

The law runs every `control_dt`; between two ticks the command is held. The
actuator limits are applied in this order: steering rate (from the previous
command), steering angle, torque ranges. The compiled loop (numba) serves the
single run of a figure and the batches of a region-of-attraction study alike.
"""

from __future__ import annotations

import dataclasses
import math

import numba
import numpy as np

from vehicle import N_INPUTS, N_SATURATIONS, N_STATES, VehicleParams
from vehicle.dynamics import _LF, _RE, _VFLOOR
from vehicle.integrate import rk4_step_inplace


@dataclasses.dataclass(frozen=True)
class ActuatorLimits:
    """Realistic actuator limits (paper-notes, "Figures measured").

    Attributes
    ----------
    steer_max_rad : float
        |delta_f| bound [rad].
    steer_rate_max_radps : float
        |d delta_f / dt| bound [rad/s].
    tau_front_nm, tau_rear_nm : (float, float)
        (min, max) axle torque [N m]; negative brakes.
    rear_excess_to_front : bool
        A front-driven car: the part of a rear command above the rear maximum
        (a drive demand on a brake-only axle) is added to the front command
        instead of being clipped away. In a bicycle model the two axles' torques
        act on the car almost alike (same longitudinal force, no yaw moment).
    anti_lock : bool
        An anti-lock brake: an axle's brake torque is scaled down linearly as
        its wheel's braking slip grows from ABS_SLIP_START to ABS_SLIP_FULL,
        evaluated with the law. A locked wheel has no lateral grip; every car
        on the road has this.
    """

    steer_max_rad: float = 0.6
    steer_rate_max_radps: float = 0.8
    tau_front_nm: tuple = (-4000.0, 2000.0)
    tau_rear_nm: tuple = (-2000.0, 0.0)
    rear_excess_to_front: bool = True
    anti_lock: bool = True

    def __post_init__(self) -> None:
        if not (self.steer_max_rad > 0 and self.steer_rate_max_radps > 0):
            raise ValueError("steering limits must be positive")
        for name in ("tau_front_nm", "tau_rear_nm"):
            low, high = getattr(self, name)
            if not low <= 0.0 <= high:
                raise ValueError(f"{name} must bracket 0, got {(low, high)}")

    def as_array(self) -> np.ndarray:
        return np.array(
            [
                self.steer_max_rad,
                self.steer_rate_max_radps,
                *self.tau_front_nm,
                *self.tau_rear_nm,
                float(self.rear_excess_to_front),
                float(self.anti_lock),
            ]
        )

    @classmethod
    def unlimited(cls) -> "ActuatorLimits":
        big = 1e12
        return cls(big, big, (-big, big), (-big, big), False, False)


@numba.njit(cache=True)
def _anti_lock(x, out, limits, p):
    """Release a brake whose wheel slips past ABS_SLIP_START, fully at ABS_SLIP_FULL (braking slips < 0)."""
    if limits[7] <= 0.0:
        return False
    delta = out[0]
    v = max(x[0], p[_VFLOOR])
    wheel_speeds = (max(x[0] * math.cos(delta) + (x[1] + p[_LF] * x[2]) * math.sin(delta), p[_VFLOOR]), v)
    released = False
    for axle in range(2):
        tau = out[1 + axle]
        if tau >= 0.0:
            continue
        slip = (x[3 + axle] * p[_RE] - wheel_speeds[axle]) / wheel_speeds[axle]
        keep = min(max((slip + ABS_SLIP_FULL) / (ABS_SLIP_FULL - ABS_SLIP_START), 0.0), 1.0)
        if keep < 1.0:
            out[1 + axle] = tau * keep
            released = True
    return released


@numba.njit(cache=True)
def _apply_limits(command, previous_steer, tick_s, limits, out):
    """Limit a raw command; returns True if any limit was active."""
    if limits[6] > 0.0 and command[2] > limits[5]:
        # The rear axle only brakes: a rear drive demand is delivered by the front axle.
        command[1] += command[2] - limits[5]
        command[2] = limits[5]
    rate_step = limits[1] * tick_s
    steer = min(max(command[0], previous_steer - rate_step), previous_steer + rate_step)
    steer = min(max(steer, -limits[0]), limits[0])
    out[0] = steer
    out[1] = min(max(command[1], limits[2]), limits[3])
    out[2] = min(max(command[2], limits[4]), limits[5])
    return out[0] != command[0] or out[1] != command[1] or out[2] != command[2]


RAN, DIVERGED, LOST = 0, 1, 2
ABS_SLIP_START, ABS_SLIP_FULL = 0.10, 0.20  # braking slip magnitudes where the anti-lock acts


@numba.njit(cache=True)
def init_actuator(command):
    """Actuator memory at rest on `command` (3,): applied = command, previous steering = command[0]."""
    actuator = np.empty(4)
    actuator[:3] = command
    actuator[3] = command[0]
    return actuator
LOST_HEADING_RAD = 1.0
LOST_LATERAL_M = 10.0


@numba.njit(cache=True)
def track(x_init, ref_states, ref_inputs, gain, limits, per_tick, dt, p, states, commands, actuator):
    """Closed loop along a reference sampled at every integration step.

    ref_states/ref_inputs have T + 1 rows; T steps are run. `states` (T + 1, 8) and
    `commands` (T, 3) record the run when they have those lengths (pass (1, 8) and
    (1, 3) arrays to record nothing). `actuator` (4,) is the actuator memory,
    [applied delta, tau_f, tau_r, previous steering command], read at the start
    and written at the end, so that a long run can be cut into blocks (`init_actuator`).

    A run is stopped as lost when the car has spun (|d psi| > LOST_HEADING_RAD) or
    left the corridor (|y_L| > LOST_LATERAL_M): it cannot come back onto the reference.
    Returns (status, stop_step, limit_hit, final_error (8,)) with status RAN (0, ran
    to the end), DIVERGED (1, non-finite state) or LOST (2).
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
        states[0] = x
    for k in range(steps):
        if k % per_tick == 0:
            for i in range(N_INPUTS):
                acc = ref_inputs[k, i]
                for j in range(N_STATES):
                    acc += gain[i, j] * (x[j] - ref_states[k, j])
                raw[i] = acc
            if _apply_limits(raw, previous_steer, per_tick * dt, limits, applied):
                limit_hit = True
            if _anti_lock(x, applied, limits, p):
                limit_hit = True
            previous_steer = applied[0]
        ax, ok = rk4_step_inplace(x, applied, dt, p, work, h, sigma, ax)
        if record:
            commands[k] = applied
        if not ok:
            if record:
                states[k + 1 :] = np.nan
            return DIVERGED, k, limit_hit, np.full(N_STATES, np.nan)
        actuator[:3] = applied
        actuator[3] = previous_steer
        if record:
            states[k + 1] = x
        if abs(x[7] - ref_states[k + 1, 7]) > LOST_HEADING_RAD or abs(x[6] - ref_states[k + 1, 6]) > LOST_LATERAL_M:
            if record:
                states[k + 2 :] = np.nan
                commands[k + 1 :] = np.nan
            return LOST, k + 1, limit_hit, x - ref_states[k + 1]
    return RAN, steps, limit_hit, x - ref_states[steps]


@numba.njit(cache=True, parallel=True)
def track_batch(x_inits, ref_states, ref_inputs, gain, limits, per_tick, dt, p, status, limit_hit, final_error):
    """`track` for many initial states in parallel, recording only the outcome."""
    for n in numba.prange(x_inits.shape[0]):
        no_states = np.empty((1, N_STATES))
        no_commands = np.empty((1, N_INPUTS))
        status[n], _, limit_hit[n], final_error[n] = track(
            x_inits[n], ref_states, ref_inputs, gain, limits, per_tick, dt, p, no_states, no_commands,
            init_actuator(ref_inputs[0]),
        )


@dataclasses.dataclass(frozen=True)
class ClosedLoopRun:
    """A recorded closed-loop run: time, states, reference, commands and errors."""

    t: np.ndarray
    states: np.ndarray
    reference_states: np.ndarray
    commands: np.ndarray
    status: int
    stopped_at_s: float
    limit_hit: bool

    @property
    def errors(self) -> np.ndarray:
        """dx(t) = x(t) - x0(t), shape (T + 1, 8)."""
        return self.states - self.reference_states

    @property
    def diverged(self) -> bool:
        """The integration failed (non-finite state)."""
        return self.status == DIVERGED

    @property
    def lost(self) -> bool:
        """The car spun or left the corridor and the run was stopped."""
        return self.status == LOST


def _ticks(control_dt, dt):
    per_tick = int(round(control_dt / dt))
    if per_tick < 1 or abs(per_tick * dt - control_dt) > 1e-9:
        raise ValueError(f"control_dt {control_dt} s must be a whole multiple of the reference step {dt} s")
    return per_tick


def simulate_tracking(reference, gain, initial_error, params: VehicleParams, limits=None, control_dt=None):
    """One closed-loop run from x0(0) + initial_error (8,), recorded.

    Parameters
    ----------
    reference : control.reference.Reference
    gain : (3, 8) ndarray
    initial_error : (8,) array_like
    params : VehicleParams
    limits : ActuatorLimits, default ActuatorLimits(); ActuatorLimits.unlimited() for none
    control_dt : float, default the reference step [s]
    """
    limits = limits or ActuatorLimits()
    dt = reference.spec.dt_s
    per_tick = _ticks(control_dt or dt, dt)
    initial = reference.states[0] + np.asarray(initial_error, dtype=np.float64)
    steps = reference.inputs.shape[0] - 1
    states = np.empty((steps + 1, N_STATES))
    commands = np.empty((steps, N_INPUTS))
    status, stop, hit, _ = track(
        initial,
        reference.states,
        reference.inputs,
        np.ascontiguousarray(gain, dtype=np.float64),
        limits.as_array(),
        per_tick,
        dt,
        params.kernel_array,
        states,
        commands,
        init_actuator(reference.inputs[0]),
    )
    stopped_at = stop * dt if status != RAN else math.nan
    return ClosedLoopRun(reference.t, states, reference.states, commands, int(status), stopped_at, bool(hit))
