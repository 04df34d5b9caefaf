"""``apogee`` entry point: builds the parser from the command modules and turns errors into one line.

Exit codes: 0 success; 1 a run-time error (bad file, bad value), printed as one
``apogee: error: ...`` line on stderr; 2 a usage error (argparse's own).
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence

from server.cli import calibrate, demo, estimate, import_, replay, serve, simulate, view
from server.cli.errors import CliError

COMMANDS = (demo, serve, replay, view, estimate, simulate, import_, calibrate)


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="apogee",
        description="Apogee, a web ground station for rockets: MAVLink in; attitude, trajectory and "
        "flight phase out, live in 3D.",
    )
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", required=True)
    for module in COMMANDS:
        module.add_parser(sub)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return int(args.run(args) or 0)
    except KeyboardInterrupt:
        return 130
    except (CliError, ValueError, OSError) as exc:
        print(f"apogee: error: {exc}", file=sys.stderr)
        return 1


if __name__ == "__main__":
    sys.exit(main())
