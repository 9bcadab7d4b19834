"""Time-varying LQR along the reference: u = u0(t) + K(t) (x - x0(t)), K from a backward Riccati recursion.

Model. The exact Jacobians A(t), B(t) of the nonlinear model along the
reference, one per control tick, by central differences of
`swerve.vehicle.derivatives` with the steps of `swerve.control.linearize`
(the same matrices as `linearize(...).exact()`, which builds the LFT pieces
as well and costs 50 times more: 0.5 s against 10 ms for a 6 s reference at
120 Hz). The wheel spin is eliminated (`reduce_wheels`) and the two axle
torques are one net torque shared as the static loads (`torque_split`), as in
the LPV design, because:

- the wheel-spin modes (about -400 1/s at 70 km/h, faster as the car slows:
  a 2.5 ms time constant, a third of the 8.3 ms control period) are too fast
  for the control tick to act on and well damped on their own: feedback on
  them could only excite them, and their Bryson tolerance would be a number
  the convergence criterion does not give;
- the front-minus-rear torque direction barely moves the car (both reach it
  through the same longitudinal force, docs/model-notes.md M20), so the full
  model would spend design effort on a nearly uncontrollable input.

The gain on the 6 slow states and 2 inputs is mapped back to (3, 8) with zero
wheel-speed columns, as the LPV gain is.

Discretization and Riccati. Zero-order hold at the control period (exact
exponential of the augmented matrix [[A, B], [0, 0]] Tc), then the backward
discrete Riccati recursion over the reference's ticks, from the terminal cost
P_N of the infinite-horizon problem (`scipy.linalg.solve_discrete_are`) on the
last tick's model: the gain far from the end is the finite-horizon optimum, and
near the end it does not relax to zero but to the gain that keeps tracking the
straight coast that follows. Stage cost x'Qx + u'Ru per tick (the ZOH cross
terms of the sampled cost are left out: at 8 ms they change nothing). The
gains are designed for one control period (`LqrController(control_dt_s=...)`,
120 Hz by default, the scenario runner's rate); a loop run at another period
gets the gain of the tick its time falls in, a slightly different optimum.

Weights: Bryson's rule, Q_ii = 1 / x_i,tol^2, R_jj = 1 / u_j,tol^2, with one
rule for the tolerances, the same for every state the law is judged on:

- positions: x_L and y_L both get the lane margin (LANE_WIDTH_M - car
  width) / 2 = 1.1 m (the side of the car reaches the lane marking): an error
  of that size along or across the track is the same loss of clearance to a
  body around the car;
- rates and heading: the convergence box of the region-of-attraction study
  (`swerve.control.roa.CONVERGENCE_BOX`) scaled by the lane factor, the
  margin over the box's lateral entry: 22 on the default car. The box says
  how the errors weigh against each other; the margin says how large they
  may be on the way: v, u 1.1 m/s, r 0.22 rad/s, psi 0.22 rad;
- steering: mu N_f / C_alpha, the slip angle at which a front tire's linear
  force reaches its grip (N_f its static load, 0.069 rad on the default car):
  past it more steering gives no more lateral force, so the actuator's 0.6 rad
  would be a budget the car cannot use;
- net torque: 2000 N m, the smallest magnitude of the net-torque range (the
  front axle's drive limit; braking reaches 6000 N m).

History (changed twice, each time once, by a rule, never tuned per test). A
first rule, the box times 6 (the paper's 0.3 m/s initial speed errors over
the box's 0.05 m/s), tracked the nominal car, mu 0.6 and mass x1.2 as well, but
its steering loop (a closed-loop pole at -55 1/s) limit-cycled with the 50 ms
transport delay every design here is verified with; the loop holds that delay
from a factor 12 on, and the lane-margin factor (22) holds 100 ms
(docs/controllers-lqr-stanley.md). The second rule applied the factor 22 to
every entry of the box, x_L included: x_L's tolerance was then 4.4 m (the
box's 0.2 m times 22), four times y_L's, which left a slow along-track mode
(-0.2 1/s) that the convergence criterion (|x_L| <= 0.2 m at the end of the
6 s reference) does not wait for: LQR converged from 62 % of the shoot-out's
9 x 9 region-of-attraction grid, every miss along the track. It was changed
once, to the rule above (both positions at the lane margin), not tuned.

`LqrController`'s keywords `position_tolerance_m`, `rate_tolerance_factor`
and `steering_tolerance_scale` (its `tunable` space, for `swerve tune`)
replace the rule's numbers; their defaults are the rule.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
from scipy.linalg import expm, solve_discrete_are

from swerve.vehicle import N_INPUTS, N_STATES, VehicleParams, derivatives

from ..design import torque_split
from ..laws import Law
from ..linearize import INPUT_STEPS, SLOW, STATE_STEPS, reduce_wheels
from ..reference import Reference
from ..roa import CONVERGENCE_BOX
from .base import Controller

#: The control period the gains are designed for [s]: the scenario runner's default rate (120 Hz).
DEFAULT_CONTROL_DT_S = 1.0 / 120.0
#: The lane width the lateral budget is taken from [m]: the default road's (`RoadSpec.lane_width_m`).
LANE_WIDTH_M = 4.0
#: Net-torque tolerance [N m]: the smallest magnitude of the net-torque range (the front drive limit).
TORQUE_TOLERANCE_NM = 2000.0
#: The box's entries in the order of the reduced state [dv, du, dr, x_L, y_L, d psi].
_BOX_ORDER = ("v", "u", "r", "x_L", "y_L", "psi")


def steering_tolerance(params: VehicleParams) -> float:
    """The steering budget [rad]: mu N_f / C_alpha, the front slip angle where the linear tire force meets the grip."""
    front_load = 0.5 * params.mass * params.g * params.lr / params.wheelbase
    return params.mu * front_load / params.c_alpha


def tolerance_factor(params: VehicleParams) -> float:
    """The lane factor on `CONVERGENCE_BOX`: the lane margin (LANE_WIDTH_M - width) / 2 over the box's y_L (22 here)."""
    return position_tolerance(params) / CONVERGENCE_BOX["y_L"]


