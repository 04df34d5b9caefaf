"""`apogee view`: follow a flight another station publishes to an MQTT broker (read-only page and 3D view)"""

import argparse
import re

from server.cli.serving_options import add_mqtt_arguments, mqtt_broker


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "view",
        help="follow a flight another station publishes to an MQTT broker: the same page, read-only",
        description="serve the dashboard and the 3D view of a flight another station publishes to an "
        "MQTT broker ('apogee serve|replay|demo --mqtt'): no radio, no estimator, no controls",
    )
    add_mqtt_arguments(p, required=True)
    p.add_argument("--station", metavar="NAME", help="the station to follow (default: the first heard)")
    p.add_argument("--vehicle", metavar="SYSID-COMPID", help="the vehicle to follow (default: the primary)")
    p.add_argument("--host", default="127.0.0.1", help="address to bind (default 127.0.0.1)")
    p.add_argument("--port", type=int, default=8000, help="HTTP port (default 8000; 0 = any free)")
    p.add_argument("--no-viser", action="store_true", help="do not start the viser 3D scene")
    p.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    from server.view import Follower, ViewServer

    if not 0 <= args.port <= 65535:
        raise ValueError(f"--port {args.port} is out of range 0-65535")
    if args.vehicle is not None and not re.fullmatch(r"\d{1,3}-\d{1,3}", args.vehicle):
        raise ValueError(f"--vehicle {args.vehicle!r}: expected SYSID-COMPID, e.g. 2-1")
    follower = Follower(mqtt_broker(args), station=args.station, vehicle=args.vehicle)
    return ViewServer(follower, host=args.host, port=args.port, viser=not args.no_viser).run()
