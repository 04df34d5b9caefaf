"""`apogee calibrate`: solve gyro bias and six-position accelerometer calibration from a recording"""

import argparse

from server.cli.errors import not_built


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "calibrate",
        help="solve gyro bias and six-position accelerometer calibration from a recording",
        description="solve gyro bias and six-position accelerometer calibration from a recording",
    )
    p.add_argument("file", metavar="FILE", help="a .tlog with the device held still in six poses")
    p.add_argument("--out", required=True, metavar="cal.json")
    p.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    raise not_built("calibrate", 8)
