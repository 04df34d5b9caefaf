"""`apogee calibrate`: solve gyro bias and six-position accelerometer calibration from a recording."""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path

from server.cli.errors import CliError


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "calibrate",
        help="solve gyro bias and six-position accelerometer calibration from a recording",
        description="solve gyro bias and six-position accelerometer calibration from a recording. "
        "Finds the still intervals, names each pose by the axis pointing up, and solves the seed's "
        "six-position formulas (exactly six clean axis poses) or least squares (any other set of at "
        "least 9 orientations). Prints a table of the poses; writes cal.json only from a good session.",
    )
    p.add_argument("file", metavar="FILE", help="a .tlog with the device held still in six (or more) poses")
    p.add_argument("--out", required=True, metavar="cal.json", help="calibration to write")
    p.add_argument(
        "--gravity", type=float, default=None, metavar="M/S2", help="local gravity (default 9.80665 m/s²)"
    )
    p.add_argument(
        "--min-still", type=float, default=2.0, metavar="S", help="shortest still interval that is a pose (s)"
    )
    p.add_argument("--quiet", action="store_true", help="no progress on stderr")
    p.set_defaults(run=run)


def _num(value: float, spec: str) -> str:
    return "-" if not math.isfinite(value) else format(value, spec)


def format_table(result) -> str:  # type: ignore[no-untyped-def]
    """The pose table of a :class:`estimator.calibration.session.SessionResult`."""
    rows = [
        (
            "pose",
            "time (s)",
            "samples",
            "accel std (mg)",
            "gyro std (°/s)",
            "off axis (°)",
            "residual (mg)",
            "verdict",
        )
    ]
    for p in result.poses:
        rows.append(
            (
                p.pose,
                f"{p.start_s:.1f}–{p.stop_s:.1f}",
                str(p.samples),
                _num(p.accel_std_mg, ".1f"),
                _num(p.gyro_std_dps, ".3f"),
                _num(p.off_axis_deg, ".1f"),
                _num(p.residual_mg, "+.2f"),
                p.verdict,
            )
        )
    widths = [max(len(r[i]) for r in rows) for i in range(len(rows[0]))]
    return "\n".join("  ".join(c.ljust(w) for c, w in zip(r, widths, strict=True)).rstrip() for r in rows)


def _vector(values, spec: str = "+.5f") -> str:  # type: ignore[no-untyped-def]
    return "[" + ", ".join(format(float(v), spec) for v in values) + "]"


def run(args: argparse.Namespace) -> int:
    import numpy as np

    from estimator.calibration.session import solve_session
    from estimator.math.constants import STANDARD_GRAVITY_MPS2
    from replay.mavio.decode import read_sensor_log
    from replay.mavio.tlog import why_not_a_file

    source = Path(args.file)
    out = Path(args.out)
    if (why := why_not_a_file(source)) is not None:
        raise CliError(f"{source}: {why}")
    if not out.parent.is_dir():
        raise CliError(f"{out}: directory {out.parent} does not exist")
    gravity = STANDARD_GRAVITY_MPS2 if args.gravity is None else args.gravity
    if not (9.7 < gravity < 9.9):
        raise CliError(f"--gravity {gravity:g}: expected local gravity in (9.7, 9.9) m/s²")
    if not (0.2 <= args.min_still <= 600):
        raise CliError(f"--min-still {args.min_still:g}: expected 0.2 to 600 s")
    log = read_sensor_log(source, progress=not args.quiet)
    if len(log.imu_time_s) == 0:
        raise CliError(f"{source}: no IMU samples (HIGHRES_IMU, SCALED_IMU or RAW_IMU) in the recording")
    result = solve_session(
        log.imu_time_s, log.accel_mps2, log.gyro_rps, gravity_mps2=gravity, min_still_s=args.min_still
    )
    print(f"{source.name}: {len(log.imu_time_s)} IMU samples, {len(result.poses)} still poses")
    if result.poses:
        print(format_table(result))
    for warning in result.warnings:
        print(f"warning: {warning}")
    if not result.ok or result.calibration is None:
        for problem in result.problems:
            print(f"problem: {problem}")
        print(f"verdict: REJECTED — {out} not written")
        first = result.problems[0] if result.problems else "no calibration"
        more = f" (+{len(result.problems) - 1} more above)" if len(result.problems) > 1 else ""
        raise CliError(f"calibration rejected: {first}{more}")
    cal = result.calibration
    accel = cal.accel
    print(f"method: {result.method}" + ("" if accel.gauge == "six-position" else f" (gauge: {accel.gauge})"))
    for i, row in enumerate(accel.g_matrix):
        print(("G = " if i == 0 else "    ") + _vector(row))
    print(f"b = {_vector(accel.bias_mps2, '+.4f')} m/s²")
    print(f"gyro bias = {_vector(np.degrees(cal.gyro_bias_rps), '+.4f')} °/s")
    residuals = np.abs(accel.residuals_mg)
    print(f"residuals: rms {accel.rms_residual_mg:.2f} mg, max {residuals.max():.2f} mg")
    result.save(out, source=source.name)
    print(f"verdict: GOOD — wrote {out}")
    sys.stdout.flush()
    return 0
