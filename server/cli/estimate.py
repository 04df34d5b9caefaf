"""`apogee estimate`: estimate attitude, trajectory and flight phases of a recording, headless"""

import argparse

from server.cli.errors import not_built


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "estimate",
        help="estimate attitude, trajectory and flight phases of a recording, headless",
        description="estimate attitude, trajectory and flight phases of a recording, headless",
    )
    p.add_argument("file", metavar="FILE", help="a .tlog recording")
    p.add_argument("--out", required=True, metavar="est.csv", help="estimates CSV (events JSON beside it)")
    p.add_argument(
        "--axis", help="rocket axis in the IMU frame: +x -x +y -y +z -z (default: detect on the pad)"
    )
    p.add_argument("--config", metavar="rocket.toml", help="rocket configuration")
    p.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    raise not_built("estimate", 4)
