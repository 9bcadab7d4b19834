"""Empirical region of attraction (paper section IV): a grid of initial errors (dv0, du0).

Each grid point starts the nonlinear car at x0(0) + [dv0, du0, 0, ...] and runs
the closed loop, with the actuator limits, over the whole reference. Criterion:
a run has *converged* when it never diverged and, at the end of the reference,
every error is inside `CONVERGENCE_BOX` (a few centimetres and hundredths of a
radian: back on the reference, not merely bounded). A run that spins or leaves
the corridor is stopped early as *lost* (swerve.control.tracking.track).
"""

from __future__ import annotations

import dataclasses
import time

import numpy as np

from swerve.vehicle import VehicleParams
from swerve.vehicle.jit import numba

from .actuators import ActuatorLimits
from .tracking import DIVERGED, LOST, RAN, _ticks, delay_ticks, simulate_tracking, track_batch

#: |error| bounds at the end of the horizon: dv, du (m/s), dr (rad/s), x_L, y_L (m), d psi (rad).
CONVERGENCE_BOX = {"v": 0.05, "u": 0.05, "r": 0.01, "x_L": 0.2, "y_L": 0.05, "psi": 0.01}
_BOX_INDEX = {"v": 0, "u": 1, "r": 2, "x_L": 5, "y_L": 6, "psi": 7}


@dataclasses.dataclass(frozen=True)
class RegionOfAttraction:
    """Outcome of a grid study.

    Attributes
    ----------
    dv0, du0 : (N*N,) initial errors [m/s]
    converged, diverged, lost, limit_hit : (N*N,) bool
    final_error : (N*N, 8) error at the end of the horizon (NaN when diverged)
    wall_time_s : float
    """

    dv0: np.ndarray
    du0: np.ndarray
    converged: np.ndarray
    diverged: np.ndarray
    lost: np.ndarray
    limit_hit: np.ndarray
    final_error: np.ndarray
    horizon_s: float
    wall_time_s: float

    @property
    def converged_fraction(self) -> float:
        return float(self.converged.mean())

    @property
    def largest_converged_square_mps(self) -> float:
        """Largest M on the grid with every point |dv0| <= M, |du0| <= M converged (0 if the centre fails)."""
        radius = np.maximum(np.abs(self.dv0), np.abs(self.du0))
        failed = radius[~self.converged]
        levels = np.unique(radius)
        inside = levels[levels < failed.min()] if failed.size else levels
        return float(inside.max()) if inside.size else 0.0

    def summary(self) -> dict:
        return {
            "grid_points": int(self.dv0.size),
            "horizon_s": self.horizon_s,
            "converged_fraction": self.converged_fraction,
            "largest_converged_square_mps": self.largest_converged_square_mps,
            "diverged_points": int(self.diverged.sum()),
            "lost_points": int(self.lost.sum()),
            "limit_hit_points": int(self.limit_hit.sum()),
            "wall_time_s": self.wall_time_s,
        }


def converged_mask(final_error, status):
    """Apply the convergence criterion of the module docstring to batched outcomes.

    `final_error` (N, 8) is the error at the end of each run, `status` (N,) the
    `track` status of each; returns an (N,) bool array.
    """
    ok = status == RAN
    for name, bound in CONVERGENCE_BOX.items():
        with np.errstate(invalid="ignore"):
            ok &= np.abs(final_error[:, _BOX_INDEX[name]]) <= bound
    return ok


