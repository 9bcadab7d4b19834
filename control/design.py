"""From a maneuver to a verified gain: reference, linearization, polytope, LMIs, checks (cached).

Design choice (README, "Controller design"). The paper's set-up as printed (full
model with wheel spin, strip [-40, -2]) has no solution: the wheel modes (about
-2 c_kappa r_e^2 / (I_wy v), -400 1/s at 70 km/h) would have to be pulled inside
the strip over the whole polytope. `PAPER_AS_PRINTED` keeps that set-up as a
negative control. The default, `DEFAULT_DESIGN` (= `ROBUST_DESIGN`), designs on
the reduced model (wheel spin eliminated by singular perturbation: it is 40
times faster than anything the controller moves), on steering and one net
torque (`torque_split`, docs/model-notes.md M20), over the reference and a
family of cars (`plant_family`: road friction, mass and yaw inertia, M22, less
the cars whose mu g is below the reference's peak acceleration), and
minimises the gain norm in the strip [-40, -1]. The right edge -1 instead of
the paper's -2 was chosen on measurement: a faster edge tracks a mismatched car
more closely but its larger gain saturates the tires from large errors, and
the region of attraction shrinks from +-4 m/s to +-1.25 m/s at -2
(`benchmarks/robustness.py`, README "Robustness"). Every design is checked by
`swerve.control.verify` on each car of its family before it is cached.
"""

from __future__ import annotations

import dataclasses
import hashlib
import itertools
import json
import math
import time

import numpy as np

from swerve.vehicle import INPUT_NAMES, VehicleParams

from . import cache, verify
from .actuators import ActuatorLimits, split_branches
from .linearize import SLOW, Linearization, linearize, reduce_wheels
from .polytope import TYPICAL_INPUT, TYPICAL_STATE, build_polytope
from .reference import ManeuverSpec, Reference, reference_maneuver, straight_reference
from .synthesis import OBJECTIVES, SynthesisInfeasible, synthesize
from .verify import PAPER_CASE_ERROR  # noqa: F401 (re-exported: the paper's initial error)

ERROR_STATE_NAMES = ("dv", "du", "dr", "domega_f", "domega_r", "x_L", "y_L", "dpsi")
MODELS = ("reduced", "full")
SECTORS = ("paper", "exact")
TORQUES = ("net", "independent")


@dataclasses.dataclass(frozen=True)
class DesignOptions:
    """How the gain is designed.

    Attributes
    ----------
    model : "reduced" (wheel spin eliminated, 6 states) or "full" (8 states)
    strip : (a, b) the LMI region a < Re z < b [1/s]
    objective : "min-gain" (minimise the gain bound) or "feasibility"
    sector : "paper" (constant diagonal K_sigma, midpoints of the slopes) or
        "exact" (the time-varying tangent of the saturations) for A~, B~ of the polytope
    stride : linearize every `stride`-th reference sample (10 = every 10 ms)
    torque : "net" (one net torque split between the axles as their static
        loads, `torque_split`) or "independent" (the paper: front and rear
        torques as two inputs)
    mu_scale, mass_scale, inertia_scale : (low, high)
        The family of cars the polytope covers besides the reference's time
        variation: road friction, mass and yaw inertia scaled within these
        ranges of the design car's (`plant_family`); (1.0, 1.0) for none
    verify_delay_s : float
        Transport delay [s] of the nonlinear verification run (`swerve.control.verify`)
    fixed_left_edge : bool
        Keep the strip's left edge as given (the paper's designs) instead of
        moving it past the polytope's fastest open-loop pole (`effective_strip`)
    """

    model: str = "reduced"
    strip: tuple = (-40.0, -1.0)
    objective: str = "min-gain"
    sector: str = "paper"
    stride: int = 10
    torque: str = "net"
    mu_scale: tuple = (0.6, 1.0)
    mass_scale: tuple = (0.8, 1.2)
    inertia_scale: tuple = (0.8, 1.2)
    verify_delay_s: float = 0.05
    fixed_left_edge: bool = False

    def __post_init__(self) -> None:
        if self.model not in MODELS:
            raise ValueError(f"model must be one of {', '.join(MODELS)}, got {self.model!r}")
        if self.objective not in OBJECTIVES:
            raise ValueError(f"objective must be one of {', '.join(OBJECTIVES)}, got {self.objective!r}")
        if self.sector not in SECTORS:
            raise ValueError(f"sector must be one of {', '.join(SECTORS)}, got {self.sector!r}")
        if self.torque not in TORQUES:
            raise ValueError(f"torque must be one of {', '.join(TORQUES)}, got {self.torque!r}")
        left, right = self.strip
        if not left < right < 0:
            raise ValueError(f"strip must satisfy a < b < 0, got {self.strip!r}")
        for name in ("mu_scale", "mass_scale", "inertia_scale"):
            low, high = getattr(self, name)
            if not 0.0 < low <= 1.0 <= high:
                raise ValueError(f"{name} must satisfy 0 < low <= 1 <= high, got {(low, high)!r}")
        if not 0.0 <= self.verify_delay_s <= 0.5:
            raise ValueError(f"verify_delay_s must lie in [0, 0.5] s, got {self.verify_delay_s!r}")


