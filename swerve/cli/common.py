"""What every command shares: one-line errors, argument types, output folders, the maneuver options."""

from __future__ import annotations

import _thread
import argparse
import os
import re
import signal
import threading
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


def add_time_limit_options(parser) -> None:
    """--episode-timeout and --design-timeout: the wall-clock limits of each episode a child process runs
    (`swerve.scenarios.suite.sandbox`); `time_limits(args)` reads them."""
    from swerve.scenarios.suite.sandbox import DESIGN_S, RUN_BASE_S, RUN_PER_SIMULATED_S

    parser.add_argument(
        "--episode-timeout",
        type=bounded(0.0, 1e6, low_inclusive=False, unit=" s"),
        metavar="S",
        help=f"wall-clock limit of each episode, its designs aside [s]; past it the episode is killed and stored "
        f"as a timeout (default {RUN_BASE_S:g} s + {RUN_PER_SIMULATED_S:g} s per simulated second of each run)",
    )
    parser.add_argument(
        "--design-timeout",
        type=bounded(0.0, 1e6, low_inclusive=False, unit=" s"),
        metavar="S",
        help=f"wall-clock limit of each controller design in an episode [s] ({DESIGN_S:g})",
    )


def time_limits(args):
    """The `sweep.Limits` of --episode-timeout and --design-timeout."""
    from swerve.scenarios.suite.sweep import Limits

    return Limits(args.episode_timeout, args.design_timeout)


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


#: File systems that hold no files of one's own: the kernel's views (processes, devices, control groups, ...).
SPECIAL_FILESYSTEMS = frozenset(
    "proc sysfs devtmpfs devpts cgroup cgroup2 debugfs tracefs securityfs pstore bpf configfs fusectl mqueue "
    "hugetlbfs autofs binfmt_misc efivarfs rpc_pipefs nsfs".split()
)
#: Folders that hold the kernel's views whatever is mounted below them (/dev/shm, /sys/fs/cgroup are tmpfs).
SPECIAL_FOLDERS = (Path("/proc"), Path("/sys"), Path("/dev"))
MOUNTS_TABLE = Path("/proc/self/mounts")


def mount_of(path: Path, table: str | None = None) -> tuple[Path, str, frozenset]:
    """(mount point, file system type, options) of the mount that holds the absolute `path`, from the mounts
    `table` (the text of /proc/self/mounts; read when None). ("/", "", {}) where there is no table."""
    if table is None:
        try:
            table = MOUNTS_TABLE.read_text()
        except OSError:  # not Linux: no table, nothing special is known
            return Path("/"), "", frozenset()
    best = (Path("/"), "", frozenset())
    for line in table.splitlines():
        fields = line.split()
        if len(fields) < 4:
            continue
        point = Path(fields[1].replace("\\040", " "))
        if path.is_relative_to(point) and len(point.parts) >= len(best[0].parts):
            best = (point, fields[2], frozenset(fields[3].split(",")))
    return best


def swerve_folders() -> list[Path]:
    """The folders of swerve's own installed packages (a checkout's or a wheel's), found without importing them."""
    from swerve.common.digest import package_folder
    from swerve.common.provenance import SOURCE_PACKAGES

    return [package_folder(package) for package in SOURCE_PACKAGES]


def place_problem(path: Path, table: str | None = None) -> str | None:
    """Why `path` (a file or folder to write, made if missing) is no place for an output, or None.

    Refused before any computation: inside swerve's own package (an output there could break every later
    command, or overwrite swerve's source), on a special file system (/proc, /sys, /dev: a write there is a
    request to the kernel, not a file), on a read-only file system, or below a folder that is not writable
    or is a file. `table` is the mounts table (for tests; read from /proc/self/mounts when None).
    """
    target = Path(os.path.abspath(path)).resolve()
    for folder in swerve_folders():
        if target.is_relative_to(folder):
            return f"is inside swerve's own package ({folder}): outputs go elsewhere"
    for folder in SPECIAL_FOLDERS:
        if target.is_relative_to(folder):
            return f"is below {folder}, the kernel's view of the system, not a place for files"
    point, kind, options = mount_of(target, table)
    if kind in SPECIAL_FILESYSTEMS:
        return f"is on {point}, a {kind} file system, not a place for files"
    if "ro" in options:
        return f"is on {point}, a read-only file system"
    existing = target
    while not existing.exists() and existing != existing.parent:  # missing folders are made: where they start
        existing = existing.parent
    folder = existing if existing != target or target.is_dir() else existing.parent
    if not folder.is_dir():
        return f"cannot be made: {folder} is not a folder"
    if not os.access(folder, os.W_OK | os.X_OK):
        return f"cannot be written: {folder} is not writable"
    return None


def _existing_folder(folder: Path, what: str) -> None:
    if not folder.exists():
        raise argparse.ArgumentTypeError(f"folder {folder} of {what} does not exist")
    if not folder.is_dir():
        raise argparse.ArgumentTypeError(f"{folder} of {what} is not a folder")


