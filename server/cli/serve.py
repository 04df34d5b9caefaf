"""`apogee serve`: run the ground station on live MAVLink sources"""

import argparse

from server.cli._serving import add_serving_arguments
from server.cli.errors import not_built


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "serve",
        help="run the ground station on live MAVLink sources",
        description="run the ground station on live MAVLink sources",
    )
    p.add_argument(
        "--source",
        action="append",
        metavar="CONN",
        required=True,
        help="udpin:0.0.0.0:14550, udpout:H:P, tcp:H:P, tcpin:H:P, /dev/ttyUSB0,57600 or a .tlog",
    )
    p.add_argument("--record", metavar="DIR", help="write one .tlog per session into DIR")
    add_serving_arguments(p)
    p.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    raise not_built("serve", 5)