CRUISE_REFERENCE_S = 6.0  # [s] the straight reference's length: as long as a maneuver, for the same checks
_NOMINAL_CAR = {"mu_scale": (1.0, 1.0), "mass_scale": (1.0, 1.0), "inertia_scale": (1.0, 1.0)}
ROBUST_DESIGN = DesignOptions()
NOMINAL_DESIGN = DesignOptions(**_NOMINAL_CAR)
INDEPENDENT_TORQUES = DesignOptions(torque="independent", **_NOMINAL_CAR)
_PAPER = {"torque": "independent", "fixed_left_edge": True, **_NOMINAL_CAR}
PAPER_STRIP_REDUCED = DesignOptions(strip=(-40.0, -2.0), **_PAPER)
PAPER_AS_PRINTED = DesignOptions(model="full", strip=(-40.0, -2.0), objective="feasibility", **_PAPER)
DEFAULT_DESIGN = ROBUST_DESIGN

#: The designs by name (`--design`): what each is is in the README's controller section.
DESIGNS = {
    "robust": ROBUST_DESIGN,
    "nominal": NOMINAL_DESIGN,
    "independent": INDEPENDENT_TORQUES,
    "paper-strip": PAPER_STRIP_REDUCED,
    "paper-as-printed": PAPER_AS_PRINTED,
}


@dataclasses.dataclass(frozen=True)
class Design:
    """A synthesized and verified gain.

    Attributes
    ----------
    reference : Reference
    options : DesignOptions
    K : (3, 8) gain on the error state ERROR_STATE_NAMES (zero wheel-speed columns
        for the reduced model)
    report : dict, JSON-ready: parameters, solver, eigenvalue checks, the paper's case
    arrays : dict of ndarray, the export (vertices, A~(t), B~(t), ...)
    """

    reference: Reference
    options: DesignOptions
    K: np.ndarray
    report: dict
    arrays: dict

    @property
    def verified(self) -> bool:
        """Every check of `swerve.control.verify` passed on every car of the design's family, and those checks
        were made on this very gain (the report's `gain_sha256` is `gain_digest(K)`)."""
        verification = self.report["verification"]
        return bool(verification["passed"]) and verification.get("gain_sha256") == gain_digest(self.K)


def gain_digest(gain) -> str:
    """SHA-256 (hex) of the gain `gain` as float64 numbers: which gain a verification report speaks of."""
    return hashlib.sha256(np.ascontiguousarray(gain, dtype=np.float64).tobytes()).hexdigest()


def torque_split(params: VehicleParams) -> np.ndarray:
    """(3, 2) map from the design inputs [delta_f, tau_net] to [delta_f, tau_f, tau_r].

    The net torque is shared as the static axle loads, front l_r / L: at
    gentle braking both axles then use the same fraction of their grip. It is
    the actuator layer's brake balance; a driving net torque is put on the
    front axle alone by that layer (`swerve.control.actuators.split_net_torque`,
    applied to feed-forward and feedback summed), and the verification checks
    the gain on both branches (`_verify`). Designing on the net torque removes
    the front-minus-rear direction, which barely moves the car (the two torques
    reach it through the same longitudinal force) and which a gain-norm
    objective leaves large (docs/model-notes.md M19, M20).
    """
    front = params.lr / params.wheelbase
    return np.array([[1.0, 0.0], [0.0, front], [0.0, 1.0 - front]])


