"""`apogee estimate`: estimate attitude, trajectory and flight phases of a recording, headless"""

from __future__ import annotations

import argparse
from pathlib import Path

from server.cli.errors import CliError

LONG_FILE_BYTES = 5_000_000
"""Files larger than this get a progress bar on stderr."""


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
    p.add_argument(
        "--calibration",
        metavar="cal.json",
        help="IMU calibration from 'apogee calibrate': corrects the IMU samples first",
    )
    p.add_argument(
        "--filter",
        choices=("eskf", "seed", "gyro"),
        default="eskf",
        help="eskf (default), the seed's design as written, or gyro integration only",
    )
    p.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    from estimator.config import EstimatorConfig
    from estimator.rocket_axis import parse_axis
    from replay.estimate import (
        estimate_file,
        estimator_config_from_rocket,
        screened_line,
        summary_lines,
        write_estimate_csv,
    )
    from replay.mavio.decode import DecodeStats
    from replay.mavio.sanity import ScreenCounts
    from replay.mavio.tlog import why_not_a_file

    path = Path(args.file)
    if (why := why_not_a_file(path)) is not None:
        raise CliError(f"{path}: {why}")
    if args.axis is not None:
        parse_axis(args.axis, where="--axis")
    if args.config:
        from replay.sim.rocket_config import load_rocket_config

        config = estimator_config_from_rocket(
            load_rocket_config(args.config), axis=args.axis, filter=args.filter
        )
    else:
        config = EstimatorConfig(axis=args.axis, filter=args.filter)
    calibration = None
    if args.calibration:
        from estimator.calibration.fit import Calibration

        try:
            calibration = Calibration.from_dict(
                Calibration.read_json(Path(args.calibration)), source=args.calibration
            )
        except OSError as exc:
            raise CliError(f"{args.calibration}: {exc.strerror or exc}") from None
        except ValueError as exc:
            raise CliError(str(exc)) from None
    progress = path.stat().st_size > LONG_FILE_BYTES
    stats, screened = DecodeStats(), ScreenCounts()
    est = estimate_file(
        path, config=config, progress=progress, calibration=calibration, stats=stats, screened=screened
    )
    out_csv, out_events = write_estimate_csv(est, args.out)
    for line in summary_lines(est):
        print(line)
    print(screened_line(stats, screened))
    if calibration is not None:
        print(f"calibration   {args.calibration} (IMU corrected: a = G⁻¹ (a_m − b), ω = ω_m − b_g)")
    print(f"wrote         {out_csv} and {out_events}")
    return 0
