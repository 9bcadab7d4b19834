"""Stanley lateral control with a PI speed loop (Hoffmann, Tomlin, Montemerlo, Thrun, ACC 2007), along the reference.

Steering, on the reference's feed-forward delta0(t):

    delta = delta0 + (psi0 - psi) - atan(k e / (k_soft + v)) + k_yaw (r0 - r)

with e the cross-track error of the front axle: the car's front axle minus the
reference's front axle at the same time, across the reference's heading
(positive to the left, so a car left of the path steers right), v the car's
longitudinal speed. The reference is followed in time, not by the nearest
point: it is a trajectory (the along-track error is the speed loop's).

Speed: tau_net = Kp (v0 - v) + Ki integral (v0 - v) dt, added to the
reference's axle torques shared as the static loads (`torque_split`); the
integral is clamped so that Ki times it stays within the net-torque range of
the actuators (anti-windup). On a straight road the integral of the speed
error is the along-track error, so the PI holds position as well.

Gains: one rule from the car's lateral time constant at the design speed (the
reference's entry speed v_d), T_lat = 1 / sigma with sigma the real part of
the linear bicycle's lateral modes, ((C_f + C_r) / (m v_d) + (l_f^2 C_f +
l_r^2 C_r) / (I_zz v_d)) / 2 (C per axle, two tires): 0.102 s at 70 km/h.

- k_yaw = T_lat: the yaw-rate term makes the heading feedback act on the
  heading T_lat ahead, psi_e + T_lat psi_e', a lead that offsets the lag of the
  yaw response to steering that the kinematic law ignores;
- k: the kinematic law gives e' = -k v / (k_soft + v) e; the cross-track error
  decays with the time constant tau_e = 10 T_lat at v_d (1.0 s at 70 km/h): a
  decade slower than the tire and yaw lag, where the kinematic model holds (a
  faster one oscillates, Stanley's known failure at speed), so
  k = (k_soft + v_d) / (v_d tau_e);
- k_soft = 1 m/s (keeps the law defined at standstill; 5 % of the gain at
  70 km/h);
- PI: the speed error critically damped at the same pace 1 / tau_e on the
  point mass v' = tau_net / (m r_e): Kp = 2 m r_e / tau_e, Ki = m r_e / tau_e^2
  (`StanleyController(speed_time_constant_s=...)` sets another pace; the
  keywords are its `tunable` space, for `swerve tune`).

A law carries the integrator: `design` makes a fresh one per law, and a law
is meant for one run at a time (the scenario runner designs one law per
maneuver; `simulate_tracking` runs are sequential). A run that starts again
(time_s going backwards, a new run of the same law) resets the integrator.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from swerve.vehicle import VehicleParams
from swerve.vehicle.state import PSI, STEER, TAU_F, TAU_R, R, V, X, Y

from ..actuators import ActuatorLimits
from ..design import torque_split
from ..laws import Law
from ..reference import Reference
from .base import Controller

K_SOFT_MPS = 1.0
#: The cross-track time constant over the lateral time constant T_lat.
LATERAL_DECADE = 10.0


def lateral_time_constant(speed_mps: float, params: VehicleParams) -> float:
    """T_lat [s]: 1 / the real part of the linear bicycle's lateral modes at `speed_mps` [m/s] (module docstring)."""
    c_front = c_rear = 2.0 * params.c_alpha
    v = max(speed_mps, K_SOFT_MPS)
    sigma = 0.5 * (
        (c_front + c_rear) / (params.mass * v)
        + (params.lf**2 * c_front + params.lr**2 * c_rear) / (params.yaw_inertia * v)
    )
    return 1.0 / sigma


@dataclasses.dataclass(frozen=True)
class StanleyGains:
    """The gains of one Stanley law.

    Attributes
    ----------
    k : float
        Cross-track gain [1/s].
    k_soft : float
        Softening speed [m/s].
    k_yaw : float
        Yaw-rate damping [rad of steering per rad/s].
    kp, ki : float
        Speed PI [N m per m/s], [N m per m].
    integral_limits : (float, float)
        Bounds of Ki times the integral [N m]: the net-torque range of the actuators.
    """

    k: float
    k_soft: float
    k_yaw: float
    kp: float
    ki: float
    integral_limits: tuple


def stanley_gains(
    speed_mps: float,
    params: VehicleParams,
    limits: ActuatorLimits | None = None,
    speed_time_constant_s: float | None = None,
) -> StanleyGains:
    """The gains of the module docstring's rule at the design speed `speed_mps` [m/s] for the car `params`.

    `limits` (default `ActuatorLimits()`) gives the net-torque range the
    integral is clamped to. `speed_time_constant_s` [s] is the speed PI's
    pace in place of the rule's tau_e (None: tau_e, the cross-track pace).
    """
    limits = limits or ActuatorLimits()
    lag = lateral_time_constant(speed_mps, params)
    tau_e = LATERAL_DECADE * lag
    tau_speed = tau_e if speed_time_constant_s is None else float(speed_time_constant_s)
    v = max(speed_mps, K_SOFT_MPS)
    mass_radius = params.mass * params.wheel_radius
    net_range = (limits.tau_front_nm[0] + limits.tau_rear_nm[0], limits.tau_front_nm[1] + limits.tau_rear_nm[1])
    return StanleyGains(
        k=(K_SOFT_MPS + v) / (v * tau_e),
        k_soft=K_SOFT_MPS,
        k_yaw=lag,
        kp=2.0 * mass_radius / tau_speed,
        ki=mass_radius / tau_speed**2,
        integral_limits=net_range,
    )