def _design_model(lin: Linearization, options: DesignOptions):
    k_sigma = lin.paper_slopes() if options.sector == "paper" else lin.sigma_jacobian
    a, b = lin.closed_sector(k_sigma)
    if options.model == "reduced":
        a, b = reduce_wheels(a, b)
        index = SLOW
    else:
        index = np.arange(len(ERROR_STATE_NAMES))
    return a, b, index


def _family_and_exclusions(params, options, peak_accel_mps2):
    family = [("nominal", params)]
    axes = [
        ("mu", "mu", options.mu_scale),
        ("mass", "mass", options.mass_scale),
        ("Izz", "yaw_inertia", options.inertia_scale),
    ]
    for corner in itertools.product(*[sorted(set(scale)) for _, _, scale in axes]):
        if all(factor == 1.0 for factor in corner):
            continue
        changes = {field: getattr(params, field) * factor for (_, field, _), factor in zip(axes, corner)}
        if "mu" in changes:
            changes["mu"] = min(changes["mu"], 2.0)
        label = ", ".join(f"{name} x{factor:g}" for (name, _, _), factor in zip(axes, corner) if factor != 1.0)
        family.append((label, params.replace(**changes)))
    if peak_accel_mps2 is None:
        return family, []
    peak = float(peak_accel_mps2)
    if not (math.isfinite(peak) and peak >= 0.0):
        raise ValueError(f"peak_accel_mps2 must be a finite number >= 0 or None, got {peak_accel_mps2!r}")
    kept, excluded = family[:1], []
    for label, plant in family[1:]:
        grip = plant.mu * plant.g
        if grip < peak:
            reason = f"mu g = {grip:.2f} m/s^2 below the reference's peak {peak:.2f} m/s^2"
            excluded.append({"plant": label, "mu": float(plant.mu), "reason": reason})
        else:
            kept.append((label, plant))
    return kept, excluded


def plant_family(
    params: VehicleParams, options: DesignOptions, peak_accel_mps2: float | None = None
) -> list[tuple[str, VehicleParams]]:
    """The cars a design must hold: the nominal `params` first, then every corner of the uncertainty box.

    The box scales road friction, mass and yaw inertia by `options.mu_scale`,
    `mass_scale` and `inertia_scale` (each a (low, high) pair); a pair (1, 1)
    adds no corner. Labels say how each car differs ("mu x0.6, mass x1.2, ...").

    Friction rule: with `peak_accel_mps2` [m/s^2], the reference's peak
    horizontal acceleration (`Reference.peak_accel_mps2`, the |(a_x, a_y)| the
    friction circle bounds), a corner whose mu g is below it is left out: its
    tires cannot give the acceleration the reference itself needs, so no
    controller could make that car follow the reference, and holding it would
    ask the design for the impossible (ISO 3888-2 at 56 km/h peaks at about
    0.86 g: the mu x0.6 corners drop out). The nominal car is never left out
    (a reference the design car cannot follow is the reference's fault: the
    maneuver library refuses such references). `family_exclusions` names the
    cars left out and why; None (the default) leaves none out.
    """
    return _family_and_exclusions(params, options, peak_accel_mps2)[0]


def family_exclusions(params: VehicleParams, options: DesignOptions, peak_accel_mps2: float | None) -> list[dict]:
    """The cars `plant_family(params, options, peak_accel_mps2)` leaves out, JSON-ready.

    One {"plant": label, "mu": road friction, "reason": "mu g = ... below the
    reference's peak ..."} per car, in the family's order; empty for a
    `peak_accel_mps2` of None.
    """
    return _family_and_exclusions(params, options, peak_accel_mps2)[1]


