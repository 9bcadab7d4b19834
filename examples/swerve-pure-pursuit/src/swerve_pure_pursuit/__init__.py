"""Pure-pursuit steering with a speed loop on the net torque: a swerve controller from outside swerve.

The controller protocol is swerve's docs/controller-api.md: `design(reference,
params)` is called before the episode for every lane change the planner may
need and returns one law per reference; the law's `command(time_s, state,
reference_state, reference_input)` runs at the control rate (120 Hz in a
scenario) and returns the raw [delta_f, tau_f, tau_r] that swerve's actuator
layer then limits. This package declares it in the entry-point group
`swerve.controllers` as `pure-pursuit` (pyproject.toml).

Steering, on the reference's own steering delta0(t) (its feed-forward):

    delta = delta0 + pursuit(car) - pursuit(reference pose)
    pursuit(pose) = atan(2 L sin(alpha) / l)

with L the wheelbase, the look-ahead point P the reference's rear axle at
time t + T_la (from the Reference handed to `design`, indexed by the law's
time argument and shifted as the episode placed the reference), l the
distance from the pose's rear axle to P and alpha the angle from the pose's
heading to P. pursuit(pose) is the classic pure-pursuit steering: the
Ackermann angle of the circle through the rear axle, tangent to the heading,
through P. The reference pose's own term is subtracted, so the feedback is
zero on the reference and the reference's steering (which includes the car's
understeer at speed, a kinematic law does not know it) drives it; off the
reference the two pursuit terms differ by the linear pure-pursuit feedback on
the errors. Past the reference's end P runs on straight along its last heading.

Rules, from the car (nothing tuned per test):

- look-ahead: on a straight path, pure pursuit's kinematic loop is
  y'' + (2 v / l) y' + (2 v^2 / l^2) y = 0 (rear axle, y the lateral error),
  poles (-1 +- j) v / l: damping 0.707 whatever the look-ahead, and the error
  decays with the time constant T_la = l / v. That model holds a decade below
  the car's lateral dynamics, so T_la = 10 T_lat with T_lat = 1 / sigma, sigma
  the real part of the linear bicycle's lateral modes at the reference's entry
  speed v_d, ((C_f + C_r) / (m v_d) + (l_f^2 C_f + l_r^2 C_r) / (I_zz v_d)) / 2,
  C per axle (two tires). At 70 km/h T_lat = 0.102 s: T_la = 1.02 s, a
  look-ahead of 19.8 m. The look-ahead distance grows with speed as v_d T_la.
- speed: tau_net = Kv (v0 - v) + Ks s, with s the along-track error (the
  reference's centre of gravity ahead of the car's, along the reference's
  heading), added to the reference's axle torques and split as the static
  loads (front l_r / L, rear l_f / L, as swerve's own controllers split a net
  torque; the actuator layer splits the sum again, drive on the front axle
  alone, brake by the brake balance). Faster than the reference, or ahead of it, tau_net is
  negative: it brakes. On the point mass s'' = -tau_net / (m r_e) the loop is
  critically damped at the lateral loop's pace 1 / T_la: Kv = 2 m r_e / T_la,
  Ks = m r_e / T_la^2 (the gains of swerve's Stanley PI, whose integral of
  the speed error is this s on a straight road; here s is measured, so the
  law needs no integrator).

The law holds no state: the same law serves any number of runs, in any order
(a region-of-attraction study runs one law from many initial errors).
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from swerve.control.controllers import Controller
from swerve.control.laws import Law
from swerve.control.reference import Reference
from swerve.vehicle import VehicleParams
from swerve.vehicle.state import PSI, STEER, TAU_F, TAU_R, V, X, Y

__all__ = ["LOOKAHEAD_DECADE", "PurePursuitController", "PurePursuitLaw", "lateral_time_constant", "pursuit_steer"]
__version__ = "0.1.0"

#: The look-ahead time over the car's lateral time constant (module docstring).
LOOKAHEAD_DECADE = 10.0
#: [m/s] Below this speed the lateral time constant is taken at it (the bicycle's modes grow without bound at 0).
SLOWEST_MPS = 1.0


def lateral_time_constant(speed_mps: float, params: VehicleParams) -> float:
    """T_lat [s]: 1 / the real part of the linear bicycle's lateral modes at `speed_mps` [m/s] on the car `params`."""
    c_front = c_rear = 2.0 * params.c_alpha  # per axle: two tires
    v = max(float(speed_mps), SLOWEST_MPS)
    sigma = 0.5 * (
        (c_front + c_rear) / (params.mass * v)
        + (params.lf**2 * c_front + params.lr**2 * c_rear) / (params.yaw_inertia * v)
    )
    return 1.0 / sigma