def position_tolerance(params: VehicleParams) -> float:
    """The Bryson tolerance of x_L and y_L [m]: the lane margin (LANE_WIDTH_M - width) / 2 (1.1 m here)."""
    return 0.5 * (LANE_WIDTH_M - params.width)


def state_tolerances(
    params: VehicleParams, position_tolerance_m: float | None = None, rate_tolerance_factor: float | None = None
) -> np.ndarray:
    """Bryson tolerances (6,) of the reduced state [dv, du, dr, x_L, y_L, d psi] [m/s, m/s, rad/s, m, m, rad].

    Parameters
    ----------
    params : VehicleParams
        The car designed for.
    position_tolerance_m : float or None
        x_L's and y_L's tolerance [m]; None for the rule, `position_tolerance`.
    rate_tolerance_factor : float or None
        The factor on the box's v, u, r and psi; None for the rule, `tolerance_factor`.
    """
    factor = tolerance_factor(params) if rate_tolerance_factor is None else float(rate_tolerance_factor)
    tolerances = factor * np.array([CONVERGENCE_BOX[name] for name in _BOX_ORDER])
    position = position_tolerance(params) if position_tolerance_m is None else float(position_tolerance_m)
    tolerances[[_BOX_ORDER.index("x_L"), _BOX_ORDER.index("y_L")]] = position
    return tolerances


def bryson_weights(
    params: VehicleParams,
    state_weight_scale: float = 1.0,
    position_tolerance_m: float | None = None,
    rate_tolerance_factor: float | None = None,
    steering_tolerance_scale: float = 1.0,
) -> tuple[np.ndarray, np.ndarray]:
    """Q (6, 6) and R (2, 2) on the reduced state and [delta_f, tau_net] by Bryson's rule (module docstring).

    Parameters
    ----------
    params : VehicleParams
        The car designed for.
    state_weight_scale : float
        Multiplies Q (1 for the rule; 0 for no state cost, the negative
        control: the gain is then zero).
    position_tolerance_m, rate_tolerance_factor : float or None
        Those of `state_tolerances` (None: the rule).
    steering_tolerance_scale : float
        Multiplies the steering tolerance `steering_tolerance` (1: the rule).
    """
    tolerances = state_tolerances(params, position_tolerance_m, rate_tolerance_factor)
    q = state_weight_scale * np.diag(1.0 / tolerances**2)
    steering = steering_tolerance_scale * steering_tolerance(params)
    r = np.diag([1.0 / steering**2, 1.0 / TORQUE_TOLERANCE_NM**2])
    return q, r


