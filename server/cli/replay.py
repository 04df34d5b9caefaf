"""`apogee replay`: run the ground station over a recorded flight"""

import argparse

from server.cli._serving import add_serving_arguments
from server.cli.errors import not_built


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "replay",
        help="run the ground station over a recorded flight",
        description="run the ground station over a recorded flight",
    )
    p.add_argument("file", metavar="FILE", help="a .tlog recording")
    p.add_argument("--speed", type=float, default=1.0, help="replay speed (default 1.0)")
    add_serving_arguments(p)
    p.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    raise not_built("replay", 5)
