"""replay.estimate.write_estimate_csv: the block-formatted est.csv is byte for byte the row-by-row one."""

from __future__ import annotations

import csv
import math
from dataclasses import replace

import numpy as np

from estimator.run import run
from estimator.samples import SensorLog
from estimator.state import Phase
from replay.estimate import CSV_COLUMNS, EXTRA_COLUMNS, write_estimate_csv


def _reference_csv(est, path) -> None:
    """est.csv as the writer before issue 15 made it: csv.writer, one Python row at a time."""
    numeric = np.column_stack(
        [
            est.time_s,
            *est.q_nb.T,
            est.tilt_deg,
            est.roll_deg,
            est.pitch_deg,
            est.yaw_deg,
            *est.pos_ned_m.T,
            *est.vel_ned_mps.T,
        ]
    )
    extra = np.column_stack(
        [
            est.tilt_sigma_deg,
            *est.pos_sigma_m.T,
            *est.vel_sigma_mps.T,
            est.axial_accel_mps2,
            est.seed_accel_mps2,
            est.measured_accel_mps2,
            est.predicted_apogee_m,
            est.predicted_apogee_s,
            *est.predicted_landing_ne_m.T,
        ]
    )
    with open(path, "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(CSV_COLUMNS + EXTRA_COLUMNS)
        for i in range(len(est)):
            row = [repr(float(numeric[i, 0]))]
            row += [f"{v:.9g}" if math.isfinite(v) else "" for v in numeric[i, 1:]]
            row.append(str(est.phase[i]))
            row += [f"{v:.7g}" if math.isfinite(v) else "" for v in extra[i]]
            w.writerow(row)


def _nasty(rng, shape) -> np.ndarray:
    """Values that stress a number formatter: NaN, ±inf, -0.0, tiny, huge, integers, long mantissas."""
    v = rng.normal(0, 1, size=shape) * 10.0 ** rng.integers(-12, 14, size=shape)
    specials = np.array([np.nan, np.inf, -np.inf, -0.0, 0.0, 1e-300, 5e-324, 1e300, 123456789.0, 0.1])
    pick = rng.random(shape) < 0.15
    v[pick] = rng.choice(specials, size=int(pick.sum()))
    return v


def test_block_writer_is_byte_identical_to_the_row_writer(tmp_path):
    n = 20_000  # more than two blocks of rows, and a partial one
    log = SensorLog(
        imu_time_s=np.arange(n) / 400.0,
        accel_mps2=np.tile([9.80665, 0.0, 0.0], (n, 1)),
        gyro_rps=np.zeros((n, 3)),
    )
    est = run(log)
    rng = np.random.default_rng(15)
    columns = {
        name: _nasty(rng, getattr(est, name).shape)
        for name in (
            "q_nb",
            "pos_ned_m",
            "vel_ned_mps",
            "tilt_deg",
            "tilt_sigma_deg",
            "roll_deg",
            "pitch_deg",
            "yaw_deg",
            "axial_accel_mps2",
            "predicted_apogee_m",
            "predicted_apogee_s",
            "predicted_landing_ne_m",
            "pos_sigma_m",
            "vel_sigma_mps",
            "seed_accel_mps2",
            "measured_accel_mps2",
        )
    }
    times = 1e5 * rng.random(n)  # finite, any digits
    phases = rng.choice([p.value for p in Phase], size=n)
    est = replace(est, time_s=times, phase=phases, **columns)
    ours, reference = tmp_path / "est.csv", tmp_path / "reference.csv"
    write_estimate_csv(est, ours)
    _reference_csv(est, reference)
    assert ours.read_bytes() == reference.read_bytes()
    assert (tmp_path / "est.events.json").exists()


def test_empty_estimate_writes_the_header_only(tmp_path):
    log = SensorLog(
        imu_time_s=np.arange(4000) / 400.0,
        accel_mps2=np.tile([9.80665, 0.0, 0.0], (4000, 1)),
        gyro_rps=np.zeros((4000, 3)),
    )
    est = run(log)
    rows = {name: value[:0] for name, value in vars(est).items() if _is_row_column(value, est)}
    empty = replace(est, **rows)
    ours, reference = tmp_path / "e.csv", tmp_path / "r.csv"
    write_estimate_csv(empty, ours)
    _reference_csv(empty, reference)
    header = ",".join(CSV_COLUMNS + EXTRA_COLUMNS) + "\r\n"
    assert ours.read_bytes() == reference.read_bytes() == header.encode()


def _is_row_column(value, est) -> bool:
    return isinstance(value, np.ndarray) and value.ndim >= 1 and len(value) == len(est.time_s)