def jacobians(states, inputs, params: VehicleParams) -> tuple[np.ndarray, np.ndarray]:
    """A (N, 8, 8), B (N, 8, 3): central differences of the model at `states` (N, 8) and `inputs` (N, 3).

    The steps are those of `swerve.control.linearize`, so these are the
    matrices of `Linearization.exact()` (the Jacobians of the nonlinear model),
    without the LFT pieces that method also builds.
    """
    base = np.concatenate([states, inputs], axis=1)
    n, m = base.shape
    steps = np.concatenate([STATE_STEPS, INPUT_STEPS])
    plus = np.repeat(base[:, None, :], m, axis=1)
    minus = plus.copy()
    index = np.arange(m)
    plus[:, index, index] += steps
    minus[:, index, index] -= steps
    both = np.concatenate([plus, minus], axis=1).reshape(-1, m)
    f = derivatives(both[:, :N_STATES], both[:, N_STATES:], params).reshape(n, 2 * m, N_STATES)
    jac = np.transpose((f[:, :m] - f[:, m:]) / (2.0 * steps)[None, :, None], (0, 2, 1))
    return jac[:, :, :N_STATES], jac[:, :, N_STATES:]


def zoh(a, b, dt_s: float) -> tuple[np.ndarray, np.ndarray]:
    """Zero-order-hold discretization of batches a (N, n, n), b (N, n, m) over `dt_s` [s]: exp([[A, B], [0, 0]] dt)."""
    n, m = a.shape[-1], b.shape[-1]
    augmented = np.zeros(a.shape[:-2] + (n + m, n + m))
    augmented[..., :n, :n] = a
    augmented[..., :n, n:] = b
    phi = expm(augmented * dt_s)
    return phi[..., :n, :n], phi[..., :n, n:]


def riccati_gains(ad, bd, q, r, terminal) -> np.ndarray:
    """Backward discrete Riccati recursion: the gains K_k (N, m, n) of u_k = K_k x_k.

    Parameters
    ----------
    ad, bd : ndarray, (N, n, n), (N, n, m)
        x_{k+1} = A_k x_k + B_k u_k.
    q, r : ndarray, (n, n), (m, m)
        Stage cost x'Qx + u'Ru.
    terminal : ndarray, (n, n)
        P_N, the cost-to-go after the last step.
    """
    count = ad.shape[0]
    gains = np.empty((count, bd.shape[2], ad.shape[1]))
    p = terminal
    for k in range(count - 1, -1, -1):
        a, b = ad[k], bd[k]
        pb = p @ b
        gain = -np.linalg.solve(r + b.T @ pb, pb.T @ a)
        closed = a + b @ gain
        p = q + gain.T @ r @ gain + closed.T @ p @ closed  # Joseph form: stays symmetric and positive
        p = 0.5 * (p + p.T)
        gains[k] = gain
    return gains


class TimeVaryingGainLaw(Law):
    """u = u0(t) + K_k (x - x0(t)), K_k the gain of the control tick k = floor(t / Tc), the last one held after.

    Stateless: one instance may run any number of times. It is called from
    Python every tick (`static_gain` is None).
    """

    def __init__(self, gains, control_dt_s: float, identity: dict | None = None):
        gains = np.array(gains, dtype=np.float64)
        if gains.ndim != 3 or gains.shape[1:] != (N_INPUTS, N_STATES) or not np.all(np.isfinite(gains)):
            raise ValueError(f"the gains must be finite (N, {N_INPUTS}, {N_STATES}), got shape {gains.shape}")
        gains.setflags(write=False)
        self.gains = gains
        self.control_dt_s = float(control_dt_s)
        self.identity = dict(identity or {})

    def gain_at(self, time_s: float) -> np.ndarray:
        """K (3, 8) at `time_s` [s] along the reference (held before the first and after the last tick)."""
        k = int(math.floor(time_s / self.control_dt_s + 1e-6))
        return self.gains[min(max(k, 0), self.gains.shape[0] - 1)]

    def command(self, time_s, state, reference_state, reference_input):
        return reference_input + self.gain_at(time_s) @ (state - reference_state)


def _positive(value) -> bool:
    try:
        return 0.0 < float(value) < math.inf and not isinstance(value, bool)
    except (TypeError, ValueError):
        return False


