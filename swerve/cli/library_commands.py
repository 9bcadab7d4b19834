"""The maneuver-library commands: precompute (build one) and library (describe one)."""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

from swerve.cli.common import EXIT_OK, bounded, bounded_int, output_file

#: The commands of this module and their one-line help, listed by `swerve --help` without building them.
COMMANDS = {
    "precompute": "build a maneuver library: lane-change references and verified gains over a grid",
    "library": "what a maneuver library holds and whether it is current",
}


WORKERS = bounded_int(1, 64)


def number_list(text: str) -> tuple[float, ...]:
    """An argument type: numbers separated by commas, each a value or a range START:STOP:STEP (STOP included)."""
    values = []
    for item in text.split(","):
        parts = item.strip().split(":")
        try:
            numbers = [float(part) for part in parts]
        except ValueError:
            raise argparse.ArgumentTypeError(
                f"expected numbers or START:STOP:STEP ranges, got {item.strip()!r}"
            ) from None
        if len(numbers) == 1:
            values.append(numbers[0])
        elif len(numbers) == 3 and numbers[2] > 0 and numbers[0] <= numbers[1]:
            start, stop, step = numbers
            count = int(round((stop - start) / step))
            if count > 1000 or abs(start + count * step - stop) > 1e-9 * max(1.0, abs(stop)):
                raise argparse.ArgumentTypeError(f"range {item.strip()!r} must step from START to STOP exactly")
            values.extend(start + k * step for k in range(count + 1))
        else:
            raise argparse.ArgumentTypeError(
                f"a range is START:STOP:STEP with START <= STOP and STEP > 0, got {item.strip()!r}"
            )
    return tuple(values)


def optional_list(text: str) -> tuple[float, ...]:
    """`number_list`, or "none" for no values."""
    return () if text.strip().lower() == "none" else number_list(text)


def whole_list(text: str) -> tuple[int, ...]:
    values = number_list(text)
    if any(v != int(v) for v in values):
        raise argparse.ArgumentTypeError(f"expected whole numbers, got {text!r}")
    return tuple(int(v) for v in values)


def add_commands(commands) -> None:
    from swerve.control.library import LibraryGrid

    default = LibraryGrid()
    show = lambda values: ",".join(f"{v:g}" for v in values)  # noqa: E731
    build = commands.add_parser("precompute", help=COMMANDS["precompute"])
    build.add_argument(
        "--out",
        type=output_file,
        default="maneuver-library.npz",
        help="the library file to write (maneuver-library.npz)",
    )
    build.add_argument("--force", action="store_true", help="replace --out if it exists")
    build.add_argument(
        "--speeds-kmh",
        type=number_list,
        default=default.speeds_kmh,
        help=f"entry speeds, values or START:STOP:STEP ({show(default.speeds_kmh)})",
    )
    build.add_argument(
        "--lane-widths-m",
        type=number_list,
        default=default.lane_widths_m,
        help=f"lane widths; offsets are every lanes x width ({show(default.lane_widths_m)})",
    )
    build.add_argument(
        "--lanes", type=whole_list, default=default.lanes, help=f"lanes moved over ({show(default.lanes)})"
    )
    build.add_argument(
        "--periods-s", type=number_list, default=default.periods_s, help=f"steering periods ({show(default.periods_s)})"
    )
    # the two families beside the coasting sine lane changes: their levels (or none) and the lanes they move over
    for levels, lanes, what in (
        ("braking_mps2", "braking_lanes", "braking levels of the lane changes that also brake"),
        ("emergency_periods_s", "emergency_lanes", "periods of the emergency lane changes"),
    ):
        values = getattr(default, levels)
        build.add_argument(
            "--" + levels.replace("_", "-"),
            type=optional_list,
            default=values,
            help=f"{what}, or none ({show(values)})",
        )
        values = getattr(default, lanes)
        build.add_argument(
            "--" + lanes.replace("_", "-"),
            type=whole_list,
            default=values,
            help=f"lanes those move over ({show(values)})",
        )
    build.add_argument(
        "--cruise-speeds-mps",
        type=number_list,
        default=default.cruise_speeds_mps,
        help="lane-keeping gain speeds (5:42:1)",
    )
    build.add_argument(
        "--settle-s",
        type=bounded(0.5, 10.0),
        default=default.settle_s,
        help=f"straight driving after the steering ({default.settle_s:g})",
    )
    build.add_argument("--workers", type=WORKERS, default=min(2, os.cpu_count() or 1), help="processes (2)")
    build.add_argument(
        "--reuse",
        type=Path,
        default=None,
        help="a library whose rows this build would make again (same code, car and design tiers) lends them: "
        "only the other points are built",
    )
    build.set_defaults(handler=run_precompute)

    describe = commands.add_parser("library", help=COMMANDS["library"])
    describe.add_argument("path", nargs="?", help="a library file (the one shipped with swerve)")
    describe.set_defaults(handler=run_describe)


def run_precompute(args):
    from tqdm import tqdm

    from swerve.control.library import LibraryGrid, ManeuverLibrary, build_library

    grid = LibraryGrid(
        speeds_kmh=args.speeds_kmh,
        lane_widths_m=args.lane_widths_m,
        lanes=args.lanes,
        periods_s=args.periods_s,
        settle_s=args.settle_s,
        cruise_speeds_mps=args.cruise_speeds_mps,
        braking_mps2=args.braking_mps2,
        braking_lanes=args.braking_lanes,
        emergency_periods_s=args.emergency_periods_s,
        emergency_lanes=args.emergency_lanes,
    )
    if args.out.exists() and not args.force:
        raise ValueError(f"{args.out} exists (--force replaces it)")
    reuse = ManeuverLibrary.load(args.reuse) if args.reuse is not None else None
    total = len(grid.points()) + len(grid.cruise_speeds_mps)

    def progress(done, total_tasks):
        bar.total = total_tasks  # fewer than the grid's when rows are reused
        bar.update(done - bar.n)

    with tqdm(total=total, unit="design", desc="precompute", file=sys.stderr, delay=3.0) as bar:
        library = build_library(grid, workers=args.workers, progress=progress, reuse=reuse)
    library.save(args.out)
    print("\n".join(library.describe()))
    print(f"wrote {args.out}")
    return EXIT_OK


def run_describe(args):
    from swerve.control.library import ManeuverLibrary

    library = ManeuverLibrary.load(args.path)
    print("\n".join(library.describe()))
    stale = library.stale_reason()
    print(f"  current: {'no, ' + stale if stale else 'yes, the vehicle model gives the probe recorded at its build'}")
    return EXIT_OK
