"""The open-loop avoidance reference (paper section II-C, "reference trajectory").

A double lane change with zero wheel torque: the steering is one sine period,
a half-sine lobe towards the avoidance side then one back, with the two lobe
amplitudes found by shooting on the nonlinear model so that the car ends
`offset_m` to the side with its heading back to zero. The paper's case is
70 km/h, 6 m, to the left (+y in our frame).

A lane change may also brake (`ManeuverSpec.brake_mps2`): a constant brake
torque m a r_e during the steering, split as the static axle loads like every
brake here, the steering shot for the slowing car (docs/model-notes.md M28).

The emergency lane change (`ManeuverSpec.shape` "emergency", docs/model-notes.md
M29) is not a sine: each lobe is a trapezoid, the steering ramped at
EMERGENCY_STEER_RATE_RADPS to its amplitude and held there, so that the lateral
acceleration rises at once and stays near its peak (a bang-bang-like lateral
profile: all of it towards the side, then all of it back), shot in the same
way. For the same peak it reaches the offset at the obstacle sooner; the library
holds it on a grid of periods close to the friction budget.
"""

from __future__ import annotations

import dataclasses
import functools
import math

import numpy as np
from scipy.optimize import root

from swerve.vehicle import VehicleParams, derivatives, free_rolling_state, simulate

from . import cache
from .actuators import axle_torques

SIDES = ("left", "right")
SHAPES = ("sine", "emergency")
#: [rad/s] The emergency lane change's steering rate on its ramps: 3/4 of the actuator's 0.8 rad/s
#: (`swerve.control.actuators.ActuatorLimits`), the rest left to the feedback's corrections.
EMERGENCY_STEER_RATE_RADPS = 0.6


class _SteeredSpec:
    """What every reference spec shares: its entry speed, side and step checks and the derived sign and steps."""

    def _check_common(self) -> None:
        if not (math.isfinite(self.speed_kmh) and 10.0 <= self.speed_kmh <= 200.0):
            raise ValueError(f"speed_kmh must lie in [10, 200], got {self.speed_kmh!r}")
        if self.side not in SIDES:
            raise ValueError(f"side must be one of {', '.join(SIDES)}, got {self.side!r}")
        if not 0.0 < self.dt_s <= 0.01:
            raise ValueError(f"dt_s must lie in (0, 0.01], got {self.dt_s!r}")

    @property
    def sign(self) -> float:
        return 1.0 if self.side == "left" else -1.0

    @property
    def steps(self) -> int:
        return int(round(self.duration_s / self.dt_s))


@dataclasses.dataclass(frozen=True)
class ManeuverSpec(_SteeredSpec):
    """What determines a reference maneuver.

    Attributes
    ----------
    speed_kmh : float
        Entry speed [km/h]; the car starts free rolling, straight, at y = 0.
    offset_m : float
        Lateral displacement at the end [m], in [0, 12]; 0 is straight driving.
    side : str
        "left" (+y) or "right" (-y).
    start_s, period_s, duration_s : float
        Steering start, sine period (both lobes), total length of the reference [s].
    dt_s : float
        Integration step of the reference [s]; closed loops run at this step.
    brake_mps2 : float
        Braking during the steering [m/s^2], in [0, 10]: a brake torque of
        m brake_mps2 r_e on the wheels from start_s to start_s + period_s (the
        car slows by about that plus its drag), none after; 0 coasts, as in the paper.
    shape : str
        The steering's shape over its period (`steering_profile`): "sine", the paper's two half-sine lobes, or
        "emergency", two trapezoids ramped at EMERGENCY_STEER_RATE_RADPS.
    """

    speed_kmh: float = 70.0
    offset_m: float = 6.0
    side: str = "left"
    start_s: float = 0.5
    period_s: float = 3.0
    duration_s: float = 6.0
    dt_s: float = 1e-3
    brake_mps2: float = 0.0
    shape: str = "sine"

    def __post_init__(self) -> None:
        self._check_common()
        if self.shape not in SHAPES:
            raise ValueError(f"shape must be one of {', '.join(SHAPES)}, got {self.shape!r}")
        if not (math.isfinite(self.offset_m) and 0.0 <= self.offset_m <= 12.0):
            raise ValueError(f"offset_m must lie in [0, 12], got {self.offset_m!r}")
        if not (math.isfinite(self.brake_mps2) and 0.0 <= self.brake_mps2 <= 10.0):
            raise ValueError(f"brake_mps2 must lie in [0, 10], got {self.brake_mps2!r}")
        if not (0.0 <= self.start_s and self.period_s > 0.0 and self.start_s + self.period_s <= self.duration_s):
            raise ValueError("the steering (start_s + period_s) must end within duration_s")


