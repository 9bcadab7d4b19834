"""The controller commands: synth, roa, figures, maneuver (the vehicle model and the paper's controller alone)."""

from __future__ import annotations

import argparse
import dataclasses
import sys
import time

from swerve.cli.common import (
    EXIT_INTERNAL,
    EXIT_NUMERICAL,
    EXIT_OK,
    OutputFolder,
    add_maneuver_options,
    add_out_options,
    add_output_file,
    add_plant_options,
    bounded,
    bounded_int,
    design_from_args,
    plant_from_args,
    target_folder,
    write_json,
)

#: The commands of this module and their one-line help, listed by `swerve --help` without building them.
COMMANDS = {
    "maneuver": "the paper's maneuver in closed loop on the vehicle model alone; summary and plots",
    "synth": "synthesize the LPV gain and print the verification report",
    "roa": "empirical region of attraction on a grid of (dv0, du0)",
    "figures": "the paper's result figures as PNG",
}


GRID_POINTS = bounded_int(2, 201)  # 201^2 runs take about five minutes and little memory
GRID_RANGE = bounded(0.0, 10.0, low_inclusive=False, unit=" m/s")
INITIAL_ERROR = bounded(-10.0, 10.0, unit=" m/s")


def add_commands(commands) -> None:
    maneuver = commands.add_parser("maneuver", help=COMMANDS["maneuver"])
    add_maneuver_options(maneuver)
    maneuver.add_argument("--dv0", type=INITIAL_ERROR, default=0.3, help="initial longitudinal speed error [m/s] (0.3)")
    maneuver.add_argument("--du0", type=INITIAL_ERROR, default=0.3, help="initial lateral speed error [m/s] (0.3)")
    add_controller_options(maneuver)
    add_out_options(maneuver, "summary.json and the plots")
    add_plant_options(maneuver)
    maneuver.set_defaults(handler=run_maneuver)

    synth = commands.add_parser("synth", help=COMMANDS["synth"])
    add_maneuver_options(synth)
    add_output_file(synth, "--json", help="write the report as JSON")
    add_output_file(synth, "--export", help="write K, vertices and A~(t), B~(t) to an .npz")
    synth.add_argument("--force", action="store_true", help="replace existing --json and --export files")
    synth.set_defaults(handler=run_synth)

    roa = commands.add_parser("roa", help=COMMANDS["roa"])
    add_maneuver_options(roa)
    roa.add_argument("--grid", type=GRID_POINTS, default=33, help="points per axis, 2 to 201 (33)")
    roa.add_argument("--range", type=GRID_RANGE, default=4.0, help="grid spans [-M, M] m/s, M in (0, 10] (4)")
    add_controller_options(roa)
    roa.add_argument("--workers", type=bounded_int(1, 64), default=2, help="processes for a law run point by point (2)")
    add_out_options(roa, "roa.csv and roa.png")
    add_output_file(roa, "--json", help="write the summary as JSON")
    add_plant_options(roa)
    roa.set_defaults(handler=run_roa)

    figures = commands.add_parser("figures", help=COMMANDS["figures"])
    add_maneuver_options(figures)
    add_out_options(figures, "the figures")
    figures.add_argument("--grid", type=GRID_POINTS, default=21, help="RoA grid points per axis, 2 to 201 (21)")
    figures.add_argument("--range", type=GRID_RANGE, default=4.0, help="RoA grid half-width [m/s], in (0, 10] (4)")
    figures.set_defaults(handler=run_figures)


def _lmi_line(check) -> str:
    """The LMIs measured at the accepted point (`swerve.control.synthesis.check_lmis`), and how it was accepted."""
    if not isinstance(check, dict) or check.get("right_max") is None:
        return "lmis         not measured"
    how = "solver optimal" if check["accepted_by"] == "optimal" else f"accepted by its residuals ({check['status']})"
    return (
        f"lmis         {how}: right edge max eig {check['right_max']:.6g}, left edge min eig "
        f"{check['left_min']:.6g}, min eig Q {check['q_min']:.10g}, cond Q {check['q_condition']:.3g}"
        + ("" if check["holds"] else " (short of the stated margins)")
    )