def torque_components(gain, params: VehicleParams) -> dict:
    """Split the torque rows of `gain` K (3, n) along the static-load distribution (`torque_split`) and across it.

    The net part moves the car; the opposed part (front against rear, same
    net torque) barely does (docs/model-notes.md M20). Returns the 2-norms of both.
    """
    direction = torque_split(params)[1:, 1]
    direction = direction / np.linalg.norm(direction)
    rows = gain[1:3]
    net = np.outer(direction, direction) @ rows
    return {"net_gain_norm": float(np.linalg.norm(net, 2)), "opposed_gain_norm": float(np.linalg.norm(rows - net, 2))}


def _verify(reference, family, linearizations, gain, options) -> tuple[dict, np.ndarray]:
    """The checks of `swerve.control.verify` on every car of the family.

    The linear checks run on the gain as the actuator layer applies it
    (`swerve.control.actuators.split_branches`): `linear` on the braking
    branch (the net torque shared by the brake balance; for a net-torque
    design, whose split is that balance, the gain itself) and `linear_drive`
    on the driving branch (the net torque on the front axle alone); a failure
    of the latter is named "drive branch: ...". The nonlinear runs go through
    the actuator layer itself. Returns the JSON-ready report (with `passed` and
    `failed`) and the frozen-time worst real part along the reference of each
    car on the braking branch (cars, T).
    """
    limits = ActuatorLimits()
    cars, failed, frozen_traces = [], [], []
    for (label, plant), lin in zip(family, linearizations):
        a_exact, b_exact = lin.exact()
        branches = split_branches(gain, plant, limits)
        linear = verify.linear_checks(lin.t, a_exact, b_exact, branches.get("brake", gain), options.strip)
        frozen_traces.append(linear.pop("_frozen_worst_real_t"))
        nonlinear = verify.nonlinear_check(reference, gain, plant, limits)
        failed += [f"{label}: {name}" for name in verify.verdict(linear, nonlinear)]
        car = {"plant": label, "linear": linear}
        if "drive" in branches:
            drive = verify.linear_checks(lin.t, a_exact, b_exact, branches["drive"], options.strip)
            drive.pop("_frozen_worst_real_t")
            failed += [f"{label}: drive branch: {name}" for name in verify.linear_verdict(drive)]
            car["linear_drive"] = drive
        cars.append({**car, "nonlinear": nonlinear})
    delayed = verify.nonlinear_check(reference, gain, family[0][1], limits, options.verify_delay_s)
    if not delayed["converged"]:
        failed.append(f"nominal with a {options.verify_delay_s * 1e3:g} ms delay: nonlinear_paper_case")
    thresholds = {
        "worst_direction_max_log10": cars[0]["linear"]["worst_direction_max_log10"],
        "transient_peak_max": verify.TRANSIENT_PEAK_MAX,
        "frozen_max_real": verify.FROZEN_FRACTION * options.strip[1],
    }
    report = {
        "passed": not failed,
        "failed": failed,
        "gain_sha256": gain_digest(gain),
        "thresholds": thresholds,
        "cars": cars,
        "delayed": {"delay_s": options.verify_delay_s, **delayed},
    }
    return report, np.array(frozen_traces)


OPEN_LOOP_MARGIN = 1.2


def effective_strip(strip, vertices_a) -> tuple[float, float]:
    """The LMI strip for the polytope `vertices_a` (N, n, n): the left edge
    kept OPEN_LOOP_MARGIN beyond its fastest pole.

    The open-loop lateral poles of a bicycle, about -2 (C_f + C_r) / (m v),
    move left as the car slows (down to -55 1/s at 5 m/s for the family's
    lightest car): a left edge that suits 70 km/h (the paper's -40) would make
    the LMIs pull fast, well-damped physical modes to the right, which no
    gain of bounded norm does, and they become infeasible at walking pace.
    Where the open-loop poles are inside the paper's edge the strip is as asked
    (docs/model-notes.md M21).
    """
    left, right = strip
    fastest = float(np.linalg.eigvals(vertices_a).real.min())
    return (min(left, OPEN_LOOP_MARGIN * fastest), right)


