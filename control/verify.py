"""What a gain must show before it drives a car: linear checks along the reference, nonlinear runs per plant.

Vertex poles in the LMI region prove little on their own (docs/model-notes.md
M16): the polytope fixes most entries at their mean and the time variation
is not slow. So every design is also checked on the exact linearization
A~(t) + B~(t) K of each car of its family, and on the nonlinear model:

- **worst-direction decay**: the state-transition matrix Phi(t, 0) of the
  time-varying linear loop, in the scaled units of the synthesis. Its largest
  singular value at the end T of the reference must be at most
  exp(DECAY_FRACTION b T), b the strip's right edge (every initial error
  decays on average at least at half the rate the design asked for), and
  its peak over time at most TRANSIENT_PEAK_MAX (no initial error grows more
  than tenfold on the way);
- **frozen-time poles**: the largest real part of the eigenvalues of
  A~(t) + B~(t) K over the reference must be at most FROZEN_FRACTION times the
  strip's right edge (half the decay rate the design asked for);
- **nonlinear runs**: the paper's initial error (dv0 = du0 = 0.3 m/s) with the
  actuator limits, on each car of the family and, on the nominal car, with the
  transport delay of `DesignOptions.verify_delay_s`: each must end inside the
  convergence box of the region-of-attraction study.

The thresholds are stated here, before any design is measured against them:
half the design rate, on average and frozen in time, allows the exact model
to differ from the polytope's fixed entries and still means "converges at the
designed pace"; a tenfold transient is the largest that still means "small
errors stay small".
"""

from __future__ import annotations

import copy
import time

import numpy as np
from scipy.linalg import expm

from swerve.vehicle.state import N_STATES, Y

from .actuators import ActuatorLimits
from .polytope import TYPICAL_STATE
from .roa import CONVERGENCE_BOX, converged_mask, in_processes
from .synthesis import SynthesisInfeasible
from .tracking import RAN, simulate_tracking

DECAY_FRACTION = 0.5
TRANSIENT_PEAK_MAX = 10.0
FROZEN_FRACTION = 0.5
PAPER_CASE_ERROR = np.array([0.3, 0.3, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0])  # dv0 = du0 = 0.3 m/s


def transition_growth(t, closed_loop) -> dict:
    """Growth of the time-varying linear loop dx' = M(t) dx over the samples `t` (T,), M (T, 8, 8).

    Exact exponentials over each sample interval, in the scaled units of the
    synthesis. Returns the log10 of the largest singular value of Phi(T, 0)
    (`worst_log10`), of its peak over time (`peak_log10`, at `peak_time_s`),
    and the log10 of |dx(T)| / |dx(0)| from the paper's initial error
    (`paper_direction_log10`).
    """
    scaled = closed_loop * TYPICAL_STATE[None, None, :] / TYPICAL_STATE[:, None][None]
    steps = expm(scaled[:-1] * np.diff(t)[:, None, None])
    phi = np.eye(closed_loop.shape[1])
    log_scale = 0.0  # Phi is kept as 10^log_scale * phi, so that a diverging loop does not overflow
    peak, peak_time = 0.0, float(t[0])
    for k, step in enumerate(steps):
        phi = step @ phi
        size = np.linalg.norm(phi, 2)
        log_scale += np.log10(size)
        phi /= size
        if log_scale > peak:
            peak, peak_time = log_scale, float(t[k + 1])
    start = PAPER_CASE_ERROR / TYPICAL_STATE
    along_paper = np.linalg.norm(phi @ start) / np.linalg.norm(start)
    return {
        "worst_log10": float(log_scale),
        "peak_log10": float(peak),
        "peak_time_s": peak_time,
        "paper_direction_log10": float(log_scale + np.log10(along_paper)),
    }


def linear_checks(t, a_exact, b_exact, gain, strip) -> dict:
    """The linear checks of the module docstring for one car: A~(t), B~(t) (T, 8, 8), (T, 8, 3), K (3, 8)."""
    closed = a_exact + b_exact @ gain
    worst_real = np.linalg.eigvals(closed).real.max(axis=1)
    growth = transition_growth(t, closed)
    frozen_bound = FROZEN_FRACTION * strip[1]
    decay_bound_log10 = DECAY_FRACTION * strip[1] * float(t[-1] - t[0]) / np.log(10.0)
    return {
        **growth,
        "worst_direction_max_log10": decay_bound_log10,
        "worst_direction_ok": bool(growth["worst_log10"] <= decay_bound_log10),
        "transient_ok": bool(growth["peak_log10"] <= np.log10(TRANSIENT_PEAK_MAX)),
        "frozen_worst_real": float(worst_real.max()),
        "frozen_worst_time_s": float(t[np.argmax(worst_real)]),
        "frozen_ok": bool(worst_real.max() <= frozen_bound),
        "frozen_bound": frozen_bound,
        "_frozen_worst_real_t": worst_real,
    }


