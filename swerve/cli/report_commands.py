"""The campaign report: report (a static HTML page with PNG figures from a sweep's results.sqlite)."""

from __future__ import annotations

import argparse
from pathlib import Path

from swerve.cli.common import EXIT_OK, UsageError

#: The commands of this module and their one-line help, listed by `swerve --help` without building them.
COMMANDS = {
    "report": "a campaign's static HTML report (DIR/report/index.html)",
}


def axis_pair(text):
    """An argument type: two axis keys separated by a comma (checked against the campaign later)."""
    keys = tuple(key.strip() for key in text.split(",") if key.strip())
    if len(keys) != 2 or keys[0] == keys[1]:
        raise argparse.ArgumentTypeError(f"expected two different axis keys separated by a comma, got {text!r}")
    return keys


def add_commands(commands) -> None:
    """Add `swerve report` to the sub-parsers `commands`."""
    report = commands.add_parser("report", help=COMMANDS["report"])
    report.add_argument("folder", type=Path, metavar="DIR", help="the campaign folder holding results.sqlite")
    report.add_argument(
        "--axes", type=axis_pair, metavar="KEY,KEY", help="the heat map's two axes, x then y (the campaign's first two)"
    )
    report.set_defaults(handler=run_report)


def run_report(args):
    """Write the report and print the path of its page."""
    from swerve.scenarios.suite.report import ReportError, write_report

    try:
        page = write_report(args.folder, axes=args.axes)
    except ReportError as error:
        raise UsageError(f"swerve: error: {error} (swerve report)") from None
    print(page)
    return EXIT_OK