def print_synth(report, verified: bool):
    """Print the synthesis `report`; `verified` is `Design.verified`: the checks passed on the gain returned."""
    case = report["paper_case"]
    m = report["maneuver"]
    d = report["design"]
    torque = report["torque"]
    lines = [
        f"maneuver     {m['speed_kmh']:g} km/h, {m['offset_m']:g} m {m['side']}",
        f"design       {d['model']} model, strip [{d['strip'][0]:g}, {d['strip'][1]:g}] 1/s, {d['objective']}, "
        f"K_sigma {d['sector']}, inputs {', '.join(report['design_inputs'])}",
        f"cars         {len(report['plants'])}: {'; '.join(report['plants'])}",
        f"polytope     {report['vertices']} vertices over {len(report['parameters'])} parameters:",
    ]
    for p in report["parameters"]:
        score = "mandated" if p["score"] is None else f"score {p['score']:.3f}"
        lines.append(f"               {p['entry']:<20} [{p['lower']:+.4g}, {p['upper']:+.4g}]  {score}")
    poles = report["vertex_poles"]
    lines += [
        f"solver       {report['solver']} ({report['status']}), {report['solve_time_s']:.2f} s"
        + (" [from cache]" if report["from_cache"] else ""),
        _lmi_line(report.get("lmi_check")),
        f"vertices     closed-loop Re in [{poles['real_min']:.3f}, {poles['real_max']:.3f}]"
        f" -> {'inside' if poles['in_strip'] else 'OUTSIDE'} the strip",
        f"gain         ||K||_2 = {report['gain_norm']:.4g} (mixed units), "
        f"scaled bound {report['gain_bound_scaled']:.4g}",
        f"torque       net part {torque['net_gain_norm']:.4g}, "
        f"opposed (front against rear) {torque['opposed_gain_norm']:.3g}"
        + (
            f"; split {torque['front_share']:.2f} front" if torque["front_share"] is not None else "; independent axles"
        ),
    ]
    verification = report["verification"]
    limits = verification["thresholds"]
    branches = any("linear_drive" in car for car in verification["cars"])
    lines.append(
        f"verification {'PASSED' if verified else 'FAILED'}: per car, the worst-direction growth "
        f"of the time-varying linear loop (<= 10^{limits['worst_direction_max_log10']:g}, peak <= "
        f"{limits['transient_peak_max']:g}), the frozen-time worst Re (<= {limits['frozen_max_real']:g} 1/s), "
        "the paper case" + ("; linear checks on the braking / driving branch of the axle split" if branches else "")
    )
    for car in verification["cars"]:
        lin, run = car["linear"], car["nonlinear"]
        after = run["max_lateral_error_after_2s_m"]
        drive = car.get("linear_drive")
        lines.append(
            f"  {car['plant']:<30} 10^{lin['worst_log10']:+.2f} (peak 10^{lin['peak_log10']:+.2f}), "
            f"Re {lin['frozen_worst_real']:+.3f}"
            + (
                f" / 10^{drive['worst_log10']:+.2f} (peak 10^{drive['peak_log10']:+.2f}), "
                f"Re {drive['frozen_worst_real']:+.3f}"
                if drive is not None
                else ""
            )
            + f", paper case {run['status']}"
            + (f" {after * 100:.2f} cm" if after is not None else "")
        )
    delayed = verification["delayed"]
    after = delayed["max_lateral_error_after_2s_m"]
    lines.append(
        f"  {'nominal, ' + format(delayed['delay_s'] * 1e3, 'g') + ' ms delay':<30} paper case {delayed['status']}"
        + (f" {after * 100:.2f} cm" if after is not None else "")
        + ("" if delayed["converged"] else " (not converged)")
    )
    for failure in verification["failed"]:
        lines.append(f"  FAILED: {failure}")
    if case["status"] == "ran":
        lines.append(
            "paper case   dv0 = du0 = 0.3 m/s: max |y_L| after 2 s = "
            f"{case['max_lateral_error_after_2s_m'] * 100:.2f} cm,"
            f" peak torque {case['peak_abs_torque_nm']:.0f} N m"
        )
    else:
        lines.append(f"paper case   dv0 = du0 = 0.3 m/s: {case['status'].upper()}")
    print("\n".join(lines))


def controller_argument(text):
    """An argument type: the controller `text` names, resolved now (`resolve_controller`): a `ControllerRef`.

    Every --controller and --controllers takes it: the command passes the
    object on (to the spec, the containment, the identities), never the
    name. A name that does not resolve to a `Controller` class (unknown, not
    importable, raising on import, not a subclass) is refused in one line
    before anything is computed (exit 2).
    """
    from swerve.control.controllers import resolve_controller

    try:
        return resolve_controller(text)
    except ValueError as error:
        raise argparse.ArgumentTypeError(str(error)) from None


def controller_choices() -> str:
    """The controllers a --controller takes, for its help: the built-in names, the installed plug-ins, paths."""
    from swerve.control.controllers import CONTROLLERS

    plugins = ", ".join(CONTROLLERS.plugin_names()) or "none installed"
    text = (
        f"a built-in controller ({', '.join(CONTROLLERS.builtin_names())}), an installed plug-in ({plugins}) "
        "or a module:Class path (docs/controller-api.md)"
    )
    if CONTROLLERS.shadowed:
        text += f"; ignored, their name is a built-in one: {'; '.join(CONTROLLERS.shadowed)}"
    return text.replace("%", "%%")


