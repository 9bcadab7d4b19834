"""From a maneuver to a verified gain: reference, linearization, polytope, LMIs, checks (cached).

Design choice (README, "Controller design"). The paper's set-up as printed (full
model with wheel spin, strip [-40, -2]) has no solution: the wheel modes (about
-2 c_kappa r_e^2 / (I_wy v), -400 1/s at 70 km/h) would have to be pulled inside
the strip over the whole polytope. (With the Dugoff slip sign of eq. 5b as
printed it was feasible at every vertex and unstable along the reference.)
`PAPER_AS_PRINTED` keeps that set-up as a negative control. The default, `DEFAULT_DESIGN`, designs on the
reduced model (wheel spin eliminated by singular perturbation: it is 40 times
faster than anything the controller moves) and minimises the gain norm in the
strip [-40, -1]. The right edge -1 instead of the paper's -2 was chosen on
measurement: at -2 the gain is several times larger, saturates the tires and
the actuators, and the region of attraction shrinks from +-2 m/s to
+-0.5 m/s (`swerve roa`, README table); at -1 the paper's case is still within
3 mm of the reference after 2 s.
"""

from __future__ import annotations

import dataclasses
import json
import time

import numpy as np

from swerve.vehicle import INPUT_NAMES, VehicleParams

from . import cache
from .actuators import ActuatorLimits
from .tracking import RAN, simulate_tracking
from .linearize import SLOW, Linearization, linearize, reduce_wheels
from .polytope import TYPICAL_INPUT, TYPICAL_STATE, build_polytope
from .reference import ManeuverSpec, Reference, reference_maneuver, straight_reference
from .synthesis import OBJECTIVES, SynthesisInfeasible, synthesize

