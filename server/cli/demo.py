"""`apogee demo`: start the ground station replaying the bundled demo flight and print its URL"""

import argparse

from server.cli._serving import add_serving_arguments
from server.cli.errors import not_built


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "demo",
        help="start the ground station replaying the bundled demo flight and print its URL",
        description="start the ground station replaying the bundled demo flight and print its URL",
    )
    add_serving_arguments(p)
    p.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    raise not_built("demo", 5)
