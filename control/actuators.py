"""The actuator layer every controller's command passes through: the axle split, limits and an anti-lock brake.

A controller computes a raw command [delta_f, tau_f, tau_r]; the car applies
it through `actuate`, once per control tick, in this order: the two axle
torques are summed into one net torque and split again by one rule (a front-
driven car: a driving net torque on the front axle alone, a braking one shared
by the brake balance, `split_net_torque`), steering rate (from the previous
command), steering angle, torque ranges, then the anti-lock brake, which
regulates above a cut-off speed only (README, departures 15 and 17;
docs/model-notes.md M19). The same compiled function
serves the static-gain fast path and every other controller, so that a
feed-forward and a feedback summed per axle (front drive against rear brake)
never reach the car.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from swerve.vehicle.dynamics import _LF, _LR, _RE, _VFLOOR
from swerve.vehicle.jit import numba
from swerve.vehicle.state import OMEGA_F, OMEGA_R, STEER, TAU_F, TAU_R, R, U, V
from swerve.vehicle.tire import slips

ABS_SLIP_START, ABS_SLIP_FULL = 0.10, 0.20  # braking slip magnitudes where the anti-lock acts
#: The anti-lock's cut-off speed [m/s], 10 km/h: slower, the brake passes as commanded and a wheel may lock, as on
#: production cars. Their owner's manuals: "will not operate when the vehicle speed is below approximately 10 km/h"
#: (Subaru), "operates at speeds above 5 - 10 km/h; the speed varies according to road conditions" (Nissan), "does
#: not function under 10 kph" (Land Rover). The wheel-speed signal is too coarse there, and a wheel locked at
#: walking pace only stops the car: from 10 km/h at 1 g in 0.28 s and 0.39 m. In the model the slips' denominators
#: are held at `VehicleParams.slip_speed_floor` (1 m/s) below that speed (eq. 4, docs/model-notes.md M17): a slip
#: there is no longer a ratio, and an anti-lock regulating on it cycles the brake down to standstill (M19).
ABS_CUTOFF_MPS = 10.0 / 3.6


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
    net_torque_split : bool
        A front-driven car whose axle torques come from one net demand
        (`split_net_torque`): the raw front and rear torques are summed, and the
        sum is split by one rule before the torque ranges: a driving (positive)
        net torque goes to the front axle alone, a braking one is shared by
        `brake_front_share`. Front drive and rear brake (or the reverse) then
        never act at once, whatever the law (a feed-forward plus a feedback
        split per axle would otherwise fight). In a bicycle model the two axles'
        torques act on the car almost alike (same longitudinal force, no yaw
        moment), so the split keeps what moves the car, the net torque, and
        removes only the front-against-rear direction (docs/model-notes.md M19,
        M20). False: each axle gets its own command, clipped to its range.
    brake_front_share : float or None
        The brake balance: the front axle's share of a braking net torque, in
        [0, 1]. None: the static load share l_r / L of the car being driven
        (0.6 for the default car), the split the net-torque design and the
        braking references use (`swerve.control.design.torque_split`).
    anti_lock : bool
        An anti-lock brake: an axle's brake torque is scaled down linearly as
        its wheel's braking slip grows from ABS_SLIP_START to ABS_SLIP_FULL,
        evaluated with the command, while the car is at least as fast as
        `anti_lock_cutoff_mps`. A locked wheel has no lateral grip; every car
        on the road has this.
    """

    steer_max_rad: float = 0.6
    steer_rate_max_radps: float = 0.8
    tau_front_nm: tuple = (-4000.0, 2000.0)
    tau_rear_nm: tuple = (-2000.0, 0.0)
    net_torque_split: bool = True
    anti_lock: bool = True
    brake_front_share: float | None = None
    anti_lock_cutoff_mps: float = ABS_CUTOFF_MPS

    def __post_init__(self) -> None:
        if not (self.steer_max_rad > 0 and self.steer_rate_max_radps > 0):
            raise ValueError("steering limits must be positive")
        for name in ("tau_front_nm", "tau_rear_nm"):
            low, high = getattr(self, name)
            if not low <= 0.0 <= high:
                raise ValueError(f"{name} must bracket 0, got {(low, high)}")
        share = self.brake_front_share
        if share is not None and not (isinstance(share, (int, float)) and 0.0 <= share <= 1.0):
            raise ValueError(f"brake_front_share must be None or lie in [0, 1], got {share!r}")
        cutoff = self.anti_lock_cutoff_mps
        if isinstance(cutoff, bool) or not (isinstance(cutoff, (int, float)) and 0.0 <= cutoff < math.inf):
            raise ValueError(f"anti_lock_cutoff_mps must be a finite speed >= 0 m/s, got {cutoff!r}")

    def as_array(self) -> np.ndarray:
        """The limits as the float64 array `actuate` reads (order of the attributes; NaN for a share of None)."""
        return np.array(
            [
                self.steer_max_rad,
                self.steer_rate_max_radps,
                *self.tau_front_nm,
                *self.tau_rear_nm,
                float(self.net_torque_split),
                float(self.anti_lock),
                math.nan if self.brake_front_share is None else float(self.brake_front_share),
                float(self.anti_lock_cutoff_mps),
            ]
        )

    @classmethod
    def unlimited(cls) -> ActuatorLimits:
        """No limits and no anti-lock: the command reaches the car as computed."""
        big = 1e12
        return cls(big, big, (-big, big), (-big, big), False, False)


