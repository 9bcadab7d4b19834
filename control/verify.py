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

import numpy as np
from scipy.linalg import expm

from swerve.vehicle.state import Y

from .polytope import TYPICAL_STATE
from .roa import converged_mask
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


def nonlinear_check(reference, gain, plant, limits, delay_s=0.0, initial_error=PAPER_CASE_ERROR) -> dict:
    """A closed-loop run of the nonlinear car `plant` with `limits`, optionally delayed by `delay_s` [s].

    From `initial_error` (8,), the paper's by default; `converged` says whether
    it ends inside the region-of-attraction study's convergence box.
    """
    run = simulate_tracking(reference, gain, initial_error, plant, limits, delay_s=delay_s)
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