def _synthesize_fresh(reference, params, options):
    started = time.perf_counter()
    peak = reference.peak_accel_mps2
    family = plant_family(params, options, peak)
    linearizations = [linearize(reference, plant, stride=options.stride) for _, plant in family]
    models = [_design_model(lin, options) for lin in linearizations]
    index = models[0][2]
    a = np.concatenate([model[0] for model in models])  # the family's samples, one after the other in "time"
    b = np.concatenate([model[1] for model in models])
    names = [ERROR_STATE_NAMES[i] for i in index]
    y_row, dv_col, dpsi_col = names.index("y_L"), names.index("dv"), names.index("dpsi")
    if options.torque == "net":
        split = torque_split(params)
        b = b @ split
        input_names, input_scale = ("delta_f", "tau_net"), TYPICAL_INPUT[:2]
    else:
        split = np.eye(3)
        input_names, input_scale = INPUT_NAMES, TYPICAL_INPUT
    typical = np.concatenate([TYPICAL_STATE[index], input_scale])
    polytope = build_polytope(a, b, names, input_names, typical, [(y_row, dv_col), (y_row, dpsi_col)])
    strip = options.strip if options.fixed_left_edge else effective_strip(options.strip, polytope.A)
    synthesis = synthesize(polytope.A, polytope.B, strip, TYPICAL_STATE[index], input_scale, options.objective)
    gain = np.zeros((3, len(ERROR_STATE_NAMES)))
    gain[:, index] = split @ synthesis.K
    vertex_poles = np.linalg.eigvals(polytope.A + polytope.B @ synthesis.K)
    left, right = strip
    vertices_in_strip = bool(np.all((vertex_poles.real > left) & (vertex_poles.real < right)))
    if not vertices_in_strip:
        raise SynthesisInfeasible(
            f"the {synthesis.status} solution leaves some vertex poles outside the strip "
            f"[{left:g}, {right:g}] (Re in [{vertex_poles.real.min():.3g}, {vertex_poles.real.max():.3g}])"
        )
    verification, frozen_traces = _verify(reference, family, linearizations, gain, options)
    a_exact, b_exact = linearizations[0].exact()
    report = {
        "maneuver": dataclasses.asdict(reference.spec),
        "design": dataclasses.asdict(options),
        "strip": list(strip),
        "design_states": names,
        "design_inputs": list(input_names),
        "plants": [label for label, _ in family],
        "family_excluded": family_exclusions(params, options, peak),
        "vertices": polytope.vertex_count,
        "parameters": [
            {"entry": label, "lower": float(lo), "upper": float(hi), "score": None if np.isnan(s) else float(s)}
            for label, lo, hi, s in zip(polytope.labels, polytope.lower, polytope.upper, polytope.scores)
        ],
        "solver": synthesis.solver,
        "status": synthesis.status,
        "lmi_check": {"accepted_by": synthesis.acceptance, **synthesis.residuals},
        "solve_time_s": synthesis.solve_time_s,
        "design_time_s": time.perf_counter() - started,
        "gain_bound_scaled": synthesis.gain_bound,
        "gain_norm": float(np.linalg.norm(gain, 2)),
        "torque": {
            "front_share": float(split[1, 1]) if options.torque == "net" else None,
            **torque_components(gain, params),
        },
        "vertex_poles": {
            "real_min": float(vertex_poles.real.min()),
            "real_max": float(vertex_poles.real.max()),
            "in_strip": vertices_in_strip,
        },
        "verification": verification,
    }
    arrays = {
        "K": gain,
        "K_design": synthesis.K,
        "A_vertices": polytope.A,
        "B_vertices": polytope.B,
        "t": linearizations[0].t,
        "A_traj": a_exact,
        "B_traj": b_exact,
        "trajectory_worst_real": frozen_traces[0],
        "family_worst_real": frozen_traces,
        "slopes": linearizations[0].slopes,
        "paper_slopes": linearizations[0].paper_slopes(),
    }
    return gain, report, arrays


def _paper_case(reference, gain, params, limits):
    return {
        "initial_error": {"dv0_mps": 0.3, "du0_mps": 0.3},
        **verify.nonlinear_check(reference, gain, params, limits),
    }