@numba.njit(cache=True, error_model="numpy")
def split_net_torque(net_nm, front_brake_share):
    """(front, rear) axle torques [N m] of a front-driven car for the net torque `net_nm` [N m].

    The one rule of the actuator layer (`ActuatorLimits.net_torque_split`): a
    driving net torque (>= 0) goes to the front axle alone, the driven one; a
    braking one is shared by the brake balance, `front_brake_share` of it on the
    front axle. Both axles never have torques of opposite signs.
    """
    if net_nm >= 0.0:
        return net_nm, 0.0
    return front_brake_share * net_nm, (1.0 - front_brake_share) * net_nm


def brake_front_share(limits: ActuatorLimits, params) -> float:
    """The front share of a braking net torque for the car `params`: `limits.brake_front_share`, or l_r / L."""
    if limits.brake_front_share is not None:
        return float(limits.brake_front_share)
    return params.lr / params.wheelbase


def axle_torques(net_nm, params, limits: ActuatorLimits | None = None):
    """(front, rear) axle torques [N m] the actuator layer makes of the net torque `net_nm` [N m] (arrays too).

    `split_net_torque` with the brake balance of `limits` (default
    `ActuatorLimits()`) for the car `params`, before the torque ranges: what a
    reference's feed-forward should hold so that the actuator layer passes it
    unchanged.
    """
    share = brake_front_share(limits or ActuatorLimits(), params)
    net = np.asarray(net_nm, dtype=np.float64)
    front = np.where(net >= 0.0, net, share * net)
    rear = np.where(net >= 0.0, 0.0, (1.0 - share) * net)
    if front.ndim == 0:
        return float(front), float(rear)
    return front, rear


@numba.njit(cache=True, error_model="numpy")
def _anti_lock(x, out, limits, p):
    """Release a brake whose wheel slips past ABS_SLIP_START, fully at ABS_SLIP_FULL (braking slips < 0).

    The slips are the tire model's (eq. 4, `swerve.vehicle.tire.slips`). Below
    the cut-off speed (limits[9], `ActuatorLimits.anti_lock_cutoff_mps`) nothing
    is released: the brake acts as commanded down to standstill.
    """
    if limits[7] <= 0.0 or x[V] < limits[9]:
        return False
    kappa_f, kappa_r, _, _ = slips(
        x[V], x[U], x[R], x[OMEGA_F], x[OMEGA_R], out[STEER], p[_LF], p[_LR], p[_RE], p[_VFLOOR]
    )
    released = False
    for axle in range(2):
        tau = out[TAU_F + axle]
        if tau >= 0.0:
            continue
        slip = kappa_f if axle == 0 else kappa_r
        keep = min(max((slip + ABS_SLIP_FULL) / (ABS_SLIP_FULL - ABS_SLIP_START), 0.0), 1.0)
        if keep < 1.0:
            out[TAU_F + axle] = tau * keep
            released = True
    return released


@numba.njit(cache=True, error_model="numpy")
def _apply_limits(command, previous_steer, tick_s, limits, p, out):
    """Split and limit a raw command into `out`; returns True if any limit was active (the split is none)."""
    if limits[6] > 0.0:
        # One net torque, split by one rule: drive on the front axle, brake by the brake balance.
        share = p[_LR] / (p[_LF] + p[_LR]) if math.isnan(limits[8]) else limits[8]
        command[TAU_F], command[TAU_R] = split_net_torque(command[TAU_F] + command[TAU_R], share)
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
        be modified (its torques replaced by the split of their sum,
        `split_net_torque`, when `limits` asks for it).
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
    limited = _apply_limits(raw, previous_steer, tick_s, limits, p, out)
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
    # element by element: numba's array-into-slice assignment compiles a shape check that raises with a formatted
    # message, 3 s of a fresh machine's first run (`swerve.vehicle.integrate.copy_row`); the length checked here
    if command.shape[0] != 3:
        raise ValueError("init_actuator: the command must hold 3 numbers")
    actuator = np.empty(ACTUATOR_MEMORY + 3 * delay_ticks)
    for i in range(3):
        actuator[i] = command[i]
    actuator[3] = command[STEER]
    for k in range(delay_ticks):
        for i in range(3):
            actuator[ACTUATOR_MEMORY + 3 * k + i] = command[i]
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


def split_branches(gain, params, limits: ActuatorLimits | None = None) -> dict[str, np.ndarray]:
    """The gains (3, n) that reach the car when the actuator layer splits the torques of u = u0 + `gain` dx.

    With `ActuatorLimits.net_torque_split` the split is piecewise linear in the
    command: the torque rows of `gain` are summed into one net row, which goes
    to the front axle alone while the net torque drives (branch "drive") and
    is shared by the brake balance while it brakes ("brake"). Around a
    reference whose inputs the split passes unchanged (`axle_torques`), the
    loop is then A + B G with G one of these, switching between them with the
    sign of the net torque: a design is verified on both (`swerve.control.design`).
    Without the split (`limits`, default `ActuatorLimits()`) the gain reaches
    the car as it is ("as computed"). `params` is the car, for the brake balance.
    """
    gain = np.asarray(gain, dtype=np.float64)
    limits = limits or ActuatorLimits()
    if not limits.net_torque_split:
        return {"as computed": gain.copy()}
    share = brake_front_share(limits, params)
    net = gain[TAU_F] + gain[TAU_R]
    drive, brake = gain.copy(), gain.copy()
    drive[TAU_F], drive[TAU_R] = net, 0.0
    brake[TAU_F], brake[TAU_R] = share * net, (1.0 - share) * net
    return {"brake": brake, "drive": drive}
