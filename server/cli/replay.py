"""`apogee replay`: run the ground station over a recorded flight"""

import argparse
from pathlib import Path

from server.cli.serving_options import add_serving_arguments, common_config, serve
from server.station import StationConfig


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "replay",
        help="run the ground station over a recorded flight",
        description="run the ground station over a recorded flight",
    )
    p.add_argument("file", metavar="FILE", help="a .tlog recording")
    p.add_argument("--speed", default="1.0", help="replay speed 0.1-20, or 'max' (default 1.0)")
    p.add_argument("--paused", action="store_true", help="start paused at the beginning")
    add_serving_arguments(p)
    p.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    from replay.clock import check_speed

    config = StationConfig(
        replay_file=Path(args.file),
        speed=check_speed(args.speed),
        start_paused=args.paused,
        **common_config(args),
    )
    return serve(config, args)