def nonlinear_check(
    reference, gain, plant, limits, delay_s=0.0, initial_error=PAPER_CASE_ERROR, control_dt=None
) -> dict:
    """A closed-loop run of the nonlinear car `plant` with `limits`, optionally delayed by `delay_s` [s].

    `gain` is a (3, 8) static gain or any `Law` (`simulate_tracking`); from
    `initial_error` (8,), the paper's by default; at the control period
    `control_dt` [s] (default the reference's step). `converged` says whether
    it ends inside the region-of-attraction study's convergence box.
    """
    run = simulate_tracking(reference, gain, initial_error, plant, limits, control_dt, delay_s=delay_s)
    settled = reference.t >= 2.0
    ok = run.status == RAN and bool(converged_mask(run.errors[-1:], np.array([run.status.value]))[0])
    return {
        "status": run.status.name.lower(),
        "max_lateral_error_after_2s_m": float(np.max(np.abs(run.errors[settled, Y]))) if run.status == RAN else None,
        "peak_abs_steer_rad": float(np.nanmax(np.abs(run.commands[:, 0]))),
        "peak_abs_torque_nm": float(np.nanmax(np.abs(run.commands[:, 1:]))),
        "converged": ok,
    }


def linear_verdict(linear: dict) -> list[str]:
    """Names of the failed linear checks of one car and one gain (empty when they pass)."""
    return [name for name in ("worst_direction_ok", "transient_ok", "frozen_ok") if not linear[name]]


def verdict(linear: dict, nonlinear: dict) -> list[str]:
    """Names of the failed checks of one car (empty when it passes)."""
    return linear_verdict(linear) + ([] if nonlinear["converged"] else ["nonlinear_paper_case"])


# -- one gate for every controller ---------------------------------------------------------------------------------

#: The finite-difference step of the gate's linear checks, in the scaled units (a fraction of `TYPICAL_STATE`).
GATE_EPS = 1e-3
#: The error states' names (`swerve.control.design.ERROR_STATE_NAMES`).
ERROR_NAMES = ("dv", "du", "dr", "domega_f", "domega_r", "x_L", "y_L", "dpsi")


def empirical_growth(t, base_errors, perturbed_errors, eps) -> dict:
    """`transition_growth`'s figures from perturbation runs of a closed loop instead of its matrices.

    `base_errors` (T, 8) is the error x - x0 of the run from zero initial
    error; `perturbed_errors` (8, T, 8) those of the runs from eps
    TYPICAL_STATE[i] e_i, i = 0..7. Column i of Phi(t, 0), in the scaled
    units, is (e_i(t) - e_0(t)) / (eps TYPICAL_STATE): a forward difference,
    exact for a linear loop and off by O(eps) relative for a smooth nonlinear
    one. Returns `worst_log10`, `peak_log10` (over every sample, at least 0:
    Phi(0, 0) = I), `peak_time_s`, `paper_direction_log10` and
    `worst_initial_direction`, the initial error (scaled units, unit length,
    by error state) that has grown most at the end.
    """
    diffs = (np.asarray(perturbed_errors) - np.asarray(base_errors)[None]) / (eps * TYPICAL_STATE)
    phi = np.transpose(diffs, (1, 2, 0))  # (T, rows: states, columns: initial directions)
    log_sizes = np.log10(np.linalg.norm(phi, ord=2, axis=(1, 2)))
    k = int(np.argmax(log_sizes))
    peak, peak_time = (float(log_sizes[k]), float(t[k])) if log_sizes[k] > 0.0 else (0.0, float(t[0]))
    start = PAPER_CASE_ERROR / TYPICAL_STATE
    along_paper = np.linalg.norm(phi[-1] @ start) / np.linalg.norm(start)
    worst = np.linalg.svd(phi[-1])[2][0]
    worst = worst * np.sign(worst[np.argmax(np.abs(worst))])
    return {
        "worst_log10": float(log_sizes[-1]),
        "peak_log10": peak,
        "peak_time_s": peak_time,
        "paper_direction_log10": float(np.log10(along_paper)),
        "worst_initial_direction": {name: float(w) for name, w in zip(ERROR_NAMES, worst)},
    }