def add_controller_options(parser) -> None:
    """--controller (any controller the registry resolves) and --control-hz (the rate its law runs at)."""
    parser.add_argument(
        "--controller",
        type=controller_argument,
        default="lpv",
        metavar="NAME",
        help=f"the controller tracking the maneuver: {controller_choices()}; lpv takes --design (lpv)",
    )
    parser.add_argument(
        "--control-hz",
        type=int,
        choices=CONTROL_RATES_HZ,
        default=1000,
        help="control rate [Hz]; the reference is integrated at 1 kHz (1000)",
    )


CONTROL_RATES_HZ = (100, 125, 200, 250, 500, 1000)  # divide the reference's 1 kHz


def is_lpv(args) -> bool:
    """Whether --controller is the built-in LPV controller, whose gain is the design the maneuver options ask for."""
    return args.controller.name == "lpv"


def contained_controller(args, timed=True):
    """--controller created inside the containment
    (`swerve.control.controllers.contained`), budget one control period.
    """
    from swerve.control.controllers.contained import contain

    return contain(args.controller, period_s=1.0 / args.control_hz, timed=timed)


def controller_law(args, design, params, controller=None):
    """The law of --controller on the maneuver's reference: the LPV design asked for, or another controller's.

    `controller` is the contained --controller (`contained_controller`) for
    any controller but lpv, whose gain is the design asked for.
    """
    from swerve.control.laws import StaticGainLaw

    if is_lpv(args):
        return StaticGainLaw(design.K, {"controller": "lpv", "design_key": design.report["cache_key"]})
    return (controller or contained_controller(args)).design(design.reference, params)


def controller_failed(fault) -> int:
    """A controller fault in roa or maneuver: one line on stderr (the
    user traceback with SWERVE_DEBUG=1), exit 1.

    Exit 1, not 2: the controller was loaded and the computation began
    (names that cannot be loaded are refused with exit 2 before it), then the
    controller's own code failed and the command has no result to write.
    """
    import os

    if os.environ.get("SWERVE_DEBUG") and fault.traceback:
        print(fault.traceback, file=sys.stderr, end="")
    print(f"swerve: error: {fault.line()}; nothing was written", file=sys.stderr)
    return EXIT_INTERNAL


def reference_or_design(args):
    """The LPV design of the maneuver options for --controller lpv; for another controller only its reference.

    Either has `.reference`; only the LPV one has `.K` and `.report` (the other controllers design their own law).
    """
    import types

    from swerve.control.reference import ManeuverSpec, reference_maneuver

    if is_lpv(args):
        return design_from_args(args)
    spec = ManeuverSpec(speed_kmh=args.speed_kmh, offset_m=args.offset_m, side=args.side)
    return types.SimpleNamespace(reference=reference_maneuver(spec, use_cache=not args.no_cache))


def run_synth(args):
    import numpy as np

    design = design_from_args(args)
    print_synth(design.report, design.verified)
    if args.json:
        write_json(args.json, design.report)
        print(f"wrote {args.json}")
    if args.export:
        np.savez(args.export, **design.arrays)
        print(f"wrote {args.export}")
    return EXIT_OK if design.verified else EXIT_NUMERICAL


def run_roa(args):
    from tqdm import tqdm

    from swerve.control.controllers.contained import ControllerFault
    from swerve.control.figures import roa_figure
    from swerve.control.roa import controller_region_of_attraction, region_of_attraction, write_csv
    from swerve.vehicle import VehicleParams

    outputs = OutputFolder(target_folder(args.out, "roa", args.force))
    design = reference_or_design(args)
    plant, delay_s, plant_record = plant_from_args(args, VehicleParams())
    control_dt = 1.0 / args.control_hz
    try:
        with tqdm(total=args.grid**2, unit="run", desc="region of attraction", file=sys.stderr) as bar:
            progress = lambda done, total: bar.update(done - bar.n)  # noqa: E731
            if is_lpv(args):
                roa = region_of_attraction(
                    design.reference,
                    design.K,
                    plant,
                    grid=args.grid,
                    range_mps=args.range,
                    progress=progress,
                    delay_s=delay_s,
                    control_dt=control_dt,
                )
            else:  # every worker gets a copy of the contained controller; a fault in one comes back here
                controller = contained_controller(args, timed=False)
                roa = controller_region_of_attraction(
                    controller,
                    design.reference,
                    VehicleParams(),
                    plant,
                    args.grid,
                    args.range,
                    control_dt=control_dt,
                    delay_s=delay_s,
                    workers=args.workers,
                    progress=progress,
                )
    except ControllerFault as fault:
        return controller_failed(fault)
    summary = {
        "controller": args.controller.name,
        "control_hz": args.control_hz,
        "design": args.design if is_lpv(args) else None,
        "controller_identity": args.controller.identity,
        **plant_record,
        **roa.summary(),
    }
    with outputs as work:
        write_csv(roa, work / "roa.csv", plant_record)
        roa_figure(roa, work / "roa.png")
    print(
        f"region of attraction: {summary['converged_fraction']:.1%} of {summary['grid_points']} converged, "
        f"all converged within +-{summary['largest_converged_square_mps']:g} m/s "
        f"({summary['lost_points']} lost, {summary['diverged_points']} diverged), {summary['wall_time_s']:.1f} s"
    )
    print(f"wrote {', '.join(str(path) for path in outputs.written)}")
    if args.json:
        write_json(args.json, summary)
        print(f"wrote {args.json}")
    return EXIT_OK