@dataclasses.dataclass(frozen=True)
class Reference:
    """A reference trajectory T(t): states, inputs and saturations along it.

    Attributes
    ----------
    spec : ManeuverSpec
    amplitudes_rad : ndarray (2,)
        Steering amplitudes of the first and second lobe (signed).
    t : ndarray (T + 1,)
        Time [s].
    states : ndarray (T + 1, 8)
        x0(t), including the pose (x0, y0, psi0).
    inputs : ndarray (T + 1, 3)
        u0(t); the last row repeats the one before (held).
    sigma, h, xdot : ndarray (T + 1, 6), (T + 1, 6), (T + 1, 8)
        sigma0(t), h0(t) and x0'(t) (eq. 11-13) at each state.
    kind : str
        "lane-change" (the shooting of `reference_maneuver`) or "straight" (constant-speed
        cruise of `straight_reference`); with `spec` it identifies the reference.
    """

    spec: ManeuverSpec
    amplitudes_rad: np.ndarray
    t: np.ndarray
    states: np.ndarray
    inputs: np.ndarray
    sigma: np.ndarray
    h: np.ndarray
    xdot: np.ndarray
    kind: str = "lane-change"

    @functools.cached_property  # the decision asks it of every lane change it tries: computed once
    def peak_lateral_accel_mps2(self) -> float:
        ay = self.xdot[:, 1] + self.states[:, 2] * self.states[:, 0]
        return float(np.max(np.abs(ay)))

    @functools.cached_property
    def peak_accel_mps2(self) -> float:
        """The largest horizontal acceleration of the body [m/s^2], |(a_x, a_y)|: what the friction circle bounds."""
        ax = self.xdot[:, 0] - self.states[:, 2] * self.states[:, 1]
        ay = self.xdot[:, 1] + self.states[:, 2] * self.states[:, 0]
        return float(np.max(np.hypot(ax, ay)))


def steering_profile(t, amplitudes, start_s, period_s, shape="sine"):
    """One steering period from `start_s`: the first lobe scaled by amplitudes[0], the second by amplitudes[1].

    Steering angle [rad] at times `t` [s] (array_like), for `amplitudes` (2,)
    [rad], a start `start_s` [s] and a period `period_s` [s]; zero outside
    the period. With both amplitudes positive the car steers left, then right.
    `shape` "sine": each lobe a half sine. "emergency": each lobe a trapezoid
    of half the period whose ramps take the steering to its amplitude at
    EMERGENCY_STEER_RATE_RADPS (the larger amplitude sets them; each at most
    half the lobe, a triangle then), held in between.
    """
    t = np.asarray(t, dtype=np.float64)
    phase = (t - start_s) / period_s
    if shape == "emergency":
        half = 0.5 * period_s
        ramp = min(0.5 * half, max(abs(float(a)) for a in amplitudes) / EMERGENCY_STEER_RATE_RADPS)
        ramp = max(ramp, 1e-6)
        local = np.where(phase < 0.5, t - start_s, t - start_s - half)
        trapezoid = np.clip(np.minimum(local, half - local) / ramp, 0.0, 1.0)
        wave = np.where(phase < 0.5, trapezoid, -trapezoid)
    else:
        wave = np.sin(2.0 * np.pi * phase)
    first = (phase >= 0.0) & (phase < 0.5)
    second = (phase >= 0.5) & (phase < 1.0)
    return np.where(first, amplitudes[0] * wave, 0.0) + np.where(second, amplitudes[1] * wave, 0.0)


