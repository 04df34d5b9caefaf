"""`apogee import`: convert another flight computer's log into a MAVLink tlog"""

import argparse
import sys
from pathlib import Path

from server.cli.errors import CliError

FORMAT_HELP = "altos (one AltosUI CSV), cats (the CATS directory or its files), tars (the TARS directory)"


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "import",
        help="convert another flight computer's log into a MAVLink tlog",
        description="convert another flight computer's log into a MAVLink tlog; the flight computer's own "
        "estimate travels beside the sensors as a reference stream (NAMED_VALUE_FLOAT ob_alt, ob_vz, "
        "ob_tilt, ob_accel, ob_state from component 191)",
    )
    p.add_argument("format", metavar="FORMAT", help=FORMAT_HELP)
    p.add_argument("inputs", nargs="+", metavar="INPUT")
    p.add_argument("--out", required=True, metavar="FLIGHT.tlog")
    p.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    import numpy as np

    from replay.importers import FORMATS, import_flight, reference_events, write_imported_tlog

    if args.format.lower() not in FORMATS:
        raise CliError(f"unknown format {args.format!r}; valid formats: {', '.join(FORMATS)}")
    for item in args.inputs:
        if not Path(item).exists():
            raise CliError(f"{args.format}: input {item} does not exist")
    out = Path(args.out)
    if out.exists() and out.is_dir():
        raise CliError(f"--out {out} is a directory; give the tlog file to write")
    flight = import_flight(args.format, args.inputs)
    for line in flight.report.lines():
        print(line)
    packets = write_imported_tlog(flight, out)
    log = flight.log
    events = reference_events(flight.reference)
    duration = float(log.imu_time_s[-1] - log.imu_time_s[0]) if len(log.imu_time_s) else 0.0
    print(
        f"summary: {len(log.imu_time_s)} IMU, {len(log.baro_time_s)} baro, {len(log.gps_time_s)} GPS samples "
        f"over {duration:.1f} s; {len(flight.reference)} onboard reference rows; "
        f"{len(flight.report.warnings)} warnings"
    )
    if events["apogee_m"] is not None:
        print(f"summary: onboard apogee {events['apogee_m']:.1f} m at t = {events['apogee_s']:.2f} s")
    phases = [
        f"{key.removesuffix('_s')} {value:.2f} s"
        for key, value in events.items()
        if key.endswith("_s") and key != "apogee_s" and isinstance(value, float)
    ]
    burnouts = events.get("burnout_s") or []
    if burnouts:
        phases.append("burnout " + ", ".join(f"{b:.2f}" for b in burnouts) + " s")
    if phases:
        print("summary: onboard events: " + ", ".join(phases))
    if len(log.gps_time_s):
        good = log.gps_fix_type >= 2
        if good.any():
            i = int(np.nonzero(good)[0][-1])
            print(
                f"summary: last GPS fix {log.gps_lat_deg[i]:.6f}, {log.gps_lon_deg[i]:.6f} "
                f"at t = {log.gps_time_s[i]:.1f} s"
            )
    print(f"wrote {out} ({packets} packets)")
    sys.stdout.flush()
    return 0
