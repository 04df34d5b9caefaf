"""``apogee`` entry point: builds the parser from the command modules and turns errors into one line.

Exit codes: 0 success; 1 a run-time error (bad file, bad value), printed as one
``apogee: error: ...`` line on stderr; 2 a usage error (argparse's own).

Only the module of the command being run is imported (``apogee estimate`` never loads the
station, fastapi or viser; ``apogee --help`` loads no command at all): :data:`COMMANDS` names
each command's module and its one-line help, which ``tests/integration/test_cli.py`` checks
against the help the module itself gives.
"""

from __future__ import annotations

import argparse
import importlib
import sys
from collections.abc import Sequence
from typing import NamedTuple

from server.cli.errors import CliError


class Command(NamedTuple):
    name: str
    """What the user types: ``apogee NAME``."""
    module: str
    """The module with ``add_parser(sub)``, imported only when the command runs."""
    help: str
    """The line ``apogee --help`` shows."""


COMMANDS = (
    Command(
        "demo",
        "server.cli.demo",
        "start the ground station replaying the bundled demo flight and print its URL",
    ),
    Command("serve", "server.cli.serve", "run the ground station on live MAVLink sources"),
    Command("replay", "server.cli.replay", "run the ground station over a recorded flight"),
    Command(
        "view",
        "server.cli.view",
        "follow a flight another station publishes to an MQTT broker: the same page, read-only",
    ),
    Command(
        "estimate",
        "server.cli.estimate",
        "estimate attitude, trajectory and flight phases of a recording, headless",
    ),
    Command("simulate", "server.cli.simulate", "simulate a flight: a MAVLink tlog and its truth CSV"),
    Command("import", "server.cli.import_", "convert another flight computer's log into a MAVLink tlog"),
    Command(
        "calibrate",
        "server.cli.calibrate",
        "solve gyro bias and six-position accelerometer calibration from a recording",
    ),
)


def build_parser(command: str | None = None) -> argparse.ArgumentParser:
    """The ``apogee`` parser; the full sub-parser of ``command`` (all of them when None).

    The other commands get a placeholder with their help line only, so that ``apogee --help``
    lists them and a typo is the same usage error as before.
    """
    parser = argparse.ArgumentParser(
        prog="apogee",
        description="Apogee, a web ground station for rockets: MAVLink in; attitude, trajectory and "
        "flight phase out, live in 3D.",
    )
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", required=True)
    for cmd in COMMANDS:
        if command is None or cmd.name == command:
            importlib.import_module(cmd.module).add_parser(sub)
        else:
            sub.add_parser(cmd.name, help=cmd.help)
    return parser


def _command_in(argv: Sequence[str]) -> str:
    """The command named on the line: the first word that is not an option ("" if none).

    ``apogee`` itself takes no option with a value, so the first non-option word is the command.
    """
    return next((word for word in argv if not word.startswith("-")), "")


def main(argv: Sequence[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    parser = build_parser(_command_in(argv))
    args = parser.parse_args(argv)
    try:
        return int(args.run(args) or 0)
    except KeyboardInterrupt:
        return 130
    except (CliError, ValueError, OSError) as exc:
        print(f"apogee: error: {exc}", file=sys.stderr)
        return 1
    except MemoryError as exc:  # (a file too big for memory says so itself: tlog.FileTooBig, a ValueError)
        print(f"apogee: error: out of memory{f' ({exc})' if str(exc) else ''}", file=sys.stderr)
        return 1


if __name__ == "__main__":
    sys.exit(main())