def pursuit_steer(rear_x: float, rear_y: float, heading: float, target, wheelbase: float) -> float:
    """Pure-pursuit steering [rad]: the Ackermann angle of the circle through
    the rear axle, tangent to `heading`, through `target`.

    `rear_x`, `rear_y` [m] is the rear axle, `heading` [rad] the pose's
    heading, `target` (x, y) [m] the look-ahead point, `wheelbase` [m] L:
    atan(2 L sin(alpha) / l), alpha the angle from the heading to the point, l
    its distance.
    """
    dx, dy = float(target[0]) - rear_x, float(target[1]) - rear_y
    distance = math.hypot(dx, dy)
    if distance < 1e-9:
        return 0.0
    alpha = math.atan2(dy, dx) - heading
    return math.atan(2.0 * wheelbase * math.sin(alpha) / distance)


class PurePursuitLaw(Law):
    """Pure pursuit plus the speed loop along one reference (module docstring); stateless.

    Parameters
    ----------
    reference : Reference
        The reference it was designed on (its own frame, from time 0).
    params : VehicleParams
        The car.
    lookahead_s : float
        T_la [s].
    kv, ks : float
        Speed and along-track gains [N m per m/s], [N m per m].
    identity : dict
        What designed it (JSON-ready).
    """

    def __init__(
        self, reference: Reference, params: VehicleParams, lookahead_s: float, kv: float, ks: float, identity: dict
    ):
        self.dt_s = float(reference.spec.dt_s)
        self.lookahead_s, self.kv, self.ks = float(lookahead_s), float(kv), float(ks)
        self.lr, self.wheelbase = params.lr, params.wheelbase
        self.front_share = params.lr / params.wheelbase
        states = reference.states
        self.centre = states[:, [X, Y]].copy()
        self.rear = self.centre - self.lr * np.column_stack([np.cos(states[:, PSI]), np.sin(states[:, PSI])])
        self.end_heading, self.end_speed = float(states[-1, PSI]), float(states[-1, V])
        self.ahead_rows = max(int(round(self.lookahead_s / self.dt_s)), 1)
        self.identity = identity

    def target(self, time_s: float, reference_state) -> tuple[float, float]:
        """The look-ahead point (x, y) [m] at the law's time `time_s` [s], in the
        frame of `reference_state` (placed).
        """
        last = self.rear.shape[0] - 1
        row = min(max(int(round(time_s / self.dt_s)), 0), last)
        shift_x = reference_state[X] - self.centre[row, 0]  # how the episode placed the reference (x and y shifted)
        shift_y = reference_state[Y] - self.centre[row, 1]
        ahead = row + self.ahead_rows
        x, y = self.rear[min(ahead, last)]
        if ahead > last:  # past the reference's end: straight on along its last heading, at its last speed
            run = (ahead - last) * self.dt_s * self.end_speed
            x, y = x + run * math.cos(self.end_heading), y + run * math.sin(self.end_heading)
        return x + shift_x, y + shift_y

    def command(self, time_s, state, reference_state, reference_input):
        """[delta_f, tau_f, tau_r] (rad, N m, N m): the module docstring's steering and speed loop.

        `time_s` is the time along the reference [s], `state` the car (8,),
        `reference_state` the placed reference (8,) and `reference_input` its
        inputs (3,) at that time (swerve's `Law.command`).
        """
        target = self.target(time_s, reference_state)
        psi, psi0 = float(state[PSI]), float(reference_state[PSI])
        car = pursuit_steer(
            state[X] - self.lr * math.cos(psi), state[Y] - self.lr * math.sin(psi), psi, target, self.wheelbase
        )
        on_reference = pursuit_steer(
            reference_state[X] - self.lr * math.cos(psi0),
            reference_state[Y] - self.lr * math.sin(psi0),
            psi0,
            target,
            self.wheelbase,
        )
        along = math.cos(psi0) * (reference_state[X] - state[X]) + math.sin(psi0) * (reference_state[Y] - state[Y])
        torque = self.kv * (float(reference_state[V]) - float(state[V])) + self.ks * along  # faster or ahead: brakes
        command = np.array(reference_input, dtype=np.float64)
        command[STEER] += car - on_reference
        command[TAU_F] += self.front_share * torque
        command[TAU_R] += (1.0 - self.front_share) * torque
        return command


class PurePursuitController(Controller):
    """Pure-pursuit steering and a speed loop on the net torque; the look-ahead
    and gain from the car (module docstring).
    """

    name = "pure-pursuit"

    def design(self, reference: Reference, params: VehicleParams) -> PurePursuitLaw:
        """The law for `reference` on the car `params`: T_la = 10 T_lat at the
        entry speed, the speed loop at 1 / T_la.
        """
        entry_mps = float(reference.states[0, V])
        lookahead_s = LOOKAHEAD_DECADE * lateral_time_constant(entry_mps, params)
        mass_radius = params.mass * params.wheel_radius
        kv, ks = 2.0 * mass_radius / lookahead_s, mass_radius / lookahead_s**2
        identity = {
            "controller": self.name,
            "package": {"name": "swerve-pure-pursuit", "version": __version__},
            "lookahead_s": lookahead_s,
            "lookahead_m": lookahead_s * entry_mps,
            "kv_nm_per_mps": kv,
            "ks_nm_per_m": ks,
            "reference": {"kind": reference.kind, **dataclasses.asdict(reference.spec)},
        }
        return PurePursuitLaw(reference, params, lookahead_s, kv, ks, identity)
