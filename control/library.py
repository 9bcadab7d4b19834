"""The maneuver library: every avoidance reference and its verified gain, made before any episode.

An entry is a lane change to the left at an entry speed, a lateral offset, a
steering period and a braking level (`ManeuverSpec` with start 0 and
`LibraryGrid.settle_s` of straight driving after the steering): coasting
(brake 0), or braking at `LibraryGrid.braking_mps2` during the steering, for
the lane changes of `LibraryGrid.braking_lanes` lanes (docs/model-notes.md M28); and the emergency
lane changes (steering `shape` "emergency", trapezoid lobes, docs/model-notes.md M29) at
`LibraryGrid.emergency_periods_s` for `LibraryGrid.emergency_lanes` lanes. What determines its reference is the
car and the two steering amplitudes of the shooting (`reference.steering_profile`):
the library keeps those two numbers and rebuilds the reference (one
open-loop simulation, a few milliseconds) when it is needed. The gain (3, 8)
is kept as designed. Right-hand maneuvers are the mirror images
(y, psi, u, r and the steering change sign; `mirror_states`, `mirror_gain`),
which the build verifies entry by entry on the shot right-hand reference.

Each entry passes, besides the design's own checks (`swerve.control.verify`,
on every car of the design's family):

- **speed error**: the trigger takes the entry nearest in speed, so the car
  starts with a speed error of up to half a grid step (`LibraryGrid.speed_margins_kmh`); the
  nonlinear closed loop of every car of the family from that error (both
  signs) must converge (the region-of-attraction criterion). This is the
  check that the error stays inside the region of attraction: the region
  measured at 70 km/h (+-4 m/s, README) is wider than the 1.39 m/s of the
  default grid's 10 km/h steps, and the check is made at every entry (the
  grid is 5 km/h apart below 50 km/h, where the same error is a larger part
  of the speed);
- **friction**: the reference's peak acceleration |(a_x, a_y)| (the friction
  circle: braking and cornering share the grip) is at most FRICTION_USE mu g
  of the road (the rest of the grip is the controller's margin for
  corrections and for braking); an entry beyond it at mu = 1 is
  listed as "out-of-friction" and not designed.

An entry that fails the robust design (road friction down to 0.6 mu) is
tried again with a dry-road family (down to 0.8 mu) and then serves roads of
at least that friction only (`Entry.mu_low`). A tier whose family would leave
cars out for friction (their mu g below the reference's peak,
`swerve.control.design.plant_family`) is not tried: it would not hold the
friction its `mu_low` would claim. Entries that cannot be made are
kept in the library with their reason, never dropped.

Cruise gains (lane keeping) are kept on a speed grid too, each checked over
the speed interval it serves: the straight-driving loop is time-invariant, so
its closed-loop poles at the interval's ends, for every car of the family,
prove it.

The library records what determined it (format, grid, car, design options)
and a probe of the model (derivatives, saturations and a short simulation at
fixed points, `model_probe`): a library whose probe differs from the code's
is stale and is not used (`ManeuverLibrary.stale_reason`).
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import math
import time
from concurrent.futures import ProcessPoolExecutor
from multiprocessing import get_context
from pathlib import Path

import numpy as np

from swerve.common.atomic import open_written_whole
from swerve.vehicle import VehicleParams, derivatives, free_rolling_state, simulate

from .actuators import ActuatorLimits
from .cache import CONTENT_KEY, content_digest
from .design import (
    CRUISE_REFERENCE_S,
    DEFAULT_DESIGN,
    ERROR_STATE_NAMES,
    DesignOptions,
    design_on_reference,
    family_exclusions,
    plant_family,
)
from .linearize import linearize
from .reference import ManeuverSpec, Reference, build_reference, reference_maneuver, straight_reference
from .synthesis import SynthesisInfeasible
from .verify import FROZEN_FRACTION, PAPER_CASE_ERROR, nonlinear_check

# 2: entries carry their braking level and the peak of |(a_x, a_y)|; 3: the file carries the hash of its numbers;
# 4: entries carry their steering shape (a format-3 file's are all "sine": it is read, and lends its rows, as such)
LIBRARY_FORMAT = 4
READABLE_FORMATS = (3, 4)
DEFAULT_PATH = Path(__file__).resolve().parent / "data" / "maneuver-library.npz"
FRICTION_USE = 0.8
DRY_ROAD_DESIGN = dataclasses.replace(DEFAULT_DESIGN, mu_scale=(0.8, 1.0))
DESIGN_TIERS = (DEFAULT_DESIGN, DRY_ROAD_DESIGN)
MIRROR_STATES = np.array([1.0, -1.0, -1.0, 1.0, 1.0, 1.0, -1.0, -1.0])  # v, u, r, omega_f, omega_r, x, y, psi
MIRROR_INPUTS = np.array([-1.0, 1.0, 1.0])  # delta_f, tau_f, tau_r
MIRROR_TOLERANCE = 1e-6  # [m, rad]: the shot right-hand reference against the mirrored left-hand one
OFFSET_MATCH_M = 1e-3
STATUSES = ("ok", "out-of-friction", "no-reference", "infeasible", "unverified")


class LibraryError(ValueError):
    """A library file that cannot be used, or a grid that cannot be built; the message names why."""


def _grid_rule(name, values, low, high) -> tuple:
    values = tuple(float(v) for v in values)
    if not values:
        raise LibraryError(f"{name} must not be empty")
    for value in values:
        if not (math.isfinite(value) and low <= value <= high):
            raise LibraryError(f"{name} must lie in [{low:g}, {high:g}], got {value!r}")
    if len(set(values)) != len(values):
        raise LibraryError(f"{name} has repeated values: {values}")
    return tuple(sorted(values))


@dataclasses.dataclass(frozen=True)
class LibraryGrid:
    """The maneuvers a library holds.

    Attributes
    ----------
    speeds_kmh : entry speeds [km/h]
    lane_widths_m, lanes : lateral offsets are every lanes x lane width [m] (at most 12 m)
    periods_s : steering periods [s], sharp to gentle
    settle_s : straight driving after the steering, part of each reference [s]
    cruise_speeds_mps : speeds of the lane-keeping gains [m/s]
    dt_s : integration step of the references the build verifies [s]
    braking_mps2 : braking levels of the lane changes that brake during the steering [m/s^2] (may be empty)
    braking_lanes : how many lanes those move over (a subset of lanes)
    emergency_periods_s : periods of the emergency lane changes [s] (`reference.SHAPES`, docs/model-notes.md
        M29; may be empty): close enough that the sharpest within a road's friction budget is within 0.05-0.1 s
        of the budget itself
    emergency_lanes : how many lanes those move over (a subset of lanes)
    """

    speeds_kmh: tuple = (30.0, 35.0, 40.0, 45.0, 50.0, 60.0, 70.0, 80.0, 90.0, 100.0, 110.0, 120.0, 130.0)
    lane_widths_m: tuple = (3.0, 3.5, 3.75, 4.0)
    lanes: tuple = (1, 2)
    periods_s: tuple = (1.5, 1.75, 2.0, 2.5, 3.0)
    settle_s: float = 2.0
    cruise_speeds_mps: tuple = tuple(float(v) for v in range(5, 43))
    dt_s: float = 1.0 / 960.0
    # 3 m/s^2 (0.31 g) leaves the wettest road the robust design holds (mu 0.6: 0.8 mu g = 4.7 m/s^2 of grip)
    # room for the gentlest lane change (2.7-2.8 m/s^2 peak across in 3 s over 4 m): hypot(3, 2.8) = 4.1.
    # 1.5 m/s^2 takes less of the speed in a period: below 70 km/h, where the polytope of a lane change that
    # brakes at 3 m/s^2 grows too wide for the LMIs, it is designed and verified (issue 26)
    braking_mps2: tuple = (1.5, 3.0)
    braking_lanes: tuple = (1,)
    # 70 km/h on a dry road: 1.55 s is the budget's (0.8 g); 130 km/h: 1.45 s; mu 0.7: 1.8-1.9 s; mu 0.6: 2-2.2 s
    emergency_periods_s: tuple = (1.4, 1.5, 1.55, 1.6, 1.7, 1.8, 1.9, 2.0, 2.2)
    emergency_lanes: tuple = (1,)

    def __post_init__(self) -> None:
        set_ = lambda name, value: object.__setattr__(self, name, value)  # noqa: E731 (normalising a frozen field)
        set_("speeds_kmh", _grid_rule("speeds_kmh", self.speeds_kmh, 10.0, 200.0))
        set_("lane_widths_m", _grid_rule("lane_widths_m", self.lane_widths_m, 2.5, 5.0))
        set_("periods_s", _grid_rule("periods_s", self.periods_s, 1.5, 6.0))
        set_("cruise_speeds_mps", _grid_rule("cruise_speeds_mps", self.cruise_speeds_mps, 5.0, 60.0))
        lanes = tuple(sorted(set(self.lanes)))
        if not lanes or any(not isinstance(n, int) or isinstance(n, bool) or not 1 <= n <= 3 for n in lanes):
            raise LibraryError(f"lanes must be whole numbers in [1, 3], got {self.lanes!r}")
        set_("lanes", lanes)
        set_("braking_mps2", _grid_rule("braking_mps2", self.braking_mps2, 0.5, 8.0) if self.braking_mps2 else ())
        braking_lanes = tuple(sorted(set(self.braking_lanes)))
        if not set(braking_lanes) <= set(lanes):
            raise LibraryError(f"braking_lanes must be among lanes {lanes}, got {self.braking_lanes!r}")
        set_("braking_lanes", braking_lanes)
        emergency = self.emergency_periods_s
        set_("emergency_periods_s", _grid_rule("emergency_periods_s", emergency, 1.0, 6.0) if emergency else ())
        emergency_lanes = tuple(sorted(set(self.emergency_lanes)))
        if not set(emergency_lanes) <= set(lanes):
            raise LibraryError(f"emergency_lanes must be among lanes {lanes}, got {self.emergency_lanes!r}")
        set_("emergency_lanes", emergency_lanes)
        too_far = [n * w for n in lanes for w in self.lane_widths_m if n * w > 12.0]
        if too_far:
            raise LibraryError(f"lanes x lane_widths_m must stay within 12 m, got {max(too_far):g} m")
        if not (math.isfinite(self.settle_s) and 0.5 <= self.settle_s <= 10.0):
            raise LibraryError(f"settle_s must lie in [0.5, 10], got {self.settle_s!r}")
        if not 0.0 < self.dt_s <= 0.01:
            raise LibraryError(f"dt_s must lie in (0, 0.01], got {self.dt_s!r}")

    @property
    def offsets_m(self) -> tuple:
        return tuple(sorted({round(n * w, 6) for n in self.lanes for w in self.lane_widths_m}))

    @property
    def braking_offsets_m(self) -> tuple:
        """The offsets of the lane changes that brake (`braking_lanes` x lane widths) [m]."""
        return tuple(sorted({round(n * w, 6) for n in self.braking_lanes for w in self.lane_widths_m}))

    @property
    def emergency_offsets_m(self) -> tuple:
        """The offsets of the emergency lane changes (`emergency_lanes` x lane widths) [m]."""
        return tuple(sorted({round(n * w, 6) for n in self.emergency_lanes for w in self.lane_widths_m}))

    def points(self) -> list[tuple[float, float, float, float, str]]:
        """Every (speed [km/h], offset [m], period [s], brake [m/s^2], shape) entry of the grid: the coasting
        sine lane changes, those that brake, then the emergency ones."""
        coasting = [(s, o, p, 0.0, "sine") for s in self.speeds_kmh for o in self.offsets_m for p in self.periods_s]
        braking = [
            (s, o, p, b, "sine")
            for b in self.braking_mps2
            for s in self.speeds_kmh
            for o in self.braking_offsets_m
            for p in self.periods_s
        ]
        emergency = [
            (s, o, p, 0.0, "emergency")
            for s in self.speeds_kmh
            for o in self.emergency_offsets_m
            for p in self.emergency_periods_s
        ]
        return coasting + braking + emergency

    def speed_margins_kmh(self, speed_kmh) -> tuple[float, float]:
        """(below, above) [km/h]: how far under and over the grid speed `speed_kmh` a trigger can be and still take it.

        Half the gap to the neighbour on each side (the nearest entry is
        taken); at an end of the grid, half the gap to its one neighbour.
        """
        speeds = np.array(self.speeds_kmh)
        k = int(np.flatnonzero(np.isclose(speeds, speed_kmh))[0])
        gaps = np.diff(speeds)
        if not gaps.size:
            return 0.0, 0.0
        below = gaps[k - 1] / 2 if k > 0 else gaps[0] / 2
        above = gaps[k] / 2 if k < gaps.size else gaps[-1] / 2
        return float(below), float(above)

    @property
    def cruise_tolerance_mps(self) -> float:
        """How far from its grid speed a lane-keeping gain serves: half the widest gap [m/s]."""
        gaps = np.diff(self.cruise_speeds_mps)
        return float(gaps.max() / 2) if gaps.size else 0.0

    def maneuver(self, speed_kmh, offset_m, period_s, side="left", brake_mps2=0.0, shape="sine") -> ManeuverSpec:
        """The `ManeuverSpec` of a grid point: steering (and braking) from t = 0,
        `settle_s` of straight driving after it, the steering of `shape`.
        """
        return ManeuverSpec(
            speed_kmh=speed_kmh,
            offset_m=offset_m,
            side=side,
            start_s=0.0,
            period_s=period_s,
            duration_s=period_s + self.settle_s,
            dt_s=self.dt_s,
            brake_mps2=brake_mps2,
            shape=shape,
        )


@dataclasses.dataclass(frozen=True)
class Entry:
    """One lane change of the library (to the left; `ManeuverLibrary.reference` and `gain` mirror it).

    status is one of STATUSES; only "ok" entries have finite amplitudes and gain.
    brake_mps2 is its braking during the steering (0: coasting). mu_low is the
    lowest road friction the entry's design family holds. peak_accel_mps2 is
    the reference's largest |(a_x, a_y)|. shape is its steering's
    (`reference.SHAPES`: "sine" or "emergency").
    """

    speed_kmh: float
    offset_m: float
    period_s: float
    brake_mps2: float
    status: str
    reason: str
    amplitudes_rad: np.ndarray
    gain: np.ndarray
    mu_low: float
    peak_accel_mps2: float
    design_key: str | None
    shape: str = "sine"

    @property
    def key(self) -> tuple[float, float, float, float, str]:
        return (self.speed_kmh, self.offset_m, self.period_s, self.brake_mps2, self.shape)

    @property
    def usable(self) -> bool:
        return self.status == "ok"


def mirror_states(states) -> np.ndarray:
    """The mirror image y -> -y of states (..., 8) (or state errors in the same order)."""
    return np.asarray(states) * MIRROR_STATES


def mirror_gain(gain) -> np.ndarray:
    """The gain (3, 8) of the mirrored maneuver: S_u K S_x with the sign flips of MIRROR_INPUTS and MIRROR_STATES."""
    return MIRROR_INPUTS[:, None] * np.asarray(gain) * MIRROR_STATES[None, :]


def model_probe(params: VehicleParams) -> np.ndarray:
    """The model's outputs at fixed points: derivatives, saturations and a 0.5 s steering pulse (1-D array).

    A library is valid for the code whose probe equals the one recorded at its
    build (the physics that shaped its references and gains is the same).
    """
    rng = np.random.default_rng(3888)
    speeds = np.repeat([5.0, 15.0, 25.0, 35.0], 4)
    states = np.array([free_rolling_state(v, params) for v in speeds])
    states[:, 1] = rng.uniform(-1.0, 1.0, speeds.size)  # lateral speed [m/s]
    states[:, 2] = rng.uniform(-0.5, 0.5, speeds.size)  # yaw rate [rad/s]
    states[:, 3:5] *= rng.uniform(0.9, 1.1, (speeds.size, 2))  # wheel slip
    inputs = np.stack(
        [
            rng.uniform(-0.08, 0.08, speeds.size),
            rng.uniform(-2000, 1000, speeds.size),
            rng.uniform(-2000, 0, speeds.size),
        ],
        axis=1,
    )
    # h and sigma as lft_terms gives them (the same `_evaluate`), from the derivatives' kernel: a fresh machine
    # compiles no LFT kernel for the probe
    xdot, h, sigma = derivatives(states, inputs, params, return_saturations=True)
    pulse = np.zeros((480, 3))
    pulse[:240, 0] = 0.03
    end = simulate(free_rolling_state(20.0, params), pulse, 1.0 / 960.0, params).states[-1]
    return np.concatenate([xdot.ravel(), sigma.ravel(), h.ravel(), end])


def _speed_error_check(reference, gain, family, margins_mps) -> str | None:
    """None when every car of the family converges from the speed errors -margins[0]
    and +margins[1]; else what failed.
    """
    limits = ActuatorLimits()
    for label, plant in family:
        for speed_error in (-margins_mps[0], margins_mps[1]):
            error = np.zeros(len(ERROR_STATE_NAMES))
            error[0] = speed_error
            if not nonlinear_check(reference, gain, plant, limits, initial_error=error)["converged"]:
                return f"{label}: no convergence from a speed error of {speed_error:+.2f} m/s"
    return None


def _mirror_check(grid, entry_spec, reference, gain, params) -> str | None:
    """None when the shot right-hand reference is the mirror image and the mirrored gain tracks it like the left one."""
    right = reference_maneuver(dataclasses.replace(entry_spec, side="right"), params)
    mismatch = float(np.max(np.abs(right.states - mirror_states(reference.states))))
    if mismatch > MIRROR_TOLERANCE:
        return f"the right-hand reference differs from the mirrored left-hand one by {mismatch:.3g}"
    limits = ActuatorLimits()
    left_run = nonlinear_check(reference, gain, params, limits)
    right_run = nonlinear_check(right, mirror_gain(gain), params, limits, initial_error=mirror_states(PAPER_CASE_ERROR))
    if right_run["converged"] != left_run["converged"] or not math.isclose(
        right_run["max_lateral_error_after_2s_m"] or 0.0, left_run["max_lateral_error_after_2s_m"] or 0.0, abs_tol=1e-6
    ):
        return "the mirrored gain does not track the right-hand reference as the gain tracks the left-hand one"
    return None


def _failed_entry(point, status, reason, peak=math.nan) -> dict:
    speed, offset, period, brake, shape = point
    return {
        "speed_kmh": speed,
        "offset_m": offset,
        "period_s": period,
        "brake_mps2": brake,
        "shape": shape,
        "status": status,
        "reason": reason,
        "amplitudes_rad": [math.nan] * 2,
        "gain": None,
        "mu_low": math.nan,
        "peak_accel_mps2": peak,
        "design_key": None,
    }


def build_entry(
    grid: LibraryGrid,
    params: VehicleParams,
    speed_kmh,
    offset_m,
    period_s,
    brake_mps2=0.0,
    shape="sine",
    tiers=DESIGN_TIERS,
) -> dict:
    """Reference, designs tier by tier and the library's checks for one lane change (module docstring).

    The entry of `grid` at `speed_kmh` [km/h], `offset_m` [m], `period_s` [s],
    `brake_mps2` [m/s^2] (0: coasting) and steering `shape`, designed with each of `tiers` in
    turn until one passes; a row for `ManeuverLibrary.from_rows`.
    """
    point = (speed_kmh, offset_m, period_s, brake_mps2, shape)
    spec = grid.maneuver(speed_kmh, offset_m, period_s, brake_mps2=brake_mps2, shape=shape)
    if brake_mps2 * period_s >= speed_kmh / 3.6:
        return _failed_entry(
            point, "no-reference", f"braking at {brake_mps2:g} m/s^2 stops the car within the {period_s:g} s period"
        )
    try:
        reference = reference_maneuver(spec, params)
    except RuntimeError as error:
        return _failed_entry(point, "no-reference", str(error))
    peak = reference.peak_accel_mps2
    allowed = FRICTION_USE * params.mu * params.g
    if peak > allowed:
        reason = f"peak acceleration {peak:.2f} m/s^2 above {FRICTION_USE:g} mu g = {allowed:.2f} m/s^2"
        return _failed_entry(point, "out-of-friction", reason, peak)
    reasons, status = [], "infeasible"
    for tier in tiers:
        name = f"mu down to {tier.mu_scale[0] * params.mu:g}"
        excluded = family_exclusions(params, tier, peak)
        if excluded:  # the tier would not hold its lowest friction: `mu_low` would overstate what the entry serves
            reasons.append(f"{name}: {len(excluded)} cars of its family left out, {excluded[0]['reason']}")
            continue
        try:
            design = design_on_reference(reference, params, tier, check_paper_case=False)
        except SynthesisInfeasible as error:
            reasons.append(f"{name}: {error}")
            continue
        status = "unverified"
        if not design.verified:
            reasons.append(f"{name}: " + "; ".join(design.report["verification"]["failed"][:3]))
            continue
        family = plant_family(params, tier, peak)  # the design's own family
        margins = [m / 3.6 for m in grid.speed_margins_kmh(speed_kmh)]
        failure = _speed_error_check(reference, design.K, family, margins)
        failure = failure or _mirror_check(grid, spec, reference, design.K, params)
        if failure:
            reasons.append(f"{name}: {failure}")
            continue
        return {
            "speed_kmh": speed_kmh,
            "offset_m": offset_m,
            "period_s": period_s,
            "brake_mps2": brake_mps2,
            "shape": shape,
            "status": "ok",
            "reason": "; ".join(reasons),
            "amplitudes_rad": [float(a) for a in reference.amplitudes_rad],
            "gain": design.K.tolist(),
            "mu_low": tier.mu_scale[0] * params.mu,
            "peak_accel_mps2": peak,
            "design_key": design.report["cache_key"],
        }
    return _failed_entry(point, status, " | ".join(reasons), peak)


def cruise_poles_check(gain, speed_mps, tolerance_mps, params, options) -> str | None:
    """None when the lane-keeping loop's poles at speed +- tolerance are all left of FROZEN_FRACTION b, for every car.

    The loop of `gain` (3, 8) at `speed_mps` and `speed_mps` +- `tolerance_mps`
    [m/s], for every car of the family of `options`; else what failed.
    """
    bound = FROZEN_FRACTION * options.strip[1]
    for label, plant in plant_family(params, options):
        for speed in {max(speed_mps - tolerance_mps, 1.0), speed_mps, speed_mps + tolerance_mps}:
            straight = straight_reference(speed, plant, duration_s=0.02, dt_s=0.01)
            a, b = linearize(straight, plant, stride=1).exact()
            worst = float(np.linalg.eigvals(a[0] + b[0] @ gain).real.max())
            if worst > bound:
                return f"{label} at {speed:.2f} m/s: closed-loop pole at {worst:.3g} 1/s, right of {bound:g}"
    return None


def build_cruise(grid: LibraryGrid, params: VehicleParams, speed_mps, options=DEFAULT_DESIGN) -> dict:
    """The lane-keeping gain at `speed_mps`, checked over the interval of speeds it serves.

    The interval is `grid`'s cruise tolerance; the design uses `options`.
    """
    reference = straight_reference(speed_mps, params, duration_s=CRUISE_REFERENCE_S, dt_s=grid.dt_s)
    row = {"speed_mps": speed_mps, "status": "ok", "reason": "", "gain": None, "design_key": None}
    try:
        design = design_on_reference(reference, params, options, check_paper_case=False)
    except SynthesisInfeasible as error:
        return {**row, "status": "infeasible", "reason": str(error)}
    failure = None if design.verified else "; ".join(design.report["verification"]["failed"][:3])
    failure = failure or cruise_poles_check(design.K, speed_mps, grid.cruise_tolerance_mps, params, options)
    if failure:
        return {**row, "status": "unverified", "reason": failure}
    return {**row, "gain": design.K.tolist(), "design_key": design.report["cache_key"]}


def _single_thread_blas() -> None:
    from threadpoolctl import threadpool_limits

    threadpool_limits(1)  # 8 x 8 matrices: threads only contend (README, "Performance")


def _run_task(task):
    kind, grid, params, values = task
    return build_entry(grid, params, *values) if kind == "entry" else build_cruise(grid, params, *values)


def determinants(grid: LibraryGrid, params: VehicleParams, probe: np.ndarray) -> dict:
    """What determines a library (JSON-ready); its hash and that of its numbers make the library's identity.

    The format, the `grid`, the car, the design tiers, the friction use and
    the hash of the model's `probe` (`model_probe`).
    """
    return {
        "format": LIBRARY_FORMAT,
        "grid": dataclasses.asdict(grid),
        "params": dataclasses.asdict(params),
        "designs": [dataclasses.asdict(tier) for tier in DESIGN_TIERS],
        "friction_use": FRICTION_USE,
        "probe_sha256": hashlib.sha256(np.round(probe, 6).tobytes()).hexdigest(),
    }


def _same_making(grid: LibraryGrid, params: VehicleParams, probe: np.ndarray, other: ManeuverLibrary) -> bool:
    """Whether `other` was made by the code, car, design tiers and friction use `grid` and `params` are built with,
    with the same reference length and step: then its rows of the points both grids hold are what a build makes."""
    mine = json.loads(json.dumps(determinants(grid, params, probe)))  # tuples as the stored JSON has them: lists
    theirs = other.meta["determinants"]
    same = theirs["format"] in READABLE_FORMATS  # a format-3 library's rows are those of sine lane changes
    same = same and all(mine[key] == theirs[key] for key in ("params", "designs", "friction_use", "probe_sha256"))
    return same and (other.grid.settle_s, other.grid.dt_s) == (grid.settle_s, grid.dt_s)


def reusable_rows(
    grid: LibraryGrid, params: VehicleParams, reuse: ManeuverLibrary, probe: np.ndarray | None = None
) -> tuple[dict, dict]:
    """The rows of `reuse` a build of `grid` for `params` would make again: ({point: entry row}, {speed: cruise row}).

    Both empty when `reuse` was made otherwise (`_same_making`; `probe`: the code's `model_probe`, computed
    when not given). An entry's row depends on its point, the car, the tiers,
    the reference length and step, and the speed errors its check starts from (`LibraryGrid.speed_margins_kmh`,
    from the neighbouring speeds); a cruise row on its speed and the tolerance it is checked over. Rows whose
    determinants all match are taken; every other point is built.
    """
    if not _same_making(grid, params, model_probe(params) if probe is None else probe, reuse):
        return {}, {}
    entries, points = {}, set(grid.points())
    for entry in reuse.entries:
        if entry.key not in points or entry.speed_kmh not in reuse.grid.speeds_kmh:
            continue
        if grid.speed_margins_kmh(entry.speed_kmh) != reuse.grid.speed_margins_kmh(entry.speed_kmh):
            continue
        row = {**dataclasses.asdict(entry), "amplitudes_rad": entry.amplitudes_rad.tolist()}
        row["gain"] = None if not entry.usable else entry.gain.tolist()
        entries[entry.key] = row
    cruise = {}
    if grid.cruise_tolerance_mps == reuse.grid.cruise_tolerance_mps:
        for row in reuse.cruise:
            if row["speed_mps"] in grid.cruise_speeds_mps:
                gain = row["gain"]
                cruise[row["speed_mps"]] = {**row, "gain": None if np.isnan(gain).any() else gain.tolist()}
    return entries, cruise


def build_library(
    grid: LibraryGrid | None = None,
    params: VehicleParams | None = None,
    workers=1,
    progress=None,
    reuse: ManeuverLibrary | None = None,
):
    """Every entry and cruise gain of `grid` for the car `params`, on `workers` processes; a `ManeuverLibrary`.

    `progress(done, total)` is called as results arrive. Designs come from (and
    go to) the design cache, so a rebuild that extends a grid designs only the
    new entries. `reuse`: a library whose rows a build would make again
    (`reusable_rows`: the same code, car and tiers) lends them, and only the
    other points are built; the meta records how many were taken and from which.
    """
    grid = grid or LibraryGrid()
    params = params or VehicleParams()
    started = time.perf_counter()
    probe = model_probe(params)
    lent_entries, lent_cruise = reusable_rows(grid, params, reuse, probe) if reuse is not None else ({}, {})
    tasks = [("cruise", grid, params, (v,)) for v in grid.cruise_speeds_mps if v not in lent_cruise]
    tasks += [("entry", grid, params, point) for point in grid.points() if point not in lent_entries]
    results = [*lent_cruise.values(), *lent_entries.values()]
    if workers <= 1:
        _single_thread_blas()
        for k, task in enumerate(tasks):
            results.append(_run_task(task))
            if progress:
                progress(k + 1, len(tasks))
    else:
        with ProcessPoolExecutor(workers, mp_context=get_context("spawn"), initializer=_single_thread_blas) as pool:
            for k, result in enumerate(pool.map(_run_task, tasks)):
                results.append(result)
                if progress:
                    progress(k + 1, len(tasks))
    order = {point: k for k, point in enumerate(grid.points())}
    cruise = sorted((r for r in results if "speed_mps" in r), key=lambda r: r["speed_mps"])
    entries = sorted(
        (r for r in results if "speed_mps" not in r),
        key=lambda r: order[(r["speed_kmh"], r["offset_m"], r["period_s"], r["brake_mps2"], r["shape"])],
    )
    from swerve.common.provenance import software_identity

    meta = {
        "determinants": determinants(grid, params, probe),
        "built_by": software_identity(),
        "build_time_s": time.perf_counter() - started,
        "workers": workers,
        "reused": None
        if reuse is None
        else {"from": reuse.identity, "entries": len(lent_entries), "cruise": len(lent_cruise)},
    }
    return ManeuverLibrary.from_rows(meta, entries, cruise, probe)


def _gain_array(row) -> np.ndarray:
    return np.full((3, 8), np.nan) if row["gain"] is None else np.asarray(row["gain"], dtype=np.float64)


class ManeuverLibrary:
    """A built library: look-ups by speed, offset and period, and the references they rebuild."""

    def __init__(
        self, meta: dict, entries: list[Entry], cruise: list[dict], probe: np.ndarray, content_sha256: str | None = None
    ):
        self.meta = meta
        self.entries = entries
        self.cruise = cruise
        self.probe = probe
        # a format-3 grid has no emergency lane changes: its missing fields are empty, not today's defaults
        stored_grid = {"emergency_periods_s": (), **meta["determinants"]["grid"]}
        self.grid = LibraryGrid(**{k: tuple(v) if isinstance(v, list) else v for k, v in stored_grid.items()})
        self.params = VehicleParams(**meta["determinants"]["params"])
        # the hash of the library's numbers: checked against the file by `load`, else computed from them
        self.content_sha256 = content_sha256 or content_digest(self._arrays())
        determined = json.dumps(meta["determinants"], sort_keys=True) + self.content_sha256
        self.identity = hashlib.sha256(determined.encode()).hexdigest()[:16]
        self._index = {e.key: e for e in entries}
        self._cruise_speeds = np.array([row["speed_mps"] for row in cruise])
        self._references: dict = {}

    @classmethod
    def from_rows(cls, meta, entry_rows, cruise_rows, probe, content_sha256=None):
        entries = [
            Entry(
                float(r["speed_kmh"]),
                float(r["offset_m"]),
                float(r["period_s"]),
                float(r["brake_mps2"]),
                r["status"],
                r["reason"],
                np.asarray(r["amplitudes_rad"], dtype=np.float64),
                _gain_array(r),
                float(r["mu_low"]),
                float(r["peak_accel_mps2"]),
                r["design_key"],
                r.get("shape", "sine"),  # a format-3 row has none: every one of them is a sine
            )
            for r in entry_rows
        ]
        cruise = [{**row, "gain": _gain_array(row)} for row in cruise_rows]
        return cls(meta, entries, cruise, np.asarray(probe, dtype=np.float64), content_sha256)

    # -- storage ------------------------------------------------------------------------------
    def _arrays(self) -> dict[str, np.ndarray]:
        """What the file holds besides the hash: the JSON document (meta, entries and cruise rows without their
        gains), the gains, the lane-keeping gains and the model probe."""
        rows = [
            {**dataclasses.asdict(e), "amplitudes_rad": e.amplitudes_rad.tolist(), "gain": None} for e in self.entries
        ]
        if self.meta["determinants"]["format"] == 3:  # its rows had no shape (all sine): its numbers stay its own
            rows = [{k: v for k, v in row.items() if k != "shape"} for row in rows]
        cruise = [{**row, "gain": None} for row in self.cruise]
        document = {**self.meta, "entries": rows, "cruise": cruise}
        return {
            "meta_json": np.array(json.dumps(document, allow_nan=True, sort_keys=True)),
            "gains": np.array([e.gain for e in self.entries], dtype=np.float64).reshape(-1, 3, 8),
            "cruise_gains": np.array([row["gain"] for row in self.cruise], dtype=np.float64).reshape(-1, 3, 8),
            "probe": np.asarray(self.probe, dtype=np.float64),
        }

    def save(self, path: Path) -> None:
        """Write the library to `path` (.npz, no pickles) atomically, with the hash of its numbers
        (`swerve.control.cache.content_digest`), which `load` checks."""
        arrays = self._arrays()
        with open_written_whole(Path(path)) as handle:
            np.savez_compressed(handle, **arrays, **{CONTENT_KEY: np.array(content_digest(arrays))})

    @classmethod
    def load(cls, path: Path | None = None) -> ManeuverLibrary:
        """The library at `path` (default: the one shipped with the package, `DEFAULT_PATH`).

        Raises LibraryError naming what is wrong with the file: unreadable, of another format, or with numbers
        that do not match the hash stored with them (changed after the build).
        """
        path = Path(path or DEFAULT_PATH)
        try:
            with np.load(path, allow_pickle=False) as data:
                arrays = {name: data[name] for name in ("meta_json", "gains", "cruise_gains", "probe")}
                stored = str(data[CONTENT_KEY]) if CONTENT_KEY in data.files else None
                document = json.loads(str(arrays["meta_json"]))
                gains, cruise_gains, probe = arrays["gains"], arrays["cruise_gains"], arrays["probe"]
        except FileNotFoundError:
            raise LibraryError(
                f"no maneuver library at {path} (build one with `swerve precompute --out {path}`)"
            ) from None
        except Exception as error:  # whatever numpy, zipfile or json make of damaged bytes (BadZipFile, EOFError)
            raise LibraryError(f"{path} is not a maneuver library: {type(error).__name__}: {error}") from None
        if not isinstance(document, dict) or document.get("determinants", {}).get("format") not in READABLE_FORMATS:
            found = document.get("determinants", {}).get("format") if isinstance(document, dict) else None
            readable = " and ".join(map(str, READABLE_FORMATS))
            raise LibraryError(f"{path} has library format {found!r}, this version reads {readable}")
        if stored != content_digest(arrays):
            raise LibraryError(
                f"{path}: its numbers do not match the hash stored with them (changed after the build); "
                "rebuild it with `swerve precompute`"
            )
        entries, cruise = document.pop("entries"), document.pop("cruise")
        if gains.shape != (len(entries), 3, 8) or cruise_gains.shape != (len(cruise), 3, 8):
            raise LibraryError(f"{path}: the gain arrays do not match the entry lists")
        for row, gain in zip(entries, gains):
            row["gain"] = gain.tolist() if row["status"] == "ok" else None
        for row, gain in zip(cruise, cruise_gains):
            row["gain"] = gain.tolist() if row["status"] == "ok" else None
        return cls.from_rows(document, entries, cruise, probe, stored)

    # -- validity -----------------------------------------------------------------------------
    def stale_reason(self) -> str | None:
        """None when the model code gives the probe recorded at the build; else why the library is stale.

        Probed once per library object: the code does not change within a process.
        """
        if not hasattr(self, "_stale"):
            now = model_probe(self.params)
            same = now.shape == self.probe.shape and np.allclose(now, self.probe, rtol=1e-9, atol=1e-12)
            self._stale = (
                None
                if same
                else ("the vehicle model's code has changed since the library was built (rebuild: swerve precompute)")
            )
        return self._stale

    def serves(self, params: VehicleParams, options: DesignOptions = DEFAULT_DESIGN) -> str | None:
        """None when the library's gains hold the car `params` designed with `options`; else why not."""
        if options != DEFAULT_DESIGN:
            return "the controller's design options differ from the library's"
        if params.replace(mu=self.params.mu) != self.params:
            return "the car differs from the library's (besides road friction)"
        if not self.params.mu * DEFAULT_DESIGN.mu_scale[0] <= params.mu <= self.params.mu:
            return (
                f"road friction {params.mu:g} is outside the library's "
                f"{self.params.mu * DEFAULT_DESIGN.mu_scale[0]:g}-{self.params.mu:g}"
            )
        return self.stale_reason()

    # -- look-ups -----------------------------------------------------------------------------
    def at(self, speed_kmh, offset_m, period_s, brake_mps2=0.0, shape="sine") -> Entry:
        """The entry of the grid point itself (whatever its status); KeyError when the grid has no such point."""
        return self._index[(float(speed_kmh), float(offset_m), float(period_s), float(brake_mps2), shape)]

    def entry(self, speed_mps, offset_m, period_s, road_mu, brake_mps2=0.0, shape="sine") -> Entry | None:
        """The usable entry for a lane change at `speed_mps` [m/s] of `offset_m`
        [m] in `period_s` [s] on a road of `road_mu`, its steering of `shape`.

        The nearest grid speed (within `grid.speed_margins_kmh` of it); the offset,
        period and braking `brake_mps2` [m/s^2] as on the grid. None when there
        is none, when it could not be made, when its design family does not
        reach down to `road_mu`, or when its peak |(a_x, a_y)| exceeds
        FRICTION_USE road_mu g.
        """
        speeds = np.array(self.grid.speeds_kmh)
        nearest = float(speeds[np.argmin(np.abs(speeds - speed_mps * 3.6))])
        below, above = self.grid.speed_margins_kmh(nearest)
        if not -below - 1e-9 <= speed_mps * 3.6 - nearest <= above + 1e-9:
            return None
        offsets = np.array(self.grid.offsets_m)
        matches = offsets[np.abs(offsets - offset_m) <= OFFSET_MATCH_M]
        if not matches.size:
            return None
        found = self._index.get((nearest, float(matches[0]), float(period_s), float(brake_mps2), shape))
        if found is None or not found.usable or road_mu < found.mu_low - 1e-12:
            return None
        if found.peak_accel_mps2 > FRICTION_USE * road_mu * self.params.g:
            return None
        return found

    def reference(self, entry: Entry, side: str, dt_s: float) -> Reference:
        """The entry's reference to `side`, rebuilt from its amplitudes at step `dt_s` (kept once built)."""
        key = (*entry.key, side, dt_s)
        if key not in self._references:
            spec = self.grid.maneuver(
                entry.speed_kmh, entry.offset_m, entry.period_s, side, entry.brake_mps2, entry.shape
            )
            spec = dataclasses.replace(spec, dt_s=dt_s)
            sign = 1.0 if side == "left" else -1.0
            self._references[key] = build_reference(spec, self.params, sign * entry.amplitudes_rad)
        return self._references[key]

    def gain(self, entry: Entry, side: str) -> np.ndarray:
        return entry.gain if side == "left" else mirror_gain(entry.gain)

    def cruise_gain(self, speed_mps) -> tuple[np.ndarray, dict] | None:
        """The lane-keeping gain for `speed_mps` and its row: the nearest grid speed, the slowest below it."""
        if not self._cruise_speeds.size:
            return None
        wanted = max(float(speed_mps), float(self._cruise_speeds.min()))
        k = int(np.argmin(np.abs(self._cruise_speeds - wanted)))
        row = self.cruise[k]
        if abs(row["speed_mps"] - wanted) > self.grid.cruise_tolerance_mps + 1e-9 or row["status"] != "ok":
            return None
        return row["gain"], row

    # -- what it holds ------------------------------------------------------------------------
    def counts(self) -> dict:
        return {status: sum(e.status == status for e in self.entries) for status in STATUSES}

    def describe(self) -> list[str]:
        """Lines for a person: the grid, the counts, a coverage table and every entry that could not be made."""
        grid = self.grid
        counts = self.counts()
        dry = sum(e.usable and e.mu_low > self.params.mu * DEFAULT_DESIGN.mu_scale[0] + 1e-9 for e in self.entries)
        lines = [
            f"maneuver library {self.identity} (format {self.meta['determinants']['format']}), built by swerve "
            f"{self.meta['built_by']['version']} ({self.meta['built_by']['source_sha256']}); "
            f"its numbers match their hash {self.content_sha256[:16]}",
            f"  speeds {', '.join(f'{v:g}' for v in grid.speeds_kmh)} km/h (a trigger takes the nearest; "
            "each entry is verified from the speed errors that brings)",
            f"  offsets {', '.join(f'{v:g}' for v in grid.offsets_m)} m; "
            f"periods {', '.join(f'{v:g}' for v in grid.periods_s)} s; "
            + (
                f"emergency periods {', '.join(f'{v:g}' for v in grid.emergency_periods_s)} s; "
                if grid.emergency_periods_s
                else ""
            )
            + f"settle {grid.settle_s:g} s; left and right (mirrored)",
            f"  {len(self.entries)} lane changes: "
            + ", ".join(f"{n} {status}" for status, n in counts.items() if n)
            + (f" ({dry} of the ok ones for dry roads only)" if dry else ""),
            f"  {sum(r['status'] == 'ok' for r in self.cruise)} of {len(self.cruise)} lane-keeping gains ok "
            f"({grid.cruise_speeds_mps[0]:g}-{grid.cruise_speeds_mps[-1]:g} m/s)",
        ]
        tables = [(0.0, grid.offsets_m, grid.periods_s, "sine", "coasting")]
        tables += [
            (brake, grid.braking_offsets_m, grid.periods_s, "sine", f"braking at {brake:g} m/s^2")
            for brake in grid.braking_mps2
        ]
        if grid.emergency_periods_s:
            tables.append((0.0, grid.emergency_offsets_m, grid.emergency_periods_s, "emergency", "emergency"))
        for brake, offsets, periods, shape, label in tables:
            width = max(12, 2 + max(len("/".join(f"{p:g}" for p in periods)), 1))
            lines.append(f"  usable periods [s] per speed (rows) and offset (columns), dry road, {label}:")
            lines.append("    km/h " + "".join(f"{o:>{width}g}" for o in offsets))
            for speed in grid.speeds_kmh:
                cells = []
                for offset in offsets:
                    held = [self._index.get((speed, offset, p, brake, shape)) for p in periods]
                    ok = [f"{entry.period_s:g}" for entry in held if entry is not None and entry.usable]
                    cells.append(f"{'/'.join(ok) or '-':>{width}}")
                lines.append(f"    {speed:4g} " + "".join(cells))
        failed = [e for e in self.entries if not e.usable] + [r for r in self.cruise if r["status"] != "ok"]
        if failed:
            lines.append("  not made:")
        for item in failed:
            if isinstance(item, Entry):
                braking = f", braking {item.brake_mps2:g} m/s^2" if item.brake_mps2 else ""
                braking += ", emergency" if item.shape == "emergency" else ""
                lines.append(
                    f"    {item.speed_kmh:g} km/h, {item.offset_m:g} m, {item.period_s:g} s{braking}: "
                    f"{item.status}: {item.reason}"
                )
            else:
                lines.append(f"    cruise {item['speed_mps']:g} m/s: {item['status']}: {item['reason']}")
        return lines
