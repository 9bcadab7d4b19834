"""The actuator layer every controller's command passes through: limits and an anti-lock brake.

A controller computes a raw command [delta_f, tau_f, tau_r]; the car applies
it through `actuate`, once per control tick, in this order: a rear drive
demand is moved to the front axle (the rear axle only brakes), steering rate
(from the previous command), steering angle, torque ranges, then the anti-lock
brake (README, departures 15 and 17). The same compiled function serves the
static-gain fast path and every other controller.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from swerve.vehicle.dynamics import _LF, _RE, _VFLOOR
from swerve.vehicle.jit import numba
from swerve.vehicle.state import OMEGA_F, STEER, TAU_F, TAU_R, R, U, V

ABS_SLIP_START, ABS_SLIP_FULL = 0.10, 0.20  # braking slip magnitudes where the anti-lock acts


@dataclasses.dataclass(frozen=True)
class ActuatorLimits:
    """Realistic actuator limits of a passenger car (README, "Controller design", step 5).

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
        evaluated with the command. A locked wheel has no lateral grip; every car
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
        """The limits as the float64 array `actuate` reads (order of the attributes)."""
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
    def unlimited(cls) -> ActuatorLimits:
        """No limits and no anti-lock: the command reaches the car as computed."""
        big = 1e12
        return cls(big, big, (-big, big), (-big, big), False, False)


@numba.njit(cache=True, error_model="numpy")
def _anti_lock(x, out, limits, p):
    """Release a brake whose wheel slips past ABS_SLIP_START, fully at ABS_SLIP_FULL (braking slips < 0)."""
    if limits[7] <= 0.0:
        return False
    delta = out[STEER]
    v = max(x[V], p[_VFLOOR])
    wheel_speeds = (max(x[V] * math.cos(delta) + (x[U] + p[_LF] * x[R]) * math.sin(delta), p[_VFLOOR]), v)
    released = False
    for axle in range(2):
        tau = out[TAU_F + axle]
        if tau >= 0.0:
            continue
        slip = (x[OMEGA_F + axle] * p[_RE] - wheel_speeds[axle]) / wheel_speeds[axle]
        keep = min(max((slip + ABS_SLIP_FULL) / (ABS_SLIP_FULL - ABS_SLIP_START), 0.0), 1.0)
        if keep < 1.0:
            out[TAU_F + axle] = tau * keep
            released = True
    return released


@numba.njit(cache=True, error_model="numpy")
def _apply_limits(command, previous_steer, tick_s, limits, out):
    """Limit a raw command into `out`; returns True if any limit was active."""
    if limits[6] > 0.0 and command[TAU_R] > limits[5]:
        # The rear axle only brakes: a rear drive demand is delivered by the front axle.
        command[TAU_F] += command[TAU_R] - limits[5]
        command[TAU_R] = limits[5]
    rate_step = limits[1] * tick_s
    steer = min(max(command[STEER], previous_steer - rate_step), previous_steer + rate_step)
    out[STEER] = min(max(steer, -limits[0]), limits[0])
    out[TAU_F] = min(max(command[TAU_F], limits[2]), limits[3])
    out[TAU_R] = min(max(command[TAU_R], limits[4]), limits[5])
    return out[STEER] != command[STEER] or out[TAU_F] != command[TAU_F] or out[TAU_R] != command[TAU_R]


@numba.njit(cache=True, error_model="numpy")
def actuate(raw, x, previous_steer, tick_s, limits, p, out):
    """What reaches the car from a raw command (3,) at state x: written to `out`.

    Parameters
    ----------
    raw : ndarray, shape (3,)
        The controller's command [delta_f (rad), tau_f (N m), tau_r (N m)]; it may
        be modified (the rear drive demand moved to the front).
    x : ndarray, shape (8,)
        The car's state [SI units, rad], for the anti-lock's wheel slips.
    previous_steer : float
        The steering angle applied at the previous tick [rad], for the rate limit.
    tick_s : float
        Control period [s].
    limits : ndarray
        `ActuatorLimits.as_array()`.
    p : ndarray
        `VehicleParams.kernel_array`.
    out : ndarray, shape (3,)
        Receives the applied command [rad, N m, N m].

    Returns
    -------
    bool
        True when a limit or the anti-lock changed the command.
    """
    limited = _apply_limits(raw, previous_steer, tick_s, limits, out)
    released = _anti_lock(x, out, limits, p)
    return limited or released


ACTUATOR_MEMORY = 4  # applied [delta_f, tau_f, tau_r], previous steering command; then the delay line


@numba.njit(cache=True, error_model="numpy")
def init_actuator(command, delay_ticks=0):
    """Actuator memory at rest on `command` (3,), with a transport delay of `delay_ticks` control ticks.

    Layout: [applied delta_f, tau_f, tau_r, previous steering, then the delay
    line: `delay_ticks` commands of 3, oldest first]. The line starts full of
    `command`: the car was driving on it before the run began.
    """
    actuator = np.empty(ACTUATOR_MEMORY + 3 * delay_ticks)
    actuator[:3] = command
    actuator[3] = command[STEER]
    for k in range(delay_ticks):
        actuator[ACTUATOR_MEMORY + 3 * k : ACTUATOR_MEMORY + 3 * k + 3] = command
    return actuator


@numba.njit(cache=True, error_model="numpy")
def delay_command(raw, actuator):
    """Push the fresh command `raw` (3,) into the delay line of `actuator`; `raw` becomes the oldest one.

    A pure transport delay (computation, bus, actuator dead time): what the
    controller asks now reaches the actuator limits `delay_ticks` ticks later.
    With no line the command passes unchanged.
    """
    ticks = (actuator.shape[0] - ACTUATOR_MEMORY) // 3
    if ticks == 0:
        return
    first = ACTUATOR_MEMORY
    for i in range(3):
        oldest = actuator[first + i]
        for k in range(ticks - 1):
            actuator[first + 3 * k + i] = actuator[first + 3 * (k + 1) + i]
        actuator[first + 3 * (ticks - 1) + i] = raw[i]
        raw[i] = oldest
