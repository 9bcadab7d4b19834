"""What every command shares: one-line errors, argument types, output folders, the maneuver options."""

from __future__ import annotations

import argparse
import os
import re
import signal
import time
from pathlib import Path

from swerve.common.atomic import FolderWrittenWhole

EXIT_OK, EXIT_INTERNAL, EXIT_BAD_INPUT, EXIT_NUMERICAL = 0, 1, 2, 3


class UsageError(Exception):
    """Bad input: reported in one line, exit 2."""


class Parser(argparse.ArgumentParser):
    def error(self, message):  # one line, no usage dump, the same prefix as every other error
        command = self.prog.removeprefix("swerve").strip()
        raise UsageError(f"swerve: error: {message}" + (f" (swerve {command})" if command else ""))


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
    parser.add_argument(
        "--plant-mu",
        type=bounded(0.0, 2.0, low_inclusive=False),
        help="road friction of the simulated car (the design's, 1.0)",
    )
    parser.add_argument(
        "--plant-mass-scale",
        type=bounded(0.5, 2.0),
        default=1.0,
        help="simulated mass / design mass; yaw inertia kept (1.0)",
    )
    parser.add_argument(
        "--delay-ms",
        type=bounded(0.0, 500.0),
        default=0.0,
        help="transport delay between controller and actuators [ms] (0)",
    )


def plant_from_args(args, params):
    """(plant, delay_s, record): the simulated car, the delay [s] and what to write into the outputs."""
    plant = params.replace(mass=params.mass * args.plant_mass_scale)
    if args.plant_mu is not None:
        plant = plant.replace(mu=args.plant_mu)
    record = {"plant_mu": plant.mu, "plant_mass_scale": args.plant_mass_scale, "delay_ms": args.delay_ms}
    return plant, args.delay_ms / 1e3, record


def add_maneuver_options(parser):
    parser.add_argument(
        "--speed-kmh", type=bounded(10.0, 200.0), default=70.0, help="entry speed [km/h], 10 to 200 (70)"
    )
    parser.add_argument(
        "--offset-m", type=bounded(0.0, 12.0), default=6.0, help="lateral offset [m], 0 (straight) to 12 (6)"
    )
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


def bounded_int(low, high):
    """An argument type: an integer in [low, high]."""

    def parse(text):
        try:
            value = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected an integer in [{low}, {high}], got {text!r}") from None
        if not low <= value <= high:
            raise argparse.ArgumentTypeError(f"expected an integer in [{low}, {high}], got {text!r}")
        return value

    return parse


def _writable_folder(folder: Path, what: str) -> None:
    if not folder.exists():
        raise argparse.ArgumentTypeError(f"folder {folder} of {what} does not exist")
    if not folder.is_dir():
        raise argparse.ArgumentTypeError(f"{folder} of {what} is not a folder")
    if not os.access(folder, os.W_OK | os.X_OK):
        raise argparse.ArgumentTypeError(f"folder {folder} of {what} is not writable")


def output_file(text):
    """An argument type: a file path whose folder exists and is writable (checked before any computation)."""
    if not text:
        raise argparse.ArgumentTypeError("expected a file path, got an empty string")
    path = Path(text)
    if path.is_dir():
        raise argparse.ArgumentTypeError(f"{text} is a folder, expected a file path")
    _writable_folder(path.parent if str(path.parent) else Path("."), text)
    if path.exists() and not os.access(path, os.W_OK):
        raise argparse.ArgumentTypeError(f"{text} exists and is not writable")
    return path


def output_folder(text):
    """An argument type for --out: a non-empty path."""
    if not text.strip():
        raise argparse.ArgumentTypeError("expected a folder path, got an empty string")
    return Path(text)


def safe_stem(name: str) -> str:
    """`name` as one harmless path component: letters, digits, '.', '_' and '-' only, no leading dot."""
    stem = re.sub(r"[^A-Za-z0-9._-]+", "_", name).strip("._")
    return stem[:80] or "run"