def _fresh_law(controller, reference, params, template):
    """A law as just designed: a deep copy of the unused `template` (cheap), or, when a law does not copy, a new
    design."""
    try:
        return copy.deepcopy(template)
    except Exception:  # a law holding something that does not copy (a solver handle): design it again
        return controller.design(reference, params)


def _gate_runs(task) -> list:
    """One share of a gate's runs (module-level: a spawn pool's worker runs it).

    Each run is (kind, plant, initial error, delay); "linear" runs go through no
    actuator limits and return (status, errors or None), the others return
    `nonlinear_check`'s figures. `law` is the designed law, never run; None
    designs one here. Every run gets its own copy of it (`_fresh_law`): a law
    may hold state (an integrator, a warm start) that must not carry over.
    """
    controller, reference, params, limits, control_dt, runs, law = task
    template = law if law is not None else controller.design(reference, params)
    out = []
    for kind, plant, initial, delay_s in runs:
        run_law = template if template.static_gain is not None else _fresh_law(controller, reference, params, template)
        if kind == "linear":
            run = simulate_tracking(reference, run_law, initial, plant, ActuatorLimits.unlimited(), control_dt)
            out.append((int(run.status), run.errors if run.status == RAN else None))
        else:
            out.append(nonlinear_check(reference, run_law, plant, limits, delay_s, initial, control_dt))
    return out


