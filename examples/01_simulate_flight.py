"""Simulate a flight and look at it: the truth beside what the flight computer logged.

Shows: loading a preset, changing it in code (a heavier rocket on the same motor), the
headline numbers and events of the truth, the IMU as a rocketeer reads it on the pad and at
burnout, and writing the tlog + truth CSV that ``apogee estimate`` and ``apogee replay`` read.

Run: ``python examples/01_simulate_flight.py [OUT_DIR]``
"""

from __future__ import annotations

import dataclasses
import sys
import tempfile
from pathlib import Path

import numpy as np

from replay.mavio.encode import write_sensor_log
from replay.sim.rocket_config import load_preset
from replay.sim.simulate import simulate, write_events_json, write_truth_csv


def main(out_dir: Path | None = None) -> None:
    out_dir = out_dir or Path(tempfile.mkdtemp(prefix="apogee-sim-"))
    config = load_preset("high-power")
    heavier = dataclasses.replace(config, rocket=dataclasses.replace(config.rocket, dry_mass_kg=8.5))
    for name, cfg in (("high-power", config), ("high-power, +1.7 kg", heavier)):
        sim = simulate(cfg, seed=1, imu_rate_hz=100.0, pad_time_s=10.0)
        ev, head = sim.truth.events, sim.truth.headline()
        print(
            f"{name:20s} apogee {ev['apogee_m']:6.0f} m at T+{ev['apogee_s'] - ev['liftoff_s']:4.1f} s, "
            f"peak {head['peak_axial_g']:4.1f} g, roll {head['max_roll_rate_dps']:5.0f} °/s, "
            f"lands {ev['landing_s'] - ev['liftoff_s']:4.0f} s after lift-off"
        )

    log, truth = sim.log, sim.truth
    pad = truth.phase == "pad"
    print(
        f"on the pad the accelerometer reads {np.round(log.accel_mps2[pad].mean(axis=0), 2)} m/s² (+x = nose)"
    )
    i = int(np.searchsorted(log.imu_time_s, ev["burnout_s"][0]))
    print(f"at burnout: gyro x {np.degrees(log.gyro_rps[i, 0]):.0f} °/s, tilt {truth.tilt_deg()[i]:.1f}°")
    print(f"GPS fixes are stamped {truth.gps_latency_s:.1f} s after the moment they describe")

    tlog, truth_csv = out_dir / "flight.tlog", out_dir / "truth.csv"
    packets = write_sensor_log(log, tlog)
    write_truth_csv(truth, truth_csv)
    write_events_json(truth.events, out_dir / "truth.events.json")
    print(
        f"wrote {tlog} ({packets} MAVLink packets) and {truth_csv}; try: apogee estimate {tlog} --out est.csv"
    )


if __name__ == "__main__":
    main(Path(sys.argv[1]) if len(sys.argv) > 1 else None)
