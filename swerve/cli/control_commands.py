"""The controller commands: synth, roa, figures, maneuver (the vehicle model and the paper's controller alone)."""

from __future__ import annotations

import json
import sys

import time
from pathlib import Path

from .common import EXIT_OK, add_maneuver_options, design_from_args, fresh_folder, output_file, positive


def add_commands(commands) -> None:
    maneuver = commands.add_parser(
        "maneuver", help="the paper's maneuver in closed loop on the vehicle model alone; summary and plots"
    )
    add_maneuver_options(maneuver)
    maneuver.add_argument("--dv0", type=float, default=0.3, help="initial longitudinal speed error [m/s] (0.3)")
    maneuver.add_argument("--du0", type=float, default=0.3, help="initial lateral speed error [m/s] (0.3)")
    maneuver.add_argument("--controller", choices=("lpv", "open-loop"), default="lpv", help="lpv or open-loop (lpv)")
    maneuver.add_argument("--out", type=Path, help="output folder (a fresh one under ./runs/)")
    maneuver.set_defaults(handler=run_maneuver)

    synth = commands.add_parser("synth", help="synthesize the LPV gain and print the verification report")
    add_maneuver_options(synth)
    synth.add_argument("--json", type=output_file, help="write the report as JSON")
    synth.add_argument("--export", type=output_file, help="write K, vertices and A~(t), B~(t) to an .npz")
    synth.set_defaults(handler=run_synth)

    roa = commands.add_parser("roa", help="empirical region of attraction on a grid of (dv0, du0)")
    add_maneuver_options(roa)
    roa.add_argument("--grid", type=positive(int), default=33, help="points per axis (33)")
    roa.add_argument("--range", type=positive(float), default=4.0, help="grid spans [-M, M] m/s (4)")
    roa.add_argument("--out", type=Path, help="output folder for roa.csv and roa.png (a fresh one under ./runs/)")
    roa.add_argument("--json", type=output_file, help="write the summary as JSON")
    roa.set_defaults(handler=run_roa)

    figures = commands.add_parser("figures", help="the paper's result figures as PNG")
    add_maneuver_options(figures)
    figures.add_argument("--out", type=Path, help="output folder (a fresh one under ./runs/)")
    figures.add_argument("--grid", type=positive(int), default=21, help="RoA grid points per axis (21)")
    figures.add_argument("--range", type=positive(float), default=4.0, help="RoA grid half-width [m/s] (4)")
    figures.set_defaults(handler=run_figures)


def print_synth(report):
    eig = report["eigenvalues"]
    case = report["paper_case"]
    m = report["maneuver"]
    d = report["design"]
    lines = [
        f"maneuver     {m['speed_kmh']:g} km/h, {m['offset_m']:g} m {m['side']}",
        f"design       {d['model']} model, strip [{d['strip'][0]:g}, {d['strip'][1]:g}] 1/s, {d['objective']}, "
        f"K_sigma {d['sector']}",
        f"polytope     {report['vertices']} vertices over {len(report['parameters'])} parameters:",
    ]
    for p in report["parameters"]:
        score = "mandated" if p["score"] is None else f"score {p['score']:.3f}"
        lines.append(f"               {p['entry']:<20} [{p['lower']:+.4g}, {p['upper']:+.4g}]  {score}")
    lines += [
        f"solver       {report['solver']} ({report['status']}), {report['solve_time_s']:.2f} s"
        + (" [from cache]" if report["from_cache"] else ""),
        f"vertices     closed-loop Re in [{eig['vertex_real_min']:.3f}, {eig['vertex_real_max']:.3f}]"
        f" -> {'inside' if eig['vertices_in_strip'] else 'OUTSIDE'} the strip",
        f"trajectory   worst Re of A~(t)+B~(t)K on the full model: {eig['trajectory_worst_real']:+.3f} 1/s"
        f" at t = {eig['trajectory_worst_time_s']:.2f} s",
    ]
    lines.append(
        f"             time-varying linear closed loop from the paper's error: |dx(T)|/|dx(0)| = "
        f"10^{eig['linear_tv_log10_growth']:+.1f}"
    )
    if "trajectory_worst_real_slow" in eig:
        lines.append(f"             (slow dynamics, wheel spin eliminated: {eig['trajectory_worst_real_slow']:+.3f} 1/s)")
    lines.append(f"gain         ||K||_2 = {report['gain_norm']:.4g} (mixed units), scaled bound {report['gain_bound_scaled']:.4g}")
    if case["status"] == "ran":
        lines.append(
            f"paper case   dv0 = du0 = 0.3 m/s: max |y_L| after 2 s = {case['max_lateral_error_after_2s_m'] * 100:.2f} cm,"
            f" peak torque {case['peak_abs_torque_nm']:.0f} N m"
        )
    else:
        lines.append(f"paper case   dv0 = du0 = 0.3 m/s: {case['status'].upper()}")
    print("\n".join(lines))