ERROR_STATE_NAMES = ("dv", "du", "dr", "domega_f", "domega_r", "x_L", "y_L", "dpsi")
MODELS = ("reduced", "full")
SECTORS = ("paper", "exact")
PAPER_CASE_ERROR = np.array([0.3, 0.3, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0])  # dv0 = du0 = 0.3 m/s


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
    """

    model: str = "reduced"
    strip: tuple = (-40.0, -1.0)
    objective: str = "min-gain"
    sector: str = "paper"
    stride: int = 10

    def __post_init__(self) -> None:
        if self.model not in MODELS:
            raise ValueError(f"model must be one of {', '.join(MODELS)}, got {self.model!r}")
        if self.objective not in OBJECTIVES:
            raise ValueError(f"objective must be one of {', '.join(OBJECTIVES)}, got {self.objective!r}")
        if self.sector not in SECTORS:
            raise ValueError(f"sector must be one of {', '.join(SECTORS)}, got {self.sector!r}")
        left, right = self.strip
        if not left < right < 0:
            raise ValueError(f"strip must satisfy a < b < 0, got {self.strip!r}")


DEFAULT_DESIGN = DesignOptions()
PAPER_STRIP_REDUCED = DesignOptions(strip=(-40.0, -2.0))
PAPER_AS_PRINTED = DesignOptions(model="full", strip=(-40.0, -2.0), objective="feasibility")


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


def _design_model(lin: Linearization, options: DesignOptions):
    k_sigma = lin.paper_slopes() if options.sector == "paper" else lin.sigma_jacobian
    a, b = lin.closed_sector(k_sigma)
    if options.model == "reduced":
        a, b = reduce_wheels(a, b)
        index = SLOW
    else:
        index = np.arange(len(ERROR_STATE_NAMES))
    return a, b, index


def _eigen_checks(polytope, design_gain, lin, gain, options, index):
    vertex_poles = np.linalg.eigvals(polytope.A + polytope.B @ design_gain)
    a_exact, b_exact = lin.exact()
    traj_real = np.linalg.eigvals(a_exact + b_exact @ gain).real.max(axis=1)
    left, right = options.strip
    checks = {
        "linear_tv_log10_growth": _linear_time_varying_growth(lin.t, a_exact + b_exact @ gain),
        "vertex_real_min": float(vertex_poles.real.min()),
        "vertex_real_max": float(vertex_poles.real.max()),
        "vertices_in_strip": bool(np.all((vertex_poles.real > left) & (vertex_poles.real < right))),
        "trajectory_worst_real": float(traj_real.max()),
        "trajectory_worst_time_s": float(lin.t[np.argmax(traj_real)]),
    }
    if options.model == "reduced":
        slow_a, slow_b = reduce_wheels(a_exact, b_exact)
        checks["trajectory_worst_real_slow"] = float(
            np.linalg.eigvals(slow_a + slow_b @ gain[:, index]).real.max()
        )
    return checks, traj_real


def _linear_time_varying_growth(t, closed_loop) -> float:
    """log10 of |dx(T)| / |dx(0)| for the time-varying linear closed loop dx' = (A~(t) + B~(t) K) dx.

    Frozen-time eigenvalues do not prove a time-varying system stable; this
    simulates it (exact exponentials over each sample interval) from the
    paper's initial error, norms taken in the scaled units of the synthesis.
    """
    from scipy.linalg import expm

    dx = PAPER_CASE_ERROR / TYPICAL_STATE
    start = np.linalg.norm(dx)
    scaled = closed_loop * TYPICAL_STATE[None, None, :] / TYPICAL_STATE[None, :, None]
    log_norm = 0.0
    for k in range(t.size - 1):
        dx = expm(scaled[k] * (t[k + 1] - t[k])) @ dx
        size = np.linalg.norm(dx)
        log_norm += np.log10(size)
        dx /= size  # renormalised, so that a diverging design does not overflow
    return float(log_norm - np.log10(start))


def _paper_case(reference, gain, params, limits):
    run = simulate_tracking(reference, gain, PAPER_CASE_ERROR, params, limits)
    after_2s = reference.t >= 2.0
    lateral = np.abs(run.errors[after_2s, 6])
    return {
        "initial_error": {"dv0_mps": 0.3, "du0_mps": 0.3},
        "status": run.status.name.lower(),
        "max_lateral_error_after_2s_m": float(np.nanmax(lateral)) if run.status == RAN else None,
        "peak_abs_steer_rad": float(np.nanmax(np.abs(run.commands[:, 0]))),
        "peak_abs_torque_nm": float(np.nanmax(np.abs(run.commands[:, 1:]))),
    }


def _synthesize_fresh(reference, params, options):
    started = time.perf_counter()
    lin = linearize(reference, params, stride=options.stride)
    a, b, index = _design_model(lin, options)
    names = [ERROR_STATE_NAMES[i] for i in index]
    y_row, dv_col, dpsi_col = names.index("y_L"), names.index("dv"), names.index("dpsi")
    typical = np.concatenate([TYPICAL_STATE[index], TYPICAL_INPUT])
    polytope = build_polytope(a, b, names, INPUT_NAMES, typical, [(y_row, dv_col), (y_row, dpsi_col)])
    synthesis = synthesize(polytope.A, polytope.B, options.strip, TYPICAL_STATE[index], TYPICAL_INPUT, options.objective)
    gain = np.zeros((3, len(ERROR_STATE_NAMES)))
    gain[:, index] = synthesis.K
    checks, traj_real = _eigen_checks(polytope, synthesis.K, lin, gain, options, index)
    if not checks["vertices_in_strip"]:
        raise SynthesisInfeasible(
            f"the {synthesis.status} solution leaves some vertex poles outside the strip "
            f"[{options.strip[0]:g}, {options.strip[1]:g}] (Re in [{checks['vertex_real_min']:.3g}, "
            f"{checks['vertex_real_max']:.3g}])"
        )
    a_exact, b_exact = lin.exact()
    report = {
        "maneuver": dataclasses.asdict(reference.spec),
        "design": dataclasses.asdict(options),
        "design_states": names,
        "vertices": polytope.vertex_count,
        "parameters": [
            {"entry": label, "lower": float(lo), "upper": float(hi), "score": None if np.isnan(s) else float(s)}
            for label, lo, hi, s in zip(polytope.labels, polytope.lower, polytope.upper, polytope.scores)
        ],
        "solver": synthesis.solver,
        "status": synthesis.status,
        "solve_time_s": synthesis.solve_time_s,
        "design_time_s": time.perf_counter() - started,
        "gain_bound_scaled": synthesis.gain_bound,
        "gain_norm": float(np.linalg.norm(gain, 2)),
        "eigenvalues": checks,
    }
    arrays = {
        "K": gain,
        "K_design": synthesis.K,
        "A_vertices": polytope.A,
        "B_vertices": polytope.B,
        "t": lin.t,
        "A_traj": a_exact,
        "B_traj": b_exact,
        "trajectory_worst_real": traj_real,
        "slopes": lin.slopes,
        "paper_slopes": lin.paper_slopes(),
    }
    return gain, report, arrays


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
    reference = straight_reference(speed_mps, params, duration_s=2.0, dt_s=dt_s)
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
    stored = cache.load(key) if use_cache else None
    if stored is not None:
        report = json.loads(str(stored.pop("report_json")))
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
