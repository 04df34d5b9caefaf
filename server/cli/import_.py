"""`apogee import`: convert another flight computer's log into a MAVLink tlog"""

import argparse

from server.cli.errors import not_built


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "import",
        help="convert another flight computer's log into a MAVLink tlog",
        description="convert another flight computer's log into a MAVLink tlog",
    )
    p.add_argument("format", metavar="FORMAT", help="altos, cats, tars")
    p.add_argument("inputs", nargs="+", metavar="INPUT")
    p.add_argument("--out", required=True, metavar="FLIGHT.tlog")
    p.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    raise not_built("import", 7)
