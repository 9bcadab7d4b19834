"""The `swerve` command line: run, list, maneuver, synth, roa, figures.

Exit status: 0 the command ran (whatever the outcome it reports), 2 bad input
(one line on stderr), 3 a numerical outcome that leaves nothing to report
(infeasible LMIs, an unreachable reference), 1 an internal failure.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
import traceback
from pathlib import Path

from .backend import BACKENDS

EXIT_OK, EXIT_INTERNAL, EXIT_BAD_INPUT, EXIT_NUMERICAL = 0, 1, 2, 3


class UsageError(Exception):
    """Bad input: reported in one line, exit 2."""


class _Parser(argparse.ArgumentParser):
    def error(self, message):  # one line, no usage dump
        raise UsageError(f"{self.prog}: {message}")


def _positive(kind):
    def parse(text):
        try:
            value = kind(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected a positive {kind.__name__}, got {text!r}") from None
        if not value > 0:
            raise argparse.ArgumentTypeError(f"expected a positive {kind.__name__}, got {text!r}")
        return value

    return parse


def _seed(text):
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected an integer in [0, 2^31), got {text!r}") from None
    if not 0 <= value < 2**31:
        raise argparse.ArgumentTypeError(f"expected an integer in [0, 2^31), got {text!r}")
    return value


def _add_maneuver(parser):
    parser.add_argument("--speed-kmh", type=_positive(float), default=70.0, help="entry speed [km/h] (70)")
    parser.add_argument("--offset-m", type=_positive(float), default=6.0, help="lateral offset [m] (6)")
    parser.add_argument("--side", choices=("left", "right"), default="left", help="avoidance side (left)")
    parser.add_argument(
        "--design",
        choices=("default", "paper-strip", "paper-as-printed"),
        default="default",
        help="controller design: default (reduced model, strip [-40,-1]), paper-strip (reduced, [-40,-2]), "
        "paper-as-printed (full model, [-40,-2], feasibility; diverges)",
    )
    parser.add_argument("--no-cache", action="store_true", help="recompute instead of loading from the cache")


def _output_file(text):
    path = Path(text)
    if path.is_dir():
        raise argparse.ArgumentTypeError(f"{text} is a folder, expected a file path")
    if not path.parent.exists():
        raise argparse.ArgumentTypeError(f"folder {path.parent} does not exist")
    return path


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(prog="swerve", description="Emergency collision-avoidance control in simulated traffic.")
    commands = parser.add_subparsers(dest="command", required=True, parser_class=_Parser)

    run = commands.add_parser("run", help="run a traffic scenario; writes summary.json, episode.npz, episode.mp4")
    run.add_argument("scenario", nargs="?", default="highway-obstacle", help="library name or TOML path (highway-obstacle)")
    run.add_argument("--backend", choices=BACKENDS, default="highway-env", help="traffic engine (highway-env)")
    run.add_argument("--seed", type=_seed, help="traffic seed (the spec's traffic.seed)")
    run.add_argument("--controller", choices=("lpv", "open-loop", "none"), help="override controller.kind")
    run.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", help="override a spec key (repeatable)")
    run.add_argument("--out", type=Path, help="output folder (a fresh one under ./runs/)")
    run.add_argument("--no-video", action="store_true", help="do not record episode.mp4")

    commands.add_parser("list", help="the scenario library, one line each")

    maneuver = commands.add_parser(
        "maneuver", help="the paper's maneuver in closed loop on the vehicle model alone; summary and plots"
    )
    _add_maneuver(maneuver)
    maneuver.add_argument("--dv0", type=float, default=0.3, help="initial longitudinal speed error [m/s] (0.3)")
    maneuver.add_argument("--du0", type=float, default=0.3, help="initial lateral speed error [m/s] (0.3)")
    maneuver.add_argument("--controller", choices=("lpv", "open-loop"), default="lpv", help="lpv or open-loop (lpv)")
    maneuver.add_argument("--out", type=Path, help="output folder (a fresh one under ./runs/)")

    synth = commands.add_parser("synth", help="synthesize the LPV gain and print the verification report")
    _add_maneuver(synth)
    synth.add_argument("--json", type=_output_file, help="write the report as JSON")
    synth.add_argument("--export", type=_output_file, help="write K, vertices and A~(t), B~(t) to an .npz")

    roa = commands.add_parser("roa", help="empirical region of attraction on a grid of (dv0, du0)")
    _add_maneuver(roa)
    roa.add_argument("--grid", type=_positive(int), default=33, help="points per axis (33)")
    roa.add_argument("--range", type=_positive(float), default=4.0, help="grid spans [-M, M] m/s (4)")
    roa.add_argument("--out", type=Path, help="output folder for roa.csv and roa.png (a fresh one under ./runs/)")
    roa.add_argument("--json", type=_output_file, help="write the summary as JSON")

    figures = commands.add_parser("figures", help="the paper's result figures as PNG")
    _add_maneuver(figures)
    figures.add_argument("--out", type=Path, help="output folder (a fresh one under ./runs/)")
    figures.add_argument("--grid", type=_positive(int), default=21, help="RoA grid points per axis (21)")
    figures.add_argument("--range", type=_positive(float), default=4.0, help="RoA grid half-width [m/s] (4)")
    return parser


def _fresh_folder(given: Path | None, stem: str) -> Path:
    if given is not None:
        if given.exists() and not given.is_dir():
            raise UsageError(f"swerve: --out {given} exists and is not a folder")
        given.mkdir(parents=True, exist_ok=True)
        return given
    folder = Path("runs") / f"{stem}-{time.strftime('%Y%m%d-%H%M%S')}"
    suffix = 1
    while folder.exists():
        folder = folder.with_name(f"{stem}-{time.strftime('%Y%m%d-%H%M%S')}-{suffix}")
        suffix += 1
    folder.mkdir(parents=True)
    return folder


def _design(args):
    from control.design import DEFAULT_DESIGN, PAPER_AS_PRINTED, PAPER_STRIP_REDUCED, design_controller
    from control.reference import ManeuverSpec

    options = {"default": DEFAULT_DESIGN, "paper-strip": PAPER_STRIP_REDUCED, "paper-as-printed": PAPER_AS_PRINTED}
    spec = ManeuverSpec(speed_kmh=args.speed_kmh, offset_m=args.offset_m, side=args.side)
    return design_controller(spec, options=options[args.design], use_cache=not args.no_cache)


def _print_synth(report):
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


def _cmd_synth(args):
    import numpy as np

    design = _design(args)
    _print_synth(design.report)
    if args.json:
        args.json.write_text(json.dumps(design.report, indent=2))
        print(f"wrote {args.json}")
    if args.export:
        np.savez(args.export, **design.arrays)
        print(f"wrote {args.export}")
    return EXIT_OK


def _cmd_roa(args):
    from tqdm import tqdm

    from control.figures import roa_figure
    from control.roa import region_of_attraction, write_csv
    from vehicle import VehicleParams

    folder = _fresh_folder(args.out, "roa")
    design = _design(args)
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


def _cmd_figures(args):
    import numpy as np

    from control import figures
    from control.design import PAPER_CASE_ERROR
    from control.feedback import simulate_tracking
    from control.roa import region_of_attraction
    from vehicle import VehicleParams

    folder = _fresh_folder(args.out, "figures")
    design = _design(args)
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


def _cmd_run(args):
    from .runner import run_episode
    from .spec import load_scenario

    overrides = list(args.set)
    if args.controller:
        overrides.append(f"controller.kind={args.controller}")
    spec = load_scenario(args.scenario, overrides)
    folder = _fresh_folder(args.out, spec.name)
    result = run_episode(spec, args.backend, args.seed, folder, video=not args.no_video)
    s = result.summary
    if s["backend_error"]:
        verdict = f"STOPPED by the engine: {s['backend_error']}"
    elif s["collided"]:
        verdict = f"COLLISION with the {s['collided_with']}"
    elif s["diverged"]:
        verdict = f"ego {s['ego_status'].upper()}"
    else:
        verdict = "no collision"
    clearance = s["min_clearance_obstacle_m"]
    lines = [
        f"{s['scenario']} on {s['backend']}, seed {s['seed']}, controller {s['controller']}: {verdict}",
        "  trigger    "
        + (
            f"at {s['trigger_time_s']:.2f} s, TTC {s['ttc_at_trigger_s']:.2f} s, side {s['side']}"
            if s["triggered"] and s["ttc_at_trigger_s"] is not None
            else (f"at {s['trigger_time_s']:.2f} s, side {s['side']}" if s["triggered"] else "none")
        ),
        "  obstacle   " + (f"closest {clearance:.2f} m" if clearance is not None else "none"),
        f"  tracking   max |lateral error| {s['max_lateral_error_m'] * 100:.1f} cm, rms {s['rms_lateral_error_m'] * 100:.1f} cm",
        f"  commands   max |steer| {s['max_abs_steer_rad']:.3f} rad, max |torque| {s['max_abs_torque_nm']:.0f} N m, "
        f"peak lateral acceleration {s['peak_lateral_accel_mps2']:.2f} m/s^2",
        f"  episode    {s['duration_s']:.2f} s simulated in {s['wall_time_s']:.1f} s; final lane {s['final_lane']}, "
        f"{s['final_speed_kmh']:.1f} km/h" + ("; left the road" if s["offroad"] else ""),
    ]
    print("\n".join(lines))
    for name in ("summary.json", "episode.npz", "episode.mp4"):
        if (folder / name).exists():
            print(f"wrote {folder / name}")
    return EXIT_OK


def _cmd_list(args):
    from .spec import library_names, load_scenario

    for name in library_names():
        print(f"{name:<24} {load_scenario(name).description}")
    return EXIT_OK


def _cmd_maneuver(args):
    import numpy as np

    from control import figures
    from control.feedback import ActuatorLimits, simulate_tracking
    from vehicle import VehicleParams

    folder = _fresh_folder(args.out, "maneuver")
    started = time.perf_counter()
    design = _design(args)
    params = VehicleParams()
    gain = design.K if args.controller == "lpv" else np.zeros_like(design.K)
    initial = np.zeros(8)
    initial[:2] = args.dv0, args.du0
    run = simulate_tracking(design.reference, gain, initial, params)
    err = run.errors
    limits = ActuatorLimits()
    finite = np.isfinite(err[:, 6])
    after_2s = design.reference.t >= 2.0
    summary = {
        "scenario": "paper-maneuver (vehicle model only, no traffic engine)",
        "controller": args.controller,
        "design": args.design,
        "maneuver": design.report["maneuver"],
        "initial_error": {"dv0_mps": args.dv0, "du0_mps": args.du0},
        "status": ("ran", "diverged", "lost")[run.status],
        "stopped_at_s": None if run.status == 0 else run.stopped_at_s,
        "max_lateral_error_m": float(np.max(np.abs(err[finite, 6]))),
        "max_lateral_error_after_2s_m": float(np.max(np.abs(err[finite & after_2s, 6]))) if run.status == 0 else None,
        "rms_lateral_error_m": float(np.sqrt(np.mean(err[finite, 6] ** 2))),
        "final_lateral_error_m": float(err[-1, 6]) if run.status == 0 else None,
        "max_abs_steer_rad": float(np.nanmax(np.abs(run.commands[:, 0]))),
        "max_abs_torque_nm": float(np.nanmax(np.abs(run.commands[:, 1:]))),
        "steer_limit_rad": limits.steer_max_rad,
        "duration_s": float(design.reference.t[-1]),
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


COMMANDS = {
    "run": _cmd_run,
    "list": _cmd_list,
    "maneuver": _cmd_maneuver,
    "synth": _cmd_synth,
    "roa": _cmd_roa,
    "figures": _cmd_figures,
}


def main(argv=None) -> int:
    from control.synthesis import SynthesisInfeasible

    try:
        args = build_parser().parse_args(argv)
        return COMMANDS[args.command](args)
    except UsageError as error:
        print(f"{error}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except ValueError as error:
        print(f"swerve: error: {error}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except SynthesisInfeasible as error:
        print(f"swerve: synthesis failed: {error}", file=sys.stderr)
        return EXIT_NUMERICAL
    except RuntimeError as error:
        print(f"swerve: numerical failure: {error}", file=sys.stderr)
        return EXIT_NUMERICAL
    except KeyboardInterrupt:
        print("swerve: interrupted", file=sys.stderr)
        return 130
    except Exception as error:  # noqa: BLE001 - the last line of defence: one line, exit 1
        if os.environ.get("SWERVE_DEBUG"):
            traceback.print_exc()
        print(f"swerve: internal error: {type(error).__name__}: {error} (SWERVE_DEBUG=1 shows the traceback)", file=sys.stderr)
        return EXIT_INTERNAL


if __name__ == "__main__":
    sys.exit(main())
