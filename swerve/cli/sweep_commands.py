"""The campaign sweep command: sweep (every episode of a campaign on Dask workers, results in SQLite)."""

from __future__ import annotations

import argparse
import sys

from swerve.cli.common import EXIT_OK, UsageError, add_output_file, bounded_int, output_folder

#: The commands of this module and their one-line help, listed by `swerve --help` without building them.
COMMANDS = {
    "sweep": "run a campaign on Dask workers; results in OUT/results.sqlite (resumable)",
}


def scheduler_address(text):
    """An argument type: a Dask scheduler address, tcp://host:port (or another scheme://host:port)."""
    scheme, sep, rest = text.partition("://")
    host, colon, port = rest.rpartition(":")
    if not (sep and scheme and host and colon and port.isdigit() and 0 < int(port) < 65536):
        raise argparse.ArgumentTypeError(f"expected an address tcp://host:port, got {text!r}")
    return text


def add_commands(commands) -> None:
    from swerve.scenarios.suite.sweep import DEFAULT_WORKERS, VIDEO_CHOICES

    sweep = commands.add_parser("sweep", help=COMMANDS["sweep"])
    sweep.add_argument("campaign", help="shipped campaign name or TOML path")
    sweep.add_argument(
        "--out",
        type=output_folder,
        required=True,
        help="the sweep's folder: results.sqlite and episodes/; rerun the command on it to resume",
    )
    sweep.add_argument(
        "--workers",
        type=bounded_int(1, 256),
        default=DEFAULT_WORKERS,
        help=f"worker processes of the local cluster ({DEFAULT_WORKERS})",
    )
    sweep.add_argument(
        "--scheduler",
        type=scheduler_address,
        help="a running Dask scheduler, tcp://host:port, instead of a local cluster",
    )
    sweep.add_argument(
        "--videos",
        choices=VIDEO_CHOICES,
        default="failures",
        help="episode folders with video: for the failed episodes, all, none (failures)",
    )
    add_output_file(sweep, "--csv", help="also export the results as CSV here, one row per episode")
    sweep.add_argument("--force", action="store_true", help="replace an existing --csv file")
    sweep.set_defaults(handler=run_sweep)


def run_sweep(args):
    from swerve.scenarios.suite import results
    from swerve.scenarios.suite.campaign import load_campaign
    from swerve.scenarios.suite.sweep import sweep

    if args.out.exists() and not args.out.is_dir():
        raise UsageError(f"swerve: error: --out {args.out} exists and is not a folder")
    if args.out.is_dir() and any(args.out.iterdir()) and not results.db_path(args.out).is_file():
        raise UsageError(
            f"swerve: error: --out {args.out} is not empty and holds no {results.DB_NAME}: not a sweep folder"
        )
    campaign = load_campaign(args.campaign)  # CampaignError is a ValueError: one line, exit 2
    report = sweep(campaign, args.out, workers=args.workers, scheduler=args.scheduler, videos=args.videos)
    if args.csv is not None:
        db = results.open_db(results.db_path(args.out))
        try:
            count = results.export_csv(db, args.csv)
        finally:
            db.close()
        print(f"wrote {args.csv} ({count} episodes)", file=sys.stderr)
    print(report.line())
    return EXIT_OK
