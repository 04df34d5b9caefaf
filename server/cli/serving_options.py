"""Arguments and start-up shared by the commands that serve a page (demo, serve, replay)."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

import numpy as np

from estimator.rocket_axis import axis_name, parse_axis
from server.mqtt import DEFAULT_PREFIX, DEFAULT_RATE_HZ, Broker, parse_broker, publish_station
from server.settings import check_tile_url
from server.station import StationConfig


def add_serving_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--host", default="127.0.0.1", help="address to bind (default 127.0.0.1)")
    parser.add_argument("--port", type=int, default=8000, help="HTTP port (default 8000; 0 = any free)")
    parser.add_argument("--calibration", metavar="cal.json", help="IMU calibration from 'apogee calibrate'")
    parser.add_argument(
        "--axis",
        help="rocket axis in the IMU frame: +x -x +y -y +z -z (default: the estimator detects it on the pad)",
    )
    parser.add_argument(
        "--config",
        metavar="rocket.toml",
        help="rocket configuration (sensor noise, axis, the motor: gives the seed model's acceleration)",
    )
    parser.add_argument(
        "--flights",
        metavar="DIR",
        help="flight library folder (default $XDG_DATA_HOME/apogee/flights)",
    )
    parser.add_argument("--no-viser", action="store_true", help="do not start the viser 3D scene")
    parser.add_argument(
        "--viser-host",
        default="127.0.0.1",
        metavar="ADDR",
        help="address the 3D view's port binds (default 127.0.0.1 whatever --host is; off loopback its "
        "websocket needs the token)",
    )
    parser.add_argument(
        "--allow-host",
        action="append",
        default=[],
        metavar="NAME",
        help="a name the page may be reached by besides loopback, IP addresses and --host "
        "(requests naming another host are refused: DNS rebinding); repeatable",
    )
    parser.add_argument(
        "--allow-source-host",
        action="append",
        default=[],
        metavar="HOST",
        help="a host that sources added from the page (tcp:, udpout:) may connect to, besides "
        "the hosts of --source; repeatable",
    )
    parser.add_argument(
        "--allow-serial",
        action="append",
        default=[],
        metavar="PATH",
        help="a device the page may connect to besides the serial ports found (a pseudo-terminal "
        "of socat or a radio simulator); repeatable",
    )
    parser.add_argument(
        "--map-tiles",
        metavar="URL",
        help="map tiles under the recovery map, e.g. https://tile.openstreetmap.org/{z}/{x}/{y}.png "
        "(default: none — the map is drawn without tiles, nothing is fetched)",
    )
    add_mqtt_arguments(parser)
    parser.add_argument(
        "--mqtt-rate",
        type=float,
        default=DEFAULT_RATE_HZ,
        metavar="HZ",
        help=f"state frames per second published to the broker (default {DEFAULT_RATE_HZ:g})",
    )
    parser.add_argument(
        "--mqtt-station",
        metavar="NAME",
        help="this station's topic level (default: the host name)",
    )


def add_mqtt_arguments(parser: argparse.ArgumentParser, *, required: bool = False) -> None:
    """The broker options (``apogee serve|replay|demo`` publish to it, ``apogee view`` follows it)."""
    parser.add_argument(
        "--mqtt",
        metavar="mqtt://HOST:PORT[/PREFIX]",
        required=required,
        help="MQTT broker (mqtt:// or mqtts://, optionally USER:PASS@; topics under PREFIX, default "
        f"{DEFAULT_PREFIX!r})" + ("" if required else "; without it nothing is published"),
    )
    parser.add_argument("--mqtt-username", metavar="USER", help="broker user name")
    parser.add_argument("--mqtt-password-file", metavar="FILE", help="a file holding the broker password")
    parser.add_argument("--mqtt-ca", metavar="FILE", help="CA certificate(s) for an mqtts:// broker")


def mqtt_broker(args: argparse.Namespace) -> Broker | None:
    """The broker the options name, None without ``--mqtt``; ValueError naming a bad option."""
    if args.mqtt is None:
        if args.mqtt_username or args.mqtt_password_file or args.mqtt_ca:
            raise ValueError("--mqtt-username, --mqtt-password-file and --mqtt-ca need --mqtt URL")
        return None
    return parse_broker(
        args.mqtt, username=args.mqtt_username, password_file=args.mqtt_password_file, ca_file=args.mqtt_ca
    )


def serve(config: StationConfig, args: argparse.Namespace) -> int:
    """Start the ground station as ``args`` say, print its URL, serve until Ctrl-C/SIGTERM."""
    from server.station_server import StationServer

    if not 0 <= args.port <= 65535:
        raise ValueError(f"--port {args.port} is out of range 0-65535")
    broker = mqtt_broker(args)
    if broker is not None and not 0 < args.mqtt_rate <= 1000:
        raise ValueError(f"--mqtt-rate {args.mqtt_rate} must be in (0, 1000] frames/s")
    station = StationServer(
        config,
        host=args.host,
        port=args.port,
        viser=not args.no_viser,
        viser_host=args.viser_host,
        allowed_hosts=tuple(args.allow_host),
        source_hosts=tuple(args.allow_source_host),
        serial_devices=tuple(args.allow_serial),
        map_tiles=None if args.map_tiles is None else check_tile_url(args.map_tiles),
    )
    if broker is None:
        return station.run()
    publisher = publish_station(station.station, broker, name=args.mqtt_station, rate_hz=args.mqtt_rate)
    try:
        return station.run()
    finally:
        publisher.stop()


def common_config(args: argparse.Namespace, *, rocket: Any = None) -> dict:
    """StationConfig fields from the shared options; ``rocket`` (a RocketConfig) is used when no
    ``--config`` is given (the demo passes its own rocket). Without either, the estimator has no
    motor and the frames' ``seed_accel_mps2`` stays null."""
    axis = None if args.axis is None else tuple(float(c) for c in parse_axis(args.axis, where="--axis"))
    axis_text = None if axis is None else axis_name(np.asarray(axis))
    estimator_config = None
    if getattr(args, "config", None):
        from replay.sim.rocket_config import load_rocket_config

        rocket = load_rocket_config(args.config)
    if rocket is not None:
        from replay.estimate import estimator_config_from_rocket

        estimator_config = estimator_config_from_rocket(rocket, axis=axis_text)
    elif axis is not None:
        from estimator.config import EstimatorConfig

        estimator_config = EstimatorConfig(axis=axis_text)
    return {
        "calibration": None if args.calibration is None else Path(args.calibration),
        "rocket_axis_b": axis,
        "estimator_config": estimator_config,
        "flights_dir": None if args.flights is None else Path(args.flights),
    }