def add_out_options(parser, what: str) -> None:
    parser.add_argument("--out", type=output_folder, help=f"output folder for {what} (a fresh one under ./runs/)")
    parser.add_argument("--force", action="store_true", help="replace a non-empty --out folder")


def target_folder(given: Path | None, stem: str, force: bool) -> Path:
    """Where a command's outputs go, checked before any computation (the folder is not created yet).

    Refused with a one-line UsageError: a path that is a file, a folder whose
    nearest existing ancestor is a file or not writable (missing folders are
    made), a non-empty folder without `force`. Without `given`:
    runs/<stem>-<date>-<time>, stem made safe.
    """
    if given is None:
        base = Path("runs")
        folder = base / f"{safe_stem(stem)}-{time.strftime('%Y%m%d-%H%M%S')}"
        suffix = 1
        while folder.exists():
            folder = base / f"{safe_stem(stem)}-{time.strftime('%Y%m%d-%H%M%S')}-{suffix}"
            suffix += 1
        parent = base if base.exists() else Path(".")
    else:
        folder = given
        if folder.exists() and not folder.is_dir():
            raise UsageError(f"swerve: error: --out {given} exists and is not a folder")
        if folder.is_dir() and any(folder.iterdir()) and not force:
            raise UsageError(f"swerve: error: --out {given} is not empty (add --force to replace it)")
        parent = folder.parent if str(folder.parent) else Path(".")
        while not parent.exists() and parent != parent.parent:  # missing folders are made: check where they start
            parent = parent.parent
    try:
        _writable_folder(parent, f"--out {folder}")
    except argparse.ArgumentTypeError as error:
        raise UsageError(f"swerve: error: {error}") from None
    return folder


class OutputFolder(FolderWrittenWhole):
    """A command's --out folder, written whole (`swerve.common.atomic.FolderWrittenWhole`): a failed or killed run
    leaves the old results whole, and `written` lists the final files."""


def write_json(path: Path, data) -> None:
    """`data` as strict JSON (no NaN or Infinity: `swerve.common.jsonio`)."""
    from swerve.common import jsonio

    Path(path).write_text(jsonio.dumps(data))


class StopRequest:
    """SIGINT and SIGTERM as a polite request: the episode loop asks `reason()` every traffic step.

    Before the loop has started (designs loading) nothing is written yet, so
    the signal interrupts at once (KeyboardInterrupt). Once `looping` is set,
    the first signal only sets the reason and the loop ends the episode
    cleanly; a second one interrupts at once.
    """

    def __init__(self):
        self.signal_name: str | None = None
        self.looping = False
        self._previous = {}

    def __enter__(self) -> StopRequest:
        for number in (signal.SIGINT, signal.SIGTERM):
            self._previous[number] = signal.signal(number, self._handle)
        return self

    def __exit__(self, *exc) -> None:
        for number, handler in self._previous.items():
            signal.signal(number, handler)

    def _handle(self, number, frame) -> None:
        first = self.signal_name is None
        self.signal_name = signal.Signals(number).name
        if not self.looping or not first:
            raise KeyboardInterrupt(self.signal_name)

    def reason(self) -> str | None:
        return self.signal_name and f"{self.signal_name} received"

    @property
    def exit_status(self) -> int:
        return 128 + int(getattr(signal, self.signal_name)) if self.signal_name else 0


def design_from_args(args):
    """The LPV design the maneuver options ask for (from the cache when possible)."""
    from swerve.control.design import DEFAULT_DESIGN, DESIGNS, design_controller
    from swerve.control.reference import ManeuverSpec

    options = DEFAULT_DESIGN if args.design == "default" else DESIGNS[args.design]
    spec = ManeuverSpec(speed_kmh=args.speed_kmh, offset_m=args.offset_m, side=args.side)
    return design_controller(spec, options=options, use_cache=not args.no_cache)
