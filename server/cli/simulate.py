"""`apogee simulate`: simulate a flight: a MAVLink tlog and its truth CSV (+ events JSON beside it)."""

from __future__ import annotations

import argparse
import math
from pathlib import Path

from server.cli.errors import CliError


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "simulate",
        help="simulate a flight: a MAVLink tlog and its truth CSV",
        description="simulate a flight: a MAVLink tlog and its truth CSV. The truth has the est.csv "
        "columns at the IMU times; TRUTH.events.json beside it holds liftoff, burnouts, apogee, "
        "drogue, main and landing.",
    )
    p.add_argument("--out", required=True, metavar="FLIGHT.tlog", help="MAVLink 2 tlog to write")
    p.add_argument("--truth", required=True, metavar="TRUTH.csv", help="truth CSV to write")
    p.add_argument(
        "--preset", default="high-power", metavar="NAME", help="bundled rocket (default high-power)"
    )
    p.add_argument("--config", metavar="rocket.toml", help="a rocket config file instead of a preset")
    p.add_argument("--seed", type=int, default=0, help="random seed (same seed, same flight)")
    p.add_argument("--imu-rate", type=float, default=None, metavar="HZ", help="IMU rate (default 400)")
    p.add_argument(
        "--axis", default=None, help="rocket axis in the IMU frame: +x -x +y -y +z -z (default +x)"
    )
    p.add_argument("--pad-time", type=float, default=None, metavar="S", help="time on the pad (default 60)")
    p.add_argument("--quiet", action="store_true", help="no progress on stderr")
    p.set_defaults(run=run)


def events_path_for(truth_path: Path) -> Path:
    """``t.csv`` → ``t.events.json`` (beside the truth, like est.csv → est.events.json)."""
    return truth_path.with_name(truth_path.stem + ".events.json")


def _fmt(value: float | None, spec: str, unit: str) -> str:
    return "-" if value is None or not math.isfinite(value) else f"{value:{spec}} {unit}"


def run(args: argparse.Namespace) -> int:
    from replay.mavio.encode import write_sensor_log
    from replay.sim.rocket_config import check_axis, load_preset, load_rocket_config
    from replay.sim.simulate import simulate, write_events_json, write_truth_csv

    if args.axis is not None:
        check_axis(args.axis)
    if args.imu_rate is not None and not (5.0 <= args.imu_rate <= 5000.0):
        raise CliError(f"--imu-rate {args.imu_rate:g} must be in [5, 5000] Hz")
    config = load_rocket_config(args.config) if args.config else load_preset(args.preset)
    out, truth_path = Path(args.out), Path(args.truth)
    for path in (out, truth_path):
        if not path.parent.is_dir():
            raise CliError(f"{path}: directory {path.parent} does not exist")

    sim = simulate(
        config,
        seed=args.seed,
        imu_rate_hz=args.imu_rate,
        axis=args.axis,
        pad_time_s=args.pad_time,
        progress=not args.quiet,  # a tqdm bar on stderr
    )
    packets = write_sensor_log(sim.log, out)
    write_truth_csv(sim.truth, truth_path)
    events_path = events_path_for(truth_path)
    write_events_json(sim.truth.events, events_path)

    ev, head = sim.truth.events, sim.truth.headline()
    rate = 1.0 / (sim.log.imu_time_s[1] - sim.log.imu_time_s[0])
    landing = (
        math.hypot(ev["landing_north_m"], ev["landing_east_m"]) if ev["landing_north_m"] is not None else None
    )
    print(
        f"{config.name} seed {args.seed}: {sim.log.imu_time_s[-1]:.1f} s, {len(sim.log.imu_time_s)} IMU "
        f"samples at {rate:g} Hz; apogee {_fmt(ev['apogee_m'], '.0f', 'm')} at "
        f"{_fmt(ev['apogee_s'], '.1f', 's')}, peak {head['peak_axial_g']:.1f} g, "
        f"max roll {head['max_roll_rate_dps']:.0f} deg/s, landed {_fmt(landing, '.0f', 'm')} from the pad "
        f"-> {out} ({packets} packets), {truth_path}, {events_path}"
    )
    return 0
