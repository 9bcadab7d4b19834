"""The `swerve` command line.

Exit status: 0 the command ran (whatever the outcome it reports), 2 bad input
(one line on stderr), 3 a numerical outcome that leaves nothing to report
(infeasible LMIs, an unreachable reference), 1 an internal failure. Each group
of commands lives in its own module and adds its sub-parsers with `add_commands`.
"""

from __future__ import annotations

import os
import signal
import sys
import traceback

from swerve.cli import compare_commands, control_commands, library_commands, report_commands, scenario_commands, sweep_commands, test_commands
from swerve.cli.common import EXIT_BAD_INPUT, EXIT_OK, EXIT_INTERNAL, EXIT_NUMERICAL, Parser, UsageError


def build_parser() -> Parser:
    from swerve import __version__
    from swerve.common.provenance import software_identity

    parser = Parser(prog="swerve", description="Emergency collision-avoidance control in simulated traffic.")
    parser.add_argument(
        "--version", action="version", version=f"swerve {__version__} (source {software_identity()['source_sha256']})"
    )
    commands = parser.add_subparsers(dest="command", required=True, parser_class=Parser)
    scenario_commands.add_commands(commands)
    control_commands.add_commands(commands)
    library_commands.add_commands(commands)
    compare_commands.add_commands(commands)
    sweep_commands.add_commands(commands)
    report_commands.add_commands(commands)
    test_commands.add_commands(commands)
    return parser


def main(argv=None) -> int:
    from threadpoolctl import threadpool_limits

    from swerve.control.synthesis import SynthesisInfeasible

    threadpool_limits(1)  # every matrix here is small: BLAS threads only contend (README, "Performance")
    try:
        args = build_parser().parse_args(argv)
        return args.handler(args)
    except UsageError as error:
        print(f"{error}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except ValueError as error:
        print(f"swerve: error: {error}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except SynthesisInfeasible as error:
        print(f"swerve: error: synthesis failed: {error}", file=sys.stderr)
        return EXIT_NUMERICAL
    except RuntimeError as error:
        print(f"swerve: error: numerical failure: {error}", file=sys.stderr)
        return EXIT_NUMERICAL
    except BrokenPipeError:  # the reader of our output left (swerve library | head): nothing of ours failed
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())  # so that the exit's flush stays quiet
        return EXIT_OK
    except KeyboardInterrupt as error:
        name = str(error) if str(error) in ("SIGINT", "SIGTERM") else "SIGINT"
        print(f"swerve: interrupted by {name}; nothing was written", file=sys.stderr)
        return 128 + int(getattr(signal, name))
    except Exception as error:  # noqa: BLE001 - the last line of defence: one line, exit 1
        if os.environ.get("SWERVE_DEBUG"):
            traceback.print_exc()
        print(
            f"swerve: error: internal: {type(error).__name__}: {error} (SWERVE_DEBUG=1 shows the traceback)",
            file=sys.stderr,
        )
        return EXIT_INTERNAL

