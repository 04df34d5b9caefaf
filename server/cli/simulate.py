"""`apogee simulate`: simulate a flight: a MAVLink tlog and its truth CSV"""

import argparse

from server.cli.errors import not_built


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "simulate",
        help="simulate a flight: a MAVLink tlog and its truth CSV",
        description="simulate a flight: a MAVLink tlog and its truth CSV",
    )
    p.add_argument("--out", required=True, metavar="FLIGHT.tlog")
    p.add_argument("--truth", required=True, metavar="TRUTH.csv")
    p.add_argument("--preset", default="high-power", metavar="NAME")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--imu-rate", type=float, default=400.0, metavar="HZ")
    p.add_argument("--axis", default="+x", help="rocket axis in the IMU frame (default +x)")
    p.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    raise not_built("simulate", 3)