def gate(
    controller,
    reference,
    params,
    family,
    delay_s=0.05,
    control_dt=1.0 / 120.0,
    strip_right=-1.0,
    *,
    exclusions=None,
    limits=None,
    eps=GATE_EPS,
    workers=1,
) -> dict:
    """The same checks for any controller: what a law must show before it is compared with the others.

    The controller (anything with `.design(reference, params) -> Law`) designs
    its law on `reference` for the car `params`; the checks, with the
    thresholds of the module docstring:

    - **nonlinear runs**: from the paper's initial error, with the actuator
      `limits` (default `ActuatorLimits()`) at the control period `control_dt`
      [s], on every car of `family` ((label, VehicleParams) pairs, the nominal
      car first, e.g. `swerve.control.design.plant_family` with the
      reference's peak acceleration), and on the nominal car with the
      transport delay `delay_s` [s]: each must end in the convergence box;
    - **linear checks** on the nominal car, empirically: Phi(t, 0) of the
      closed loop, in the scaled units, from one run with no initial error and
      one per error state i from eps TYPICAL_STATE[i] e_i (`empirical_growth`),
      at `control_dt`, through no actuator limits and no torque split (both
      are the nonlinear runs' to check; the split's kink at zero net torque
      would make the difference quotient one-sided). Its largest singular value
      at the end must be at most exp(DECAY_FRACTION `strip_right` T), its peak at
      most TRANSIENT_PEAK_MAX. For a static gain this is `linear_checks`'s
      `transition_growth` of the gain as computed (for a gain whose torque rows
      follow the static-load split, the braking branch of the LPV design's
      own checks), to O(eps) and the sampling of the control period.

    Frozen-time poles are not part of this gate: they are defined only for a
    static gain, not for a law with memory (an integrator, a predictive
    controller's plan). Every run starts the law afresh: a static gain has no
    memory and runs compiled; any other law runs as a deep copy of the law as
    designed, never run (designed again where it does not copy), so that no
    state carries from one run to the next. Those runs can be split over
    `workers` processes (a spawn pool, like
    `swerve.control.roa.controller_region_of_attraction`, each designing its
    own law; the controller must pickle then). `exclusions` (the family's left-out cars,
    `swerve.control.design.family_exclusions`) are copied into the report.

    Returns
    -------
    dict, JSON-ready: `passed`, `failed` (names like the LPV verification's,
    "mu x0.6: nonlinear_paper_case"), `cars` (per car, the nonlinear run),
    `delayed`, `linear`, `thresholds`, `settings`, `family_excluded`,
    `identity` (the law's) and `wall_time_s`. A controller that has no law
    for the reference (`SynthesisInfeasible`) fails with "no law: ...".
    """
    started = time.perf_counter()
    family = list(family)
    if not family:
        raise ValueError("the family must hold at least the nominal car")
    if not (np.isfinite(strip_right) and strip_right < 0.0):
        raise ValueError(f"strip_right must be a negative number [1/s], got {strip_right!r}")
    if not 0.0 < eps <= 0.1:
        raise ValueError(f"eps must lie in (0, 0.1], got {eps!r}")
    if not (isinstance(workers, int) and workers >= 1):
        raise ValueError(f"workers must be an integer >= 1, got {workers!r}")
    limits = limits or ActuatorLimits()
    duration = float(reference.t[-1] - reference.t[0])
    thresholds = {
        "worst_direction_max_log10": DECAY_FRACTION * strip_right * duration / np.log(10.0),
        "transient_peak_max": TRANSIENT_PEAK_MAX,
        "convergence_box": dict(CONVERGENCE_BOX),
    }
    settings = {
        "control_dt_s": float(control_dt),
        "delay_s": float(delay_s),
        "strip_right": float(strip_right),
        "eps": float(eps),
        "initial_error": PAPER_CASE_ERROR.tolist(),
    }
    report = {
        "controller": getattr(controller, "name", type(controller).__name__),
        "thresholds": thresholds,
        "settings": settings,
        "family_excluded": list(exclusions or []),
    }
    try:
        law = controller.design(reference, params)
    except SynthesisInfeasible as error:
        failed = [f"no law: {error}"]
        return {"passed": False, "failed": failed, **report, "wall_time_s": time.perf_counter() - started}
    nominal = family[0][1]
    runs = [("nonlinear", plant, PAPER_CASE_ERROR, 0.0) for _, plant in family]
    runs.append(("nonlinear", nominal, PAPER_CASE_ERROR, float(delay_s)))
    runs.append(("linear", nominal, np.zeros(N_STATES), 0.0))
    runs += [("linear", nominal, eps * TYPICAL_STATE[i] * np.eye(N_STATES)[i], 0.0) for i in range(N_STATES)]
    static = law.static_gain is not None
    parts = 1 if static else min(workers, len(runs))  # a static gain runs compiled, in milliseconds
    shares = [list(range(k, len(runs), parts)) for k in range(parts)]
    tasks = [
        (controller, reference, params, limits, control_dt, [runs[i] for i in share], law if parts == 1 else None)
        for share in shares
    ]
    results = in_processes(_gate_runs, tasks)
    outcome = [None] * len(runs)
    for share, result in zip(shares, results):
        for i, value in zip(share, result):
            outcome[i] = value

    failed, cars = [], []
    for (label, _), nonlinear in zip(family, outcome[: len(family)]):
        cars.append({"plant": label, "nonlinear": nonlinear})
        if not nonlinear["converged"]:
            failed.append(f"{label}: nonlinear_paper_case")
    delayed = outcome[len(family)]
    if not delayed["converged"]:
        failed.append(f"{family[0][0]} with a {delay_s * 1e3:g} ms delay: nonlinear_paper_case")
    linear_runs = outcome[len(family) + 1 :]
    statuses = [status for status, _ in linear_runs]
    if any(status != RAN for status in statuses):
        linear = {"runs_status": statuses, "worst_direction_ok": False, "transient_ok": False}
        failed.append(f"{family[0][0]}: linear_runs (a perturbation run did not run to the end)")
    else:
        base = linear_runs[0][1]
        growth = empirical_growth(reference.t, base, np.array([errors for _, errors in linear_runs[1:]]), eps)
        linear = {
            **growth,
            "zero_error_run_max_abs": float(np.max(np.abs(base))),
            "worst_direction_ok": bool(growth["worst_log10"] <= thresholds["worst_direction_max_log10"]),
            "transient_ok": bool(growth["peak_log10"] <= np.log10(TRANSIENT_PEAK_MAX)),
        }
        failed += [f"{family[0][0]}: {name}" for name in ("worst_direction_ok", "transient_ok") if not linear[name]]
    return {
        "passed": not failed,
        "failed": failed,
        **report,
        "identity": dict(law.identity),
        "cars": cars,
        "delayed": {"delay_s": float(delay_s), **delayed},
        "linear": {"plant": family[0][0], "method": "perturbation runs, forward differences", **linear},
        "wall_time_s": time.perf_counter() - started,
    }
