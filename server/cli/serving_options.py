"""Arguments and start-up shared by the commands that serve a page (demo, serve, replay)."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

import numpy as np

from estimator.rocket_axis import axis_name, parse_axis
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
        help="address the viser 3D scene binds (default 127.0.0.1 whatever --host is: viser has no token)",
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


def serve(config: StationConfig, args: argparse.Namespace) -> int:
    """Start the ground station as ``args`` say, print its URL, serve until Ctrl-C/SIGTERM."""
    from server.station_server import StationServer

    if not 0 <= args.port <= 65535:
        raise ValueError(f"--port {args.port} is out of range 0-65535")
    station = StationServer(
        config,
        host=args.host,
        port=args.port,
        viser=not args.no_viser,
        viser_host=args.viser_host,
        allowed_hosts=tuple(args.allow_host),
        source_hosts=tuple(args.allow_source_host),
    )
    return station.run()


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
