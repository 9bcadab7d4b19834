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


def bounded(low, high, low_inclusive=True, unit=""):
    """An argument type: a finite float in [low, high] (or (low, high] when not `low_inclusive`)."""
    interval = f"{'[' if low_inclusive else '('}{low:g}, {high:g}]{unit}"

    def parse(text):
        try:
            value = float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected a number in {interval}, got {text!r}") from None
        inside = (low <= value if low_inclusive else low < value) and value <= high  # False for NaN
        if not inside:
            raise argparse.ArgumentTypeError(f"expected a number in {interval}, got {text!r}")
        return value

    return parse


def add_plant_options(parser):
    """--plant-mu, --plant-mass-scale, --delay-ms: the car differs from the one the gain was designed for."""
    parser.add_argument("--plant-mu", type=bounded(0.0, 2.0, low_inclusive=False), help="road friction of the simulated car (the design's, 1.0)")
    parser.add_argument("--plant-mass-scale", type=bounded(0.5, 2.0), default=1.0, help="simulated mass / design mass; yaw inertia kept (1.0)")
    parser.add_argument("--delay-ms", type=bounded(0.0, 500.0), default=0.0, help="transport delay between controller and actuators [ms] (0)")


def plant_from_args(args, params):
    """(plant, delay_s, record): the simulated car, the delay [s] and what to write into the outputs."""
    plant = params.replace(mass=params.mass * args.plant_mass_scale)
    if args.plant_mu is not None:
        plant = plant.replace(mu=args.plant_mu)
    record = {"plant_mu": plant.mu, "plant_mass_scale": args.plant_mass_scale, "delay_ms": args.delay_ms}
    return plant, args.delay_ms / 1e3, record


def add_maneuver_options(parser):
    parser.add_argument("--speed-kmh", type=positive(float), default=70.0, help="entry speed [km/h] (70)")
    parser.add_argument("--offset-m", type=positive(float), default=6.0, help="lateral offset [m] (6)")
    parser.add_argument("--side", choices=("left", "right"), default="left", help="avoidance side (left)")
    parser.add_argument(
        "--design",
        choices=("default", "robust", "nominal", "independent", "paper-strip", "paper-as-printed"),
        default="default",
        help="controller design: default = robust (net torque, mu 0.6-1, mass and Izz +-20 %%, strip [-40,-1]), "
        "nominal (net torque, design car only), independent (front and rear torques, design car only), "
        "paper-strip (independent, [-40,-2]), paper-as-printed (full model, [-40,-2], feasibility; diverges)",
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
    from swerve.control.design import DEFAULT_DESIGN, DESIGNS, design_controller
    from swerve.control.reference import ManeuverSpec

    options = DEFAULT_DESIGN if args.design == "default" else DESIGNS[args.design]
    spec = ManeuverSpec(speed_kmh=args.speed_kmh, offset_m=args.offset_m, side=args.side)
    return design_controller(spec, options=options, use_cache=not args.no_cache)