class LqrController(Controller):
    """Time-varying LQR on the exact linearization along the reference (module docstring).

    Parameters
    ----------
    control_dt_s : float
        The control period the gains are designed and indexed for [s]; default
        `DEFAULT_CONTROL_DT_S` (120 Hz, the scenario runner's rate).
    state_weight_scale : float
        Multiplies Bryson's Q; 1 is the rule, 0 removes the state cost (the
        gain is then zero: open loop, the negative control).
    position_tolerance_m : float or None
        x_L's and y_L's Bryson tolerance [m]; None is the rule, the lane margin.
    rate_tolerance_factor : float or None
        The factor on the convergence box's v, u, r and psi; None is the rule, the lane factor.
    steering_tolerance_scale : float
        Multiplies the steering tolerance; 1 is the rule.
    """

    name = "lqr"
    #: What `swerve tune` may vary (`base.Controller.tunable`); the defaults above are the rule.
    tunable = {
        "position_tolerance_m": (0.2, 4.4, "log"),
        "rate_tolerance_factor": (5.0, 50.0, "log"),
        "steering_tolerance_scale": (0.3, 3.0, "log"),
    }

    def __init__(
        self,
        control_dt_s: float = DEFAULT_CONTROL_DT_S,
        state_weight_scale: float = 1.0,
        position_tolerance_m: float | None = None,
        rate_tolerance_factor: float | None = None,
        steering_tolerance_scale: float = 1.0,
    ):
        if not control_dt_s > 0.0:
            raise ValueError(f"control_dt_s must be positive, got {control_dt_s!r}")
        if not state_weight_scale >= 0.0:
            raise ValueError(f"state_weight_scale must be >= 0, got {state_weight_scale!r}")
        for name, value in (
            ("position_tolerance_m", position_tolerance_m),
            ("rate_tolerance_factor", rate_tolerance_factor),
            ("steering_tolerance_scale", steering_tolerance_scale),
        ):
            if value is not None and not _positive(value):
                raise ValueError(f"{name} must be a positive finite number, got {value!r}")
        self.control_dt_s = float(control_dt_s)
        self.state_weight_scale = float(state_weight_scale)
        self.position_tolerance_m = None if position_tolerance_m is None else float(position_tolerance_m)
        self.rate_tolerance_factor = None if rate_tolerance_factor is None else float(rate_tolerance_factor)
        self.steering_tolerance_scale = float(steering_tolerance_scale)

    def design(self, reference: Reference, params: VehicleParams) -> TimeVaryingGainLaw:
        """The gains K_k at every control tick along `reference` for the car `params` (a few tens of ms)."""
        ticks = max(int(math.floor(reference.t[-1] / self.control_dt_s + 1e-6)), 1)
        rows = np.round(np.arange(ticks) * self.control_dt_s / reference.spec.dt_s).astype(int)
        rows = np.minimum(rows, reference.t.size - 1)
        a, b = jacobians(reference.states[rows], reference.inputs[rows], params)
        split = torque_split(params)
        a_slow, b_slow = reduce_wheels(a, b)
        ad, bd = zoh(a_slow, b_slow @ split, self.control_dt_s)
        q, r = bryson_weights(
            params,
            self.state_weight_scale,
            self.position_tolerance_m,
            self.rate_tolerance_factor,
            self.steering_tolerance_scale,
        )
        if np.any(q):
            terminal = solve_discrete_are(ad[-1], bd[-1], q, r)
        else:
            terminal = np.zeros_like(q)  # no state cost: doing nothing is optimal, P = 0
        reduced = riccati_gains(ad, bd, q, r, terminal)
        gains = np.zeros((ticks, N_INPUTS, N_STATES))
        gains[:, :, SLOW] = split[None] @ reduced
        identity = {
            "controller": self.name,
            "control_dt_s": self.control_dt_s,
            "state_weight_scale": self.state_weight_scale,
            "state_tolerances": dict(
                zip(
                    _BOX_ORDER, state_tolerances(params, self.position_tolerance_m, self.rate_tolerance_factor).tolist()
                )
            ),
            "steering_tolerance_rad": self.steering_tolerance_scale * steering_tolerance(params),
            "reference": {"kind": reference.kind, **dataclasses.asdict(reference.spec)},
        }
        return TimeVaryingGainLaw(gains, self.control_dt_s, identity)
