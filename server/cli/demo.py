"""`apogee demo`: start the ground station replaying the bundled demo flight and print its URL"""

import argparse

from server.cli.errors import CliError
from server.cli.serving_options import add_serving_arguments, common_config, serve
from server.station import StationConfig


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "demo",
        help="start the ground station replaying the bundled demo flight and print its URL",
        description="start the ground station replaying the bundled demo flight and print its URL",
    )
    p.add_argument("--speed", default="1.0", help="replay speed 0.1-20, or 'max' (default 1.0)")
    add_serving_arguments(p)
    p.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    from replay.clock import check_speed

    try:
        from replay.sim.demo import DEMO_PRESET, demo_flight_path
    except ImportError as exc:
        raise CliError(f"the bundled demo flight is not available in this build ({exc})") from None
    from replay.sim.rocket_config import load_preset

    config = StationConfig(
        replay_file=demo_flight_path(),
        speed=check_speed(args.speed),
        **common_config(args, rocket=load_preset(DEMO_PRESET)),  # its motor drives the seed model
    )
    return serve(config, args)