def brake_torques(brake_mps2: float, params: VehicleParams) -> tuple[float, float]:
    """(front, rear) wheel torques [N m] that brake the car by about `brake_mps2` [m/s^2]: m a r_e, split lr : lf.

    The actuator layer's brake balance (`swerve.control.actuators.axle_torques`),
    the static load split, as the brake in lane of the scenarios: each axle's
    share of the force is its share of the load, so both tires use the same
    part of their grip on a level road before load transfer.
    """
    return axle_torques(-params.mass * brake_mps2 * params.wheel_radius, params)


def _inputs(spec: ManeuverSpec, amplitudes, params: VehicleParams) -> np.ndarray:
    t = spec.dt_s * np.arange(spec.steps)
    steer = steering_profile(t, amplitudes, spec.start_s, spec.period_s, spec.shape)
    inputs = np.stack([steer, np.zeros_like(steer), np.zeros_like(steer)], axis=1)
    if spec.brake_mps2 > 0.0:
        steering = (t >= spec.start_s) & (t < spec.start_s + spec.period_s)
        inputs[steering, 1:] = brake_torques(spec.brake_mps2, params)
    return inputs


def _shoot(spec: ManeuverSpec, params: VehicleParams) -> np.ndarray:
    x0 = free_rolling_state(spec.speed_kmh / 3.6, params)
    target = spec.sign * spec.offset_m

    def miss(amplitudes):
        end = simulate(x0, _inputs(spec, amplitudes, params), spec.dt_s, params).states[-1]
        return np.array([end[6] - target, 10.0 * end[7]])  # 0.1 rad of heading weighs like 1 m

    # A first guess from the linear response: y at the end scales with the amplitude.
    probe = 0.01
    y_probe = simulate(x0, _inputs(spec, [probe, probe], params), spec.dt_s, params).states[-1, 6]
    guess = probe * target / y_probe
    solution = root(miss, [guess, guess], method="hybr", options={"xtol": 1e-12})
    residual = miss(solution.x)
    if not (solution.success or np.max(np.abs(residual)) < 1e-6):
        raise RuntimeError(
            f"no two-lobe steering reaches {spec.offset_m:g} m in {spec.period_s:g} s at {spec.speed_kmh:g} km/h "
            f"(the closest ends {residual[0]:+.2f} m and {residual[1] / 10:+.3f} rad off; a slower car needs "
            "a longer period or a smaller offset)"
        )
    if np.max(np.abs(residual)) > 1e-5:
        raise RuntimeError(f"reference shooting ended {residual[0]:.3g} m / {residual[1] / 10:.3g} rad off target")
    return solution.x


def reference_maneuver(spec: ManeuverSpec | None = None, params: VehicleParams | None = None, use_cache=True):
    """The reference for `spec` on the car `params`, from the disk cache when possible.

    `spec` defaults to `ManeuverSpec()` (the paper's case), `params` to
    `VehicleParams()`; `use_cache` False recomputes the shooting and neither
    reads nor writes the cache. Raises RuntimeError when no steering profile
    reaches the target (e.g. an offset beyond what the tires can give in the time
    allowed).
    """
    spec = spec or ManeuverSpec()
    params = params or VehicleParams()
    memo = (spec, params, str(cache.cache_dir()))
    if use_cache and memo in _BUILT:
        return _BUILT[memo]
    key = cache.cache_key("reference", spec=spec, params=params)
    stored = cache.load(key, {"amplitudes_rad": (2,)}) if use_cache else None
    if stored is not None:
        amplitudes = stored["amplitudes_rad"]
    else:
        amplitudes = _shoot(spec, params)
        cache.store(key, {"amplitudes_rad": amplitudes})
    reference = build_reference(spec, params, amplitudes)
    _BUILT[memo] = reference
    return reference