def run_figures(args):
    import numpy as np

    from swerve.control import figures
    from swerve.control.design import PAPER_CASE_ERROR
    from swerve.control.roa import region_of_attraction
    from swerve.control.tracking import simulate_tracking
    from swerve.vehicle import VehicleParams

    outputs = OutputFolder(target_folder(args.out, "figures", args.force))
    design = design_from_args(args)
    params = VehicleParams()
    reference = design.reference
    poles = np.linalg.eigvals(design.arrays["A_vertices"] + design.arrays["B_vertices"] @ design.arrays["K_design"])
    worst = (design.arrays["t"], design.arrays["trajectory_worst_real"])
    roa = region_of_attraction(reference, design.K, params, grid=args.grid, range_mps=args.range)
    run = simulate_tracking(reference, design.K, PAPER_CASE_ERROR, params)
    with outputs as work:
        figures.reference_figure(reference, work / "reference.png")
        figures.sector_figure(reference, design.arrays["slopes"], design.arrays["paper_slopes"], work / "sectors.png")
        figures.lmi_region_figure(poles, design.report["strip"], worst, work / "lmi_region.png")
        figures.roa_figure(roa, work / "roa.png")
        figures.case_figures(run, work, "case_0.3_0.3")
    for path in outputs.written:
        print(f"wrote {path}")
    return EXIT_OK


def run_maneuver(args):
    import numpy as np

    from swerve.common.provenance import software_identity
    from swerve.control import figures
    from swerve.control.actuators import ActuatorLimits
    from swerve.control.controllers.contained import ControllerFault
    from swerve.control.tracking import simulate_tracking
    from swerve.vehicle import VehicleParams

    outputs = OutputFolder(target_folder(args.out, "maneuver", args.force))
    started = time.perf_counter()
    design = reference_or_design(args)
    plant, delay_s, plant_record = plant_from_args(args, VehicleParams())
    initial = np.zeros(8)
    initial[:2] = args.dv0, args.du0
    try:
        controller = None if is_lpv(args) else contained_controller(args)
        law = controller_law(args, design, VehicleParams(), controller)
        run = simulate_tracking(
            design.reference, law, initial, plant, delay_s=delay_s, control_dt=1.0 / args.control_hz
        )
    except ControllerFault as fault:
        return controller_failed(fault)
    summary = {
        "scenario": "paper-maneuver (vehicle model only, no traffic engine)",
        "controller": args.controller.name,
        "controller_identity": args.controller.identity,
        "control_hz": args.control_hz,
        "design": args.design if is_lpv(args) else None,
        "design_key": law.identity.get("design_key"),  # the design cache entry of the gain (lpv), else null
        "law": law.identity,
        "controller_timing": None if controller is None else controller.timing(),
        **plant_record,
        "maneuver": dataclasses.asdict(design.reference.spec),
        "initial_error": {"dv0_mps": args.dv0, "du0_mps": args.du0},
        **run.summary(settle_s=2.0),
        "steer_limit_rad": ActuatorLimits().steer_max_rad,
        "software": software_identity(),
        "wall_time_s": time.perf_counter() - started,
    }
    with outputs as work:
        names = [path.name for path in figures.case_figures(run, work, "run")]
        names.append(figures.reference_figure(design.reference, work / "reference.png").name)
        summary["outputs"] = ["summary.json", *names]  # beside summary.json
        write_json(work / "summary.json", summary)
    print(
        f"{summary['scenario']}: {summary['controller']} controller, {summary['status']}; "
        f"max |y_L| {summary['max_lateral_error_m'] * 100:.1f} cm"
        + (
            f", after 2 s {summary['max_lateral_error_after_2s_m'] * 100:.2f} cm"
            if summary["max_lateral_error_after_2s_m"] is not None
            else ""
        )
    )
    for path in outputs.written:
        print(f"wrote {path}")
    return EXIT_OK