def output_file(text):
    """An argument type: a file path whose folder exists and is a place for outputs (`place_problem`), checked
    before any computation; whether it may replace an existing file is `check_output_files`' business."""
    if not text:
        raise argparse.ArgumentTypeError("expected a file path, got an empty string")
    path = Path(text)
    if path.is_dir():
        raise argparse.ArgumentTypeError(f"{text} is a folder, expected a file path")
    _existing_folder(path.parent if str(path.parent) else Path("."), text)
    problem = place_problem(path)
    if problem is not None:
        raise argparse.ArgumentTypeError(f"{text} {problem}")
    if path.exists() and not os.access(path, os.W_OK):
        raise argparse.ArgumentTypeError(f"{text} exists and is not writable")
    return path


class OutputFile(argparse.Action):
    """The action of an output-file option (`add_output_file`): keeps the path and notes the option, so that
    `check_output_files` refuses to replace an existing file without --force, before any computation."""

    def __call__(self, parser, namespace, values, option_string=None):
        setattr(namespace, self.dest, values)
        noted = [*getattr(namespace, "output_files", []), (option_string or self.dest, values)]
        namespace.output_files = noted


def add_output_file(parser, flag: str, **options) -> None:
    """An output-file option: a path checked by `output_file` and, with the others, by `check_output_files`."""
    parser.add_argument(flag, type=output_file, action=OutputFile, **options)


def check_output_files(args) -> None:
    """Refuse (UsageError, one line) an output-file option that names an existing file, unless --force, or unless
    the command says the file is its own record of what it resumes (`args.replaceable(args, flag, path)`, set
    with the command's `set_defaults`: swerve test's JUnit file of the very results folder it resumes)."""
    if getattr(args, "force", False):
        return
    replaceable = getattr(args, "replaceable", None)
    for flag, path in getattr(args, "output_files", []):
        if path is None or not Path(path).exists():
            continue
        if replaceable is not None and replaceable(args, flag, Path(path)):
            continue
        raise UsageError(f"swerve: error: {flag} {path} exists (add --force to replace it)")


def output_folder(text):
    """An argument type for --out: a non-empty path that is a place for outputs (`place_problem`)."""
    if not text.strip():
        raise argparse.ArgumentTypeError("expected a folder path, got an empty string")
    problem = place_problem(Path(text))
    if problem is not None:
        raise argparse.ArgumentTypeError(f"{text} {problem}")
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

    Refused with a one-line UsageError: a path that is a file, no place for
    outputs (`place_problem`: inside swerve's package, a special or read-only
    file system, below a file or a folder that is not writable; missing folders
    are made), a non-empty folder without `force`. Without `given`:
    runs/<stem>-<date>-<time>, stem made safe.
    """
    if given is None:
        base = Path("runs")
        folder = base / f"{safe_stem(stem)}-{time.strftime('%Y%m%d-%H%M%S')}"
        suffix = 1
        while folder.exists():
            folder = base / f"{safe_stem(stem)}-{time.strftime('%Y%m%d-%H%M%S')}-{suffix}"
            suffix += 1
    else:
        folder = given
        if folder.exists() and not folder.is_dir():
            raise UsageError(f"swerve: error: --out {given} exists and is not a folder")
        if folder.is_dir() and any(folder.iterdir()) and not force:
            raise UsageError(f"swerve: error: --out {given} is not empty (add --force to replace it)")
    problem = place_problem(folder)
    if problem is not None:
        raise UsageError(f"swerve: error: --out {folder} {problem}")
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
    cleanly; a second one interrupts at once. When the loop has not ended
    `GRACE_S` after the first (a controller's command that never returns: the
    loop never asks), the signal is delivered again, and interrupts.
    """

    #: [s] How long the first signal waits for the loop to end the episode before it interrupts.
    GRACE_S = 5.0

    def __init__(self):
        self.signal_name: str | None = None
        self.looping = False
        self._previous = {}
        self._again: threading.Timer | None = None

    def __enter__(self) -> StopRequest:
        for number in (signal.SIGINT, signal.SIGTERM):
            self._previous[number] = signal.signal(number, self._handle)
        return self

    def __exit__(self, *exc) -> None:
        if self._again is not None:
            self._again.cancel()
        for number, handler in self._previous.items():
            signal.signal(number, handler)

    def _handle(self, number, frame) -> None:
        first = self.signal_name is None
        self.signal_name = signal.Signals(number).name
        if not self.looping or not first:
            raise KeyboardInterrupt(self.signal_name)
        # the main thread runs this handler again (as a second signal) once it executes Python code
        self._again = threading.Timer(self.GRACE_S, _thread.interrupt_main, args=(number,))
        self._again.daemon = True
        self._again.start()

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
