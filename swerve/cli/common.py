"""What every command shares: one-line errors, argument types, output folders, the maneuver options."""

from __future__ import annotations

import argparse
import time
from pathlib import Path

EXIT_OK, EXIT_INTERNAL, EXIT_BAD_INPUT, EXIT_NUMERICAL = 0, 1, 2, 3


class UsageError(Exception):
    """Bad input: reported in one line, exit 2."""


class Parser(argparse.ArgumentParser):
    def error(self, message):  # one line, no usage dump
        raise UsageError(f"{self.prog}: {message}")


def positive(kind):
    def parse(text):
        try:
            value = kind(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected a positive {kind.__name__}, got {text!r}") from None
        if not value > 0:
            raise argparse.ArgumentTypeError(f"expected a positive {kind.__name__}, got {text!r}")
        return value

    return parse


def seed(text):
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected an integer in [0, 2^31), got {text!r}") from None
    if not 0 <= value < 2**31:
        raise argparse.ArgumentTypeError(f"expected an integer in [0, 2^31), got {text!r}")
    return value


def add_maneuver_options(parser):
    parser.add_argument("--speed-kmh", type=positive(float), default=70.0, help="entry speed [km/h] (70)")
    parser.add_argument("--offset-m", type=positive(float), default=6.0, help="lateral offset [m] (6)")
    parser.add_argument("--side", choices=("left", "right"), default="left", help="avoidance side (left)")
    parser.add_argument(
        "--design",
        choices=("default", "paper-strip", "paper-as-printed"),
        default="default",
        help="controller design: default (reduced model, strip [-40,-1]), paper-strip (reduced, [-40,-2]), "
        "paper-as-printed (full model, [-40,-2], feasibility; diverges)",
    )
    parser.add_argument("--no-cache", action="store_true", help="recompute instead of loading from the cache")


def output_file(text):
    path = Path(text)
    if path.is_dir():
        raise argparse.ArgumentTypeError(f"{text} is a folder, expected a file path")
    if not path.parent.exists():
        raise argparse.ArgumentTypeError(f"folder {path.parent} does not exist")
    return path


def fresh_folder(given: Path | None, stem: str) -> Path:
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


def design_from_args(args):
    """The LPV design the maneuver options ask for (from the cache when possible)."""
    from swerve.control.design import DEFAULT_DESIGN, PAPER_AS_PRINTED, PAPER_STRIP_REDUCED, design_controller
    from swerve.control.reference import ManeuverSpec

    options = {"default": DEFAULT_DESIGN, "paper-strip": PAPER_STRIP_REDUCED, "paper-as-printed": PAPER_AS_PRINTED}
    spec = ManeuverSpec(speed_kmh=args.speed_kmh, offset_m=args.offset_m, side=args.side)
    return design_controller(spec, options=options[args.design], use_cache=not args.no_cache)


