"""Controller benchmark (run by hand): synthesis fresh and cached, closed loop, region of attraction.

    python benchmarks/control.py [--smoke]

Baselines measured in the same run: the cached synthesis against the fresh
one, and the batched, parallel RoA grid against the same grid run point by
point through the single-run API (on a sample of the grid, extrapolated).
The grid is also run on one core (numba.set_num_threads(1)) for the ratio.
Targets (2-core machine): fresh synthesis of the default (robust) design,
256 vertices over 9 cars with its verification, <= 5 s; cached <= 0.2 s;
1089-point grid with a 6 s horizon <= 8 s.

`--smoke` runs every part at tiny sizes (the nominal design's feasibility
problem, synthesized once, a 3 x 3 grid, 3 points one by one) in seconds and
asserts nothing about time: it is CI's check that this script still runs.
Its figures mean nothing.
"""

import atexit
import dataclasses
import os
import shutil
import sys
import tempfile
import time

import numba
import numpy as np

os.environ["SWERVE_CACHE_DIR"] = tempfile.mkdtemp(prefix="swerve-bench-")
atexit.register(shutil.rmtree, os.environ["SWERVE_CACHE_DIR"], ignore_errors=True)  # a benchmark leaves nothing

from swerve.control.design import DEFAULT_DESIGN, NOMINAL_DESIGN, PAPER_CASE_ERROR, design_controller  # noqa: E402
from swerve.control.roa import region_of_attraction  # noqa: E402
from swerve.control.tracking import simulate_tracking  # noqa: E402
from swerve.vehicle import VehicleParams  # noqa: E402


def timed(function):
    started = time.perf_counter()
    value = function()
    return value, time.perf_counter() - started


def main():
    smoke = "--smoke" in sys.argv
    # smoke: the nominal design's feasibility problem (the same 256 vertices, no gain bound to minimise)
    smoke_design = dataclasses.replace(NOMINAL_DESIGN, objective="feasibility")
    options, grid, points = (smoke_design, 3, 3) if smoke else (DEFAULT_DESIGN, 33, 40)
    if smoke:
        print("smoke: tiny sizes (a feasibility design, a 3 x 3 grid, no warm-up), the figures mean nothing")
    params = VehicleParams()
    if not smoke:
        design_controller(params=params, options=options)  # warm up compilation and the reference cache
    _, fresh = timed(lambda: design_controller(params=params, options=options, use_cache=False))
    design, cached = timed(lambda: design_controller(params=params, options=options))
    vertices = design.report.get("vertices", "?")
    print(
        f"synthesis, {vertices} vertices, fresh     {fresh:7.2f} s  "
        f"(target <= 5 s; LMIs {design.report['solve_time_s']:.2f} s)"
    )
    print(f"synthesis, from cache              {cached:7.3f} s  (target <= 0.2 s; {fresh / cached:.0f}x faster)")
    simulate_tracking(design.reference, design.K, PAPER_CASE_ERROR, params)
    _, closed = timed(lambda: simulate_tracking(design.reference, design.K, PAPER_CASE_ERROR, params))
    print(f"closed loop, 6 s at 1 ms, recorded {closed:7.3f} s  ({6.0 / closed:.0f}x real time)")
    region_of_attraction(design.reference, design.K, params, grid=2)  # compile
    roa, grid_time = timed(lambda: region_of_attraction(design.reference, design.K, params, grid=grid, range_mps=4.0))
    threads = numba.get_num_threads()
    numba.set_num_threads(1)
    _, one_core = timed(lambda: region_of_attraction(design.reference, design.K, params, grid=grid, range_mps=4.0))
    numba.set_num_threads(threads)
    sample = np.random.default_rng(0).choice(roa.dv0.size, points, replace=False)
    started = time.perf_counter()
    for i in sample:
        error = np.zeros(8)
        error[:2] = roa.dv0[i], roa.du0[i]
        simulate_tracking(design.reference, design.K, error, params)
    sequential = (time.perf_counter() - started) / sample.size * roa.dv0.size
    size = f"{grid} x {grid}"
    print(f"RoA {size}, 6 s horizon, batched  {grid_time:7.2f} s  (target <= 8 s for 33 x 33; {threads} threads)")
    print(f"RoA {size}, on one core           {one_core:7.2f} s  (ratio {one_core / grid_time:.2f})")
    print(
        f"RoA {size}, point by point        {sequential:7.2f} s  "
        f"(extrapolated from {points}; batch is {sequential / grid_time:.1f}x faster)"
    )
    print(f"RoA result: {roa.converged_fraction:.1%} converged, all within +-{roa.largest_converged_square_mps:g} m/s")


if __name__ == "__main__":
    main()