def _wrap(angle: float) -> float:
    return (angle + math.pi) % (2.0 * math.pi) - math.pi


class StanleyLaw(Law):
    """Stanley steering and PI speed on one reference; it keeps the PI integrator (one run at a time)."""

    def __init__(self, gains: StanleyGains, params: VehicleParams, identity: dict | None = None):
        self.gains = gains
        self.lf = params.lf
        split = torque_split(params)
        self.front_share, self.rear_share = float(split[1, 1]), float(split[2, 1])
        self.identity = dict(identity or {})
        self.reset()

    def reset(self) -> None:
        """Forget the integrator and the last time: the next command starts a run."""
        self.integral = 0.0  # [m]: the integral of v0 - v
        self.last_time_s: float | None = None

    def cross_track_error(self, state, reference_state) -> float:
        """e [m]: the front axle's offset from the reference's, across the reference's heading, positive left."""
        psi, psi0 = state[PSI], reference_state[PSI]
        dx = state[X] + self.lf * math.cos(psi) - reference_state[X] - self.lf * math.cos(psi0)
        dy = state[Y] + self.lf * math.sin(psi) - reference_state[Y] - self.lf * math.sin(psi0)
        return -math.sin(psi0) * dx + math.cos(psi0) * dy

    def command(self, time_s, state, reference_state, reference_input):
        g = self.gains
        if self.last_time_s is None or time_s < self.last_time_s - 1e-9:
            self.reset()
            elapsed = 0.0
        else:
            elapsed = time_s - self.last_time_s
        self.last_time_s = float(time_s)
        speed = float(state[V])
        e = self.cross_track_error(state, reference_state)
        steer = (
            reference_input[STEER]
            + _wrap(reference_state[PSI] - state[PSI])
            - math.atan(g.k * e / (g.k_soft + max(speed, 0.0)))
            + g.k_yaw * (reference_state[R] - state[R])
        )
        speed_error = float(reference_state[V]) - speed
        low, high = g.integral_limits
        if g.ki > 0.0:
            self.integral = min(max(self.integral + speed_error * elapsed, low / g.ki), high / g.ki)
        torque = g.kp * speed_error + g.ki * self.integral
        command = np.array(reference_input, dtype=np.float64)
        command[STEER] = steer
        command[TAU_F] += self.front_share * torque
        command[TAU_R] += self.rear_share * torque
        return command


class StanleyController(Controller):
    """Stanley steering plus PI speed (module docstring); gains by the stated rule at the reference's entry speed.

    Parameters
    ----------
    cross_track_scale, yaw_damping_scale : float
        Multiply k and k_yaw; 1 is the rule, 0 switches the term off (with
        both 0, only the heading term steers: the negative control).
    speed_time_constant_s : float or None
        The speed PI's critically damped time constant [s]; None is the rule,
        tau_e (the cross-track error's, 1.02 s at 70 km/h).
    """

    name = "stanley"
    #: What `swerve tune` may vary (`base.Controller.tunable`); the defaults above are the rule.
    tunable = {
        "cross_track_scale": (0.3, 3.0, "log"),
        "yaw_damping_scale": (0.3, 3.0, "log"),
        "speed_time_constant_s": (0.2, 2.0, "log"),
    }

    def __init__(
        self,
        cross_track_scale: float = 1.0,
        yaw_damping_scale: float = 1.0,
        speed_time_constant_s: float | None = None,
    ):
        if not (cross_track_scale >= 0.0 and yaw_damping_scale >= 0.0):
            raise ValueError("the gain scales must be >= 0")
        if speed_time_constant_s is not None and not 0.0 < speed_time_constant_s < math.inf:
            raise ValueError(f"speed_time_constant_s must be a positive finite time, got {speed_time_constant_s!r}")
        self.cross_track_scale = float(cross_track_scale)
        self.yaw_damping_scale = float(yaw_damping_scale)
        self.speed_time_constant_s = None if speed_time_constant_s is None else float(speed_time_constant_s)

    def design(self, reference: Reference, params: VehicleParams) -> StanleyLaw:
        """A fresh law (its own integrator) for `reference` on the car `params`."""
        gains = stanley_gains(float(reference.states[0, V]), params, speed_time_constant_s=self.speed_time_constant_s)
        scaled = {"k": gains.k * self.cross_track_scale, "k_yaw": gains.k_yaw * self.yaw_damping_scale}
        gains = dataclasses.replace(gains, **scaled)
        identity = {
            "controller": self.name,
            "gains": {"k": gains.k, "k_soft": gains.k_soft, "k_yaw": gains.k_yaw, "kp": gains.kp, "ki": gains.ki},
            "parameters": {
                "cross_track_scale": self.cross_track_scale,
                "yaw_damping_scale": self.yaw_damping_scale,
                "speed_time_constant_s": self.speed_time_constant_s,
            },
            "reference": {"kind": reference.kind, **dataclasses.asdict(reference.spec)},
        }
        return StanleyLaw(gains, params, identity)
