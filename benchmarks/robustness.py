"""The README's robustness table (run by hand): each design on cars it was not designed for.

    python benchmarks/robustness.py [--grid 33] [--range 4] [--designs robust,nominal,...] [--right-edges -1.5 -2]
    python benchmarks/robustness.py --smoke

For every named design (`swerve.control.design.DESIGNS`, the paper's case
maneuver: 70 km/h, 6 m left) and every plant (the design car, road friction
0.6, mass +20 %, a 50 ms transport delay), the paper's initial error
dv0 = du0 = 0.3 m/s (max |y_L| after 2 s) and the region of attraction on the
grid (all-converged square, converged fraction), exactly as
`swerve maneuver` and `swerve roa --design D --plant-mu ... --delay-ms ...`
compute them. `--right-edges` adds the robust design with the strip's right
edge moved (the trade-off between tracking and region of the README).
Prints a Markdown table.

`--smoke` runs every part at tiny sizes (one design, nominal's feasibility
problem with its right edge moved, on every plant, a 2 x 2 grid) in seconds
and asserts nothing about time: it is CI's check that this script still runs.
"""

import argparse
import dataclasses
import time

from swerve.control.actuators import ActuatorLimits
from swerve.control.design import DESIGNS, design_controller
from swerve.control.roa import region_of_attraction
from swerve.control.synthesis import SynthesisInfeasible
from swerve.control.verify import nonlinear_check
from swerve.vehicle import VehicleParams

PLANTS = {
    "design car": ({}, 0.0),
    "mu 0.6": ({"mu": 0.6}, 0.0),
    "mass +20 %": ({"mass": 1.2 * VehicleParams().mass}, 0.0),
    "50 ms delay": ({}, 0.05),
}


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--grid", type=int, default=33)
    parser.add_argument("--range", type=float, default=4.0)
    parser.add_argument("--designs", default=",".join(DESIGNS), help="comma-separated names of DESIGNS")
    parser.add_argument(
        "--right-edges", type=float, nargs="*", default=[], help="robust design, strip right edge [1/s]"
    )
    parser.add_argument("--smoke", action="store_true", help="every part at tiny sizes, in seconds (CI)")
    args = parser.parse_args()
    designs = {name: DESIGNS[name] for name in args.designs.split(",") if name}
    base, edges = DESIGNS["robust"], args.right_edges
    if args.smoke:  # one cheap design (the design car, no gain bound to minimise) with its right edge moved
        base = dataclasses.replace(DESIGNS["nominal"], objective="feasibility")
        designs, edges, args.grid = {}, [-1.5], 2
    for edge in edges:
        name = "robust" if not args.smoke else "nominal, feasibility"
        designs[f"{name}, right edge {edge:g}"] = dataclasses.replace(base, strip=(-40.0, edge))
    params = VehicleParams()
    print(
        "| design | plant | paper case: max \\|y_L\\| after 2 s | all-converged square | "
        f"converged on +-{args.range:g} m/s |"
    )
    print("|---|---|---|---|---|")
    started = time.perf_counter()
    for name, options in designs.items():
        try:
            design = design_controller(params=params, options=options, check_paper_case=False)
        except SynthesisInfeasible as error:
            print(f"| `{name}` | | {error} | | |")
            continue
        for plant_name, (change, delay_s) in PLANTS.items():
            plant = params.replace(**change)
            run = nonlinear_check(design.reference, design.K, plant, ActuatorLimits(), delay_s)
            after = run["max_lateral_error_after_2s_m"]
            case = f"{after * 100:.2f} cm" if after is not None else run["status"]
            roa = region_of_attraction(
                design.reference, design.K, plant, grid=args.grid, range_mps=args.range, delay_s=delay_s
            )
            verified = "" if design.verified else " (fails verification)"
            print(
                f"| `{name}`{verified} | {plant_name} | {case} | +-{roa.largest_converged_square_mps:g} m/s "
                f"| {roa.converged_fraction:.1%} |",
                flush=True,
            )
    print(f"\n{time.perf_counter() - started:.0f} s")


if __name__ == "__main__":
    main()