def region_of_attraction(
    reference,
    gain,
    params: VehicleParams,
    grid=33,
    range_mps=3.0,
    limits=None,
    control_dt=None,
    progress=None,
    delay_s=0.0,
) -> RegionOfAttraction:
    """Run the grid study on a `grid` x `grid` lattice spanning [-range_mps, range_mps]^2.

    Parameters
    ----------
    reference : swerve.control.reference.Reference
        The reference tracked; its step is the integration step.
    gain : ndarray, shape (3, 8)
        Static gain K of u = u0 + K dx.
    params : VehicleParams
    grid : int
        Points per axis (>= 2).
    range_mps : float
        Half-width of the lattice in dv0 and du0 [m/s].
    limits : ActuatorLimits, optional
        Default `ActuatorLimits()`.
    control_dt : float, optional
        Control period [s], a whole multiple of the reference step; default that step.
    progress : callable, optional
        `progress(done, total)` is called after each chunk of grid points.
    delay_s : float
        Transport delay between the gain and the actuators [s]
        (`swerve.control.tracking.simulate_tracking`).

    Returns
    -------
    RegionOfAttraction
    """
    dv0, du0 = _grid(grid, range_mps)
    limits = limits or ActuatorLimits()
    dt = reference.spec.dt_s
    per_tick = _ticks(control_dt or dt, dt)
    ticks = delay_ticks(delay_s, per_tick * dt)
    starts = np.repeat(reference.states[:1], dv0.size, axis=0)
    starts[:, 0] += dv0
    starts[:, 1] += du0
    status = np.empty(dv0.size, dtype=np.int64)
    limit_hit = np.empty(dv0.size, dtype=np.bool_)
    final_error = np.empty((dv0.size, starts.shape[1]))
    started = time.perf_counter()
    gain = np.ascontiguousarray(gain, dtype=np.float64)
    chunk = max(64, dv0.size // 8)  # a few progress updates; each chunk runs in parallel
    for first in range(0, dv0.size, chunk):
        part = slice(first, min(first + chunk, dv0.size))
        with numba.parallel_chunksize(1):  # runs differ in length (lost ones stop early): balance them
            track_batch(
                starts[part],
                reference.states,
                reference.inputs,
                gain,
                limits.as_array(),
                per_tick,
                dt,
                params.kernel_array,
                ticks,
                status[part],
                limit_hit[part],
                final_error[part],
            )
        if progress is not None:
            progress(part.stop, dv0.size)
    elapsed = time.perf_counter() - started
    return RegionOfAttraction(
        dv0,
        du0,
        converged_mask(final_error, status),
        status == DIVERGED,
        status == LOST,
        limit_hit,
        final_error,
        float(reference.t[-1]),
        elapsed,
    )


def write_csv(roa: RegionOfAttraction, path, conditions: dict | None = None) -> None:
    """Write `roa` to the CSV file `path`: one row per grid point, initial errors, outcome, final errors.

    `conditions` (column name -> number, e.g. the plant's friction and the
    delay) are appended as constant columns, so that every row says under
    which conditions it was run.
    """
    conditions = conditions or {}
    header = ",".join(
        ["dv0_mps", "du0_mps", "converged", "diverged", "lost", "limit_hit"]
        + ["final_dv_mps", "final_du_mps", "final_y_L_m", "final_dpsi_rad", *conditions]
    )
    rows = np.column_stack(
        [
            roa.dv0,
            roa.du0,
            roa.converged,
            roa.diverged,
            roa.lost,
            roa.limit_hit,
            roa.final_error[:, 0],
            roa.final_error[:, 1],
            roa.final_error[:, 6],
            roa.final_error[:, 7],
            *[np.full(roa.dv0.size, float(value)) for value in conditions.values()],
        ]
    )
    fmt = ["%.6g", "%.6g", "%d", "%d", "%d", "%d", "%.6g", "%.6g", "%.6g", "%.6g"] + ["%.6g"] * len(conditions)
    np.savetxt(path, rows, delimiter=",", header=header, comments="", fmt=fmt)


def _grid(grid, range_mps):
    if not (isinstance(grid, int) and grid >= 2):
        raise ValueError(f"grid must be an integer >= 2, got {grid!r}")
    if not range_mps > 0.0:
        raise ValueError(f"range must be positive, got {range_mps!r}")
    axis = np.linspace(-range_mps, range_mps, grid)
    return (a.ravel() for a in np.meshgrid(axis, axis, indexing="ij"))


def _runs(task) -> list[tuple]:
    """One worker's share of a law's grid: (status, limit hit, final error) per point; it designs its own law."""
    controller, reference, design_params, plant, points, limits, control_dt, delay_s = task
    law = controller.design(reference, design_params)
    out = []
    for dv0, du0 in points:
        initial = np.zeros(reference.states.shape[1])
        initial[:2] = dv0, du0
        run = simulate_tracking(reference, law, initial, plant, limits, control_dt, delay_s)
        out.append((int(run.status), run.limit_hit, run.states[-1] - reference.states[-1]))
    return out


def in_processes(function, tasks) -> list:
    """[function(task) for task in tasks], here for one task, else one spawned process per task (a pool:
    libraries with threads, no fork); `function` must be module-level and the tasks must pickle."""
    if len(tasks) == 1:
        return [function(tasks[0])]
    import multiprocessing

    with multiprocessing.get_context("spawn").Pool(len(tasks)) as pool:
        return pool.map(function, tasks)


def controller_region_of_attraction(
    controller,
    reference,
    design_params: VehicleParams,
    plant: VehicleParams,
    grid=33,
    range_mps=3.0,
    limits=None,
    control_dt=None,
    delay_s=0.0,
    workers=1,
    progress=None,
) -> RegionOfAttraction:
    """`region_of_attraction` for any controller (`swerve.control.controllers`), by the same criterion.

    The controller designs its law on `reference` for the car `design_params`;
    `plant` is the simulated car. A static gain runs the compiled batch; any
    other law runs point by point through `simulate_tracking` (the same loop
    and actuator layer), split over `workers` processes, each designing its
    own copy of the law (a law may hold state between ticks: an integrator, a
    warm start), so `controller` must pickle. A run's state is not carried to
    the next: each starts the law at time 0 (laws reset when time goes back).
    `grid`, `range_mps`, `limits`, `control_dt`, `delay_s` and `progress` are
    those of `region_of_attraction`.
    """
    started = time.perf_counter()
    law = controller.design(reference, design_params)
    if law.static_gain is not None:
        return region_of_attraction(
            reference, law.static_gain, plant, grid, range_mps, limits, control_dt, progress, delay_s
        )
    dv0, du0 = _grid(grid, range_mps)
    limits = limits or ActuatorLimits()
    points = list(zip(dv0, du0))
    shares = [points[k::workers] for k in range(workers)]
    tasks = [(controller, reference, design_params, plant, share, limits, control_dt, delay_s) for share in shares]
    results = in_processes(_runs, tasks)
    outcome = [None] * len(points)
    for k, result in enumerate(results):
        outcome[k::workers] = result
    if progress is not None:
        progress(len(points), len(points))
    status = np.array([o[0] for o in outcome])
    final_error = np.array([o[2] for o in outcome])
    return RegionOfAttraction(
        dv0,
        du0,
        converged_mask(final_error, status),
        status == DIVERGED,
        status == LOST,
        np.array([o[1] for o in outcome]),
        final_error,
        float(reference.t[-1]),
        time.perf_counter() - started,
    )