#: References built in this process, per cache folder (rebuilding one from its cached amplitudes
#: costs a 6 s simulation).
_BUILT: dict = {}


def cruise_inputs(speed_mps: float, params: VehicleParams) -> tuple[np.ndarray, np.ndarray]:
    """Straight driving at constant `speed_mps` [m/s]: the steady state (8,) and the inputs (3,) holding it.

    The front axle drives against drag and rolling resistance (the rear only
    brakes); the wheel speeds include the small drive slip. Solved on the
    nonlinear model (v' = omega_f' = omega_r' = 0).
    """
    state = free_rolling_state(speed_mps, params)

    def residual(z):
        trial = state.copy()
        trial[3], trial[4] = z[0], z[1]
        return derivatives(trial, np.array([0.0, z[2], 0.0]), params)[[0, 3, 4]]

    resist = 0.5 * params.air_density * params.drag_area * speed_mps**2 + params.rolling_coeff * params.mass * params.g
    solution = root(residual, [state[3], state[4], resist * params.wheel_radius], method="hybr", tol=1e-12)
    # hybr may report "not making good progress" once it is down at rounding noise: judge the residual itself
    if not (solution.success or np.max(np.abs(residual(solution.x))) < 1e-8):
        raise RuntimeError(f"no steady cruise at {speed_mps:.2f} m/s: {solution.message}")
    state[3], state[4] = solution.x[0], solution.x[1]
    return state, np.array([0.0, solution.x[2], 0.0])


def straight_reference(speed_mps: float, params: VehicleParams, duration_s: float, dt_s: float) -> Reference:
    """Constant-speed straight driving along y = 0 (the nominal lane-keeping reference).

    At `speed_mps` [m/s] for `duration_s` [s], sampled every `dt_s` [s], with the
    inputs of `cruise_inputs`; `Reference.kind` is "straight".
    """
    state, inputs = cruise_inputs(speed_mps, params)
    steps = int(round(duration_s / dt_s))
    t = dt_s * np.arange(steps + 1)
    states = np.repeat(state[None], steps + 1, axis=0)
    states[:, 5] = speed_mps * t
    held = np.repeat(inputs[None], steps + 1, axis=0)
    xdot, h, sigma = _terms(states, held, params)
    spec = ManeuverSpec(
        speed_kmh=speed_mps * 3.6, offset_m=0.0, start_s=0.0, period_s=duration_s, duration_s=duration_s, dt_s=dt_s
    )
    return Reference(spec, np.zeros(2), t, states, held, sigma, h, xdot, kind="straight")


def build_reference(spec: ManeuverSpec, params: VehicleParams, amplitudes) -> Reference:
    """The reference of `spec` on the car `params` for the steering `amplitudes` (2,) [rad] (one open-loop run)."""
    inputs = _inputs(spec, amplitudes, params)
    x0 = free_rolling_state(spec.speed_kmh / 3.6, params)
    run = simulate(x0, inputs, spec.dt_s, params)
    held = np.vstack([inputs, inputs[-1:]])
    xdot, h, sigma = _terms(run.states, held, params)
    return Reference(spec, np.asarray(amplitudes), run.t, run.states, held, sigma, h, xdot)


def _terms(states, inputs, params) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(x', h, sigma) at every row: the numbers `lft_terms` gives (the same `_evaluate`), from the derivatives'
    kernel, which a run compiles anyway: a fresh machine's first run compiles no LFT kernel for its references."""
    return derivatives(states, inputs, params, return_saturations=True, check_convergence=False)