def run_synth(args):
    import numpy as np

    design = design_from_args(args)
    print_synth(design.report)
    if args.json:
        args.json.write_text(json.dumps(design.report, indent=2))
        print(f"wrote {args.json}")
    if args.export:
        np.savez(args.export, **design.arrays)
        print(f"wrote {args.export}")
    return EXIT_OK


def run_roa(args):
    from tqdm import tqdm

    from swerve.control.figures import roa_figure
    from swerve.control.roa import region_of_attraction, write_csv
    from swerve.vehicle import VehicleParams

    folder = fresh_folder(args.out, "roa")
    design = design_from_args(args)
    with tqdm(total=args.grid**2, unit="run", desc="region of attraction", file=sys.stderr) as bar:
        roa = region_of_attraction(
            design.reference,
            design.K,
            VehicleParams(),
            grid=args.grid,
            range_mps=args.range,
            progress=lambda done, total: bar.update(done - bar.n),
        )
    summary = {"design": args.design, **roa.summary()}
    write_csv(roa, folder / "roa.csv")
    roa_figure(roa, folder / "roa.png")
    print(
        f"region of attraction: {summary['converged_fraction']:.1%} of {summary['grid_points']} converged, "
        f"all converged within +-{summary['largest_converged_square_mps']:g} m/s "
        f"({summary['lost_points']} lost, {summary['diverged_points']} diverged), {summary['wall_time_s']:.1f} s"
    )
    print(f"wrote {folder / 'roa.csv'}, {folder / 'roa.png'}")
    if args.json:
        args.json.write_text(json.dumps(summary, indent=2))
        print(f"wrote {args.json}")
    return EXIT_OK


def run_figures(args):
    import numpy as np

    from swerve.control import figures
    from swerve.control.design import PAPER_CASE_ERROR
    from swerve.control.tracking import simulate_tracking
    from swerve.control.roa import region_of_attraction
    from swerve.vehicle import VehicleParams

    folder = fresh_folder(args.out, "figures")
    design = design_from_args(args)
    params = VehicleParams()
    reference = design.reference
    written = [
        figures.reference_figure(reference, folder / "reference.png"),
        figures.sector_figure(reference, design.arrays["slopes"], design.arrays["paper_slopes"], folder / "sectors.png"),
    ]
    poles = np.linalg.eigvals(design.arrays["A_vertices"] + design.arrays["B_vertices"] @ design.arrays["K_design"])
    worst = (design.arrays["t"], design.arrays["trajectory_worst_real"])
    written.append(figures.lmi_region_figure(poles, design.options.strip, worst, folder / "lmi_region.png"))
    roa = region_of_attraction(reference, design.K, params, grid=args.grid, range_mps=args.range)
    written.append(figures.roa_figure(roa, folder / "roa.png"))
    run = simulate_tracking(reference, design.K, PAPER_CASE_ERROR, params)
    written += figures.case_figures(run, folder, "case_0.3_0.3")
    for path in written:
        print(f"wrote {path}")
    return EXIT_OK


def run_maneuver(args):
    import numpy as np

    from swerve.control import figures
    from swerve.control.actuators import ActuatorLimits
    from swerve.control.tracking import simulate_tracking
    from swerve.vehicle import VehicleParams

    folder = fresh_folder(args.out, "maneuver")
    started = time.perf_counter()
    design = design_from_args(args)
    params = VehicleParams()
    gain = design.K if args.controller == "lpv" else np.zeros_like(design.K)
    initial = np.zeros(8)
    initial[:2] = args.dv0, args.du0
    run = simulate_tracking(design.reference, gain, initial, params)
    summary = {
        "scenario": "paper-maneuver (vehicle model only, no traffic engine)",
        "controller": args.controller,
        "design": args.design,
        "maneuver": design.report["maneuver"],
        "initial_error": {"dv0_mps": args.dv0, "du0_mps": args.du0},
        **run.summary(settle_s=2.0),
        "steer_limit_rad": ActuatorLimits().steer_max_rad,
        "wall_time_s": time.perf_counter() - started,
    }
    written = figures.case_figures(run, folder, "run")
    written.append(figures.reference_figure(design.reference, folder / "reference.png"))
    written.insert(0, folder / "summary.json")
    summary["outputs"] = [str(p) for p in written]
    written[0].write_text(json.dumps(summary, indent=2))
    print(
        f"{summary['scenario']}: {summary['controller']} controller, {summary['status']}; "
        f"max |y_L| {summary['max_lateral_error_m'] * 100:.1f} cm"
        + (
            f", after 2 s {summary['max_lateral_error_after_2s_m'] * 100:.2f} cm"
            if summary["max_lateral_error_after_2s_m"] is not None
            else ""
        )
    )
    for path in written:
        print(f"wrote {path}")
    return EXIT_OK


