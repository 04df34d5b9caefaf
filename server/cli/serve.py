"""`apogee serve`: run the ground station on live MAVLink sources"""

import argparse
from pathlib import Path

from server.cli.serving_options import add_serving_arguments, common_config, serve
from server.station import StationConfig


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "serve",
        help="run the ground station on live MAVLink sources",
        description="run the ground station on live MAVLink sources",
    )
    p.add_argument(
        "--source",
        action="append",
        default=[],
        metavar="CONN",
        help="udpin:0.0.0.0:14550, udpout:H:P, tcp:H:P, tcpin:H:P, /dev/ttyUSB0,57600 (COM3,57600) or "
        "a .tlog; repeatable; none: connect one from the page (its serial port list, or a connection string)",
    )
    p.add_argument(
        "--record",
        metavar="DIR",
        help="write one .tlog per session into DIR (default: the flight library folder)",
    )
    p.add_argument("--no-record", action="store_true", help="do not record this session")
    p.add_argument("--out", metavar="udp:HOST:PORT", help="relay every packet unchanged to another station")
    add_serving_arguments(p)
    p.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    common = common_config(args)
    if args.record is not None:
        common["flights_dir"] = Path(args.record)
    config = StationConfig(sources=tuple(args.source), record=not args.no_record, forward=args.out, **common)
    return serve(config, args)
