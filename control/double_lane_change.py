"""The out-and-back reference: a lane change to the side, a stretch there, and a lane change back.

The same construction as the single lane change of `swerve.control.reference`
(paper section II-C), done twice: each lane change is one sine period of
steering, two half-sine lobes, and the four lobe amplitudes are found together
by shooting on the nonlinear model so that the car is `offset_m` to the side
with its heading straight when the way back begins, and back on its start line,
heading straight, at the end. The wheel torque is constant, `drive_torque_nm`
on the front axle: 0 coasts (ISO 3888-2 releases the throttle), the steady
cruise torque of the entry speed holds the throttle (ISO 3888-1). The ISO
tracks (`swerve.scenarios.drive.track_drive`) choose the timings.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
from scipy.optimize import root

from swerve.vehicle import VehicleParams, free_rolling_state, lft_terms, simulate

from . import cache
from .reference import Reference, _SteeredSpec, steering_profile

KIND = "double-lane-change"


@dataclasses.dataclass(frozen=True)
class DoubleLaneChangeSpec(_SteeredSpec):
    """What determines an out-and-back reference.

    Attributes
    ----------
    speed_kmh : float
        Entry speed [km/h]; the car starts free rolling, straight, at y = 0.
    offset_m : float
        Lateral displacement of the stretch between the lane changes [m], in (0, 12].
    side : str
        "left" (+y) or "right" (-y): the side of the first lane change.
    out_start_s, out_period_s : float
        Start and sine period of the first lane change's steering [s].
    back_start_s, back_period_s : float
        Start and sine period of the lane change back [s]; it starts after the first ends.
    duration_s : float
        Length of the reference [s].
    drive_torque_nm : float
        Constant front-axle torque [N m] (0: coasting).
    dt_s : float
        Integration step [s]; closed loops run at this step.
    """

    speed_kmh: float
    offset_m: float
    side: str
    out_start_s: float
    out_period_s: float
    back_start_s: float
    back_period_s: float
    duration_s: float
    drive_torque_nm: float = 0.0
    dt_s: float = 1e-3

    def __post_init__(self) -> None:
        self._check_common()
        if not (math.isfinite(self.offset_m) and 0.0 < self.offset_m <= 12.0):
            raise ValueError(f"offset_m must lie in (0, 12], got {self.offset_m!r}")
        if not (0.0 <= self.out_start_s and self.out_period_s > 0 and self.back_period_s > 0):
            raise ValueError("steering starts must be >= 0 and periods > 0")
        if self.back_start_s < self.out_start_s + self.out_period_s - 1e-12:
            raise ValueError("the lane change back must start after the first one ends")
        if self.back_start_s + self.back_period_s > self.duration_s + 1e-12:
            raise ValueError("the lane change back must end within duration_s")

    @property
    def back_start_step(self) -> int:
        return int(round(self.back_start_s / self.dt_s))


def inputs(spec: DoubleLaneChangeSpec, amplitudes) -> np.ndarray:
    """(T, 3) inputs of `spec`: the two lane changes' steering for `amplitudes` (4,) [rad] and the constant torque."""
    t = spec.dt_s * np.arange(spec.steps)
    steer = steering_profile(t, amplitudes[:2], spec.out_start_s, spec.out_period_s)
    steer = steer + steering_profile(t, amplitudes[2:], spec.back_start_s, spec.back_period_s)
    return np.stack([steer, np.full_like(steer, spec.drive_torque_nm), np.zeros_like(steer)], axis=1)


def _start(spec: DoubleLaneChangeSpec, params: VehicleParams) -> np.ndarray:
    return free_rolling_state(spec.speed_kmh / 3.6, params)


def shoot(spec: DoubleLaneChangeSpec, params: VehicleParams, guess=None) -> np.ndarray:
    """The four lobe amplitudes [rad] of `spec` (module docstring); RuntimeError when no steering reaches the targets.

    `guess` (4,) starts the search (a neighbouring timing's solution); by
    default it comes from the linear response to a small probe.
    """
    x0 = _start(spec, params)
    target, middle = spec.sign * spec.offset_m, spec.back_start_step

    def miss(amplitudes):
        states = simulate(x0, inputs(spec, amplitudes), spec.dt_s, params).states
        # 0.1 rad of heading weighs like 1 m
        return np.array([states[middle, 6] - target, 10.0 * states[middle, 7], states[-1, 6], 10.0 * states[-1, 7]])

    if guess is None:
        probe = 0.01
        y_probe = simulate(x0, inputs(spec, [probe, probe, 0.0, 0.0]), spec.dt_s, params).states[middle, 6]
        scale = probe * target / y_probe
        guess = [scale, scale, -scale, -scale]
    solution = root(miss, guess, method="hybr", options={"xtol": 1e-12})
    residual = miss(solution.x)
    if np.max(np.abs(residual)) > 1e-5 or not np.all(np.abs(solution.x) < 0.6):
        raise RuntimeError(
            f"no out-and-back steering reaches {spec.offset_m:g} m at {spec.speed_kmh:g} km/h with lane changes of "
            f"{spec.out_period_s:.2f} s and {spec.back_period_s:.2f} s (the closest misses by "
            f"{np.max(np.abs(residual[[0, 2]])):.2f} m)"
        )
    return solution.x


def build(spec: DoubleLaneChangeSpec, params: VehicleParams, amplitudes) -> Reference:
    """The reference of `spec` for the steering `amplitudes` (4,) [rad] (one open-loop run); kind `KIND`."""
    held_inputs = inputs(spec, amplitudes)
    run = simulate(_start(spec, params), held_inputs, spec.dt_s, params)
    held = np.vstack([held_inputs, held_inputs[-1:]])
    terms = lft_terms(run.states, held, params)
    return Reference(
        spec, np.asarray(amplitudes), run.t, run.states, held, terms["sigma"], terms["h"], terms["xdot"], kind=KIND
    )


def double_lane_change(spec: DoubleLaneChangeSpec, params: VehicleParams, guess=None) -> Reference:
    """The reference of `spec` on the car `params`, its amplitudes from the disk cache when they were shot before.

    `guess` (4,) starts a fresh shooting (`shoot`).
    """
    key = cache.cache_key(KIND, spec=spec, params=params)
    stored = cache.load(key, {"amplitudes_rad": (4,)})
    if stored is not None:
        amplitudes = stored["amplitudes_rad"]
    else:
        amplitudes = shoot(spec, params, guess)
        cache.store(key, {"amplitudes_rad": amplitudes})
    return build(spec, params, amplitudes)