def design_controller(
    spec: ManeuverSpec | None = None,
    params: VehicleParams | None = None,
    options: DesignOptions = DEFAULT_DESIGN,
    limits: ActuatorLimits | None = None,
    use_cache: bool = True,
    check_paper_case: bool = True,
) -> Design:
    """Reference, synthesis and verification for the lane change `spec`; from the disk cache when possible.

    Parameters
    ----------
    spec : ManeuverSpec, optional
        The maneuver; default `ManeuverSpec()` (the paper's case).
    params : VehicleParams, optional
        The car; default `VehicleParams()`.
    options : DesignOptions
        Design model, LMI strip [1/s], objective, sector; default `DEFAULT_DESIGN`.
    limits : ActuatorLimits, optional
        Limits for the paper's-case run; default `ActuatorLimits()`.
    use_cache : bool
        Read and write the disk cache (reference and design).
    check_paper_case : bool
        Add the nonlinear run from dv0 = du0 = 0.3 m/s to the report.

    Returns
    -------
    Design

    Raises
    ------
    swerve.control.synthesis.SynthesisInfeasible
        The LMIs have no solution for the requested region.
    RuntimeError
        No reference maneuver reaches the requested offset.
    """
    spec = spec or ManeuverSpec()
    params = params or VehicleParams()
    reference = reference_maneuver(spec, params, use_cache=use_cache)
    return design_on_reference(reference, params, options, limits, use_cache, check_paper_case)


def design_for_cruise(
    speed_mps: float,
    params: VehicleParams | None = None,
    dt_s: float = 1e-3,
    options: DesignOptions = DEFAULT_DESIGN,
    use_cache: bool = True,
) -> Design:
    """The same synthesis on a straight, constant-speed reference: the nominal lane-keeping gain.

    At `speed_mps` [m/s], on the car `params` (default `VehicleParams()`), the
    reference sampled every `dt_s` [s], designed with `options`; `use_cache`
    reads and writes the disk cache. No paper's-case run is made.
    """
    params = params or VehicleParams()
    reference = straight_reference(speed_mps, params, duration_s=CRUISE_REFERENCE_S, dt_s=dt_s)
    return design_on_reference(reference, params, options, None, use_cache, check_paper_case=False)


def design_on_reference(
    reference: Reference,
    params: VehicleParams,
    options: DesignOptions = DEFAULT_DESIGN,
    limits: ActuatorLimits | None = None,
    use_cache: bool = True,
    check_paper_case: bool = True,
) -> Design:
    """Synthesis and verification along `reference`, cached under a key of what determines it.

    `options` (`DesignOptions`) says how the gain is designed; `limits`
    (default `ActuatorLimits()`) applies to the paper's-case run that
    `check_paper_case` adds to the report; `use_cache` reads and writes the disk
    cache.
    """
    limits = limits or ActuatorLimits()
    started = time.perf_counter()
    key = cache.cache_key("design", reference_kind=reference.kind, spec=reference.spec, params=params, options=options)
    report_keys = ("verification", "strip", "torque", "family_excluded")
    needed = {"K": (3, len(ERROR_STATE_NAMES)), "report_json": cache.Field((), kind="json", json_keys=report_keys)}
    stored = cache.load(key, needed) if use_cache else None
    report = json.loads(str(stored.pop("report_json"))) if stored is not None else None
    verification = report.get("verification") if isinstance(report, dict) else None
    if stored is not None and (
        not isinstance(verification, dict) or verification.get("gain_sha256") != gain_digest(stored["K"])
    ):
        cache.discard(key, "its verification report is not of its gain")  # the checks must be of the gain returned
        stored = None
    if stored is not None:
        arrays = stored
        gain = arrays["K"]
        report["from_cache"] = True
    else:
        gain, report, arrays = _synthesize_fresh(reference, params, options)
        cache.store(key, {**arrays, "report_json": np.array(json.dumps(report))})
        report["from_cache"] = False
    report["cache_key"] = key
    if check_paper_case:
        report["paper_case"] = _paper_case(reference, gain, params, limits)
    report["total_time_s"] = time.perf_counter() - started
    return Design(reference, options, gain, report, arrays)
