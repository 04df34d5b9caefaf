"""The AltOS axes: a simulated flight written as AltosUI exports it, through two boards' IMU drivers.

The AltOS firmware maps each IMU chip's right-handed axes onto along/across/through by a signed
permutation per board, and AltosUI's CSV writes ``accel_x/y/z`` = along, across, through and
``gyro_roll/pitch/yaw`` = the rates about them (docs/pitfalls.md, "AltOS IMU axes"). The two
mappings below are those of TeleMega v6 (BMI088) and v1–v3 (MPU6000/MPU9250); both have
determinant −1. Whatever the board, the import must give accelerometer and gyro in one
right-handed frame: the gyro integrated from the pad's gravity direction then follows the true
tilt. Read as a right-handed triple as exported, the attitude turns the wrong way.
"""

from __future__ import annotations

import csv
from pathlib import Path

import numpy as np
import pytest

from estimator.math import quaternion as quat
from estimator.math.attitude import integrate_gyro
from replay.importers import import_flight
from replay.sim.simulate import simulate

# rows: along, across, through in the chip's axes, per board (docs/pitfalls.md)
BOARDS = {
    "telemega-v6-bmi088": np.array([[1, 0, 0], [0, -1, 0], [0, 0, 1]], dtype=float),
    "telemega-v1-mpu6000": np.array([[0, 1, 0], [1, 0, 0], [0, 0, 1]], dtype=float),
}


@pytest.fixture(scope="module")
def flight():
    # the nose along the chip's +y puts along = chip y for the MPU boards, x for v6; both are
    # exercised below with the rocket axis where each board has it
    return {
        name: simulate(
            "high-power", seed=3, imu_rate_hz=100.0, axis="+x" if name.endswith("bmi088") else "+y"
        )
        for name in BOARDS
    }


def _write_altosui_csv(sim, board: np.ndarray, path: Path) -> None:
    """The columns AltosUI writes (the subset the importer reads), from liftoff − 2 s to apogee."""
    log, truth = sim.log, sim.truth
    liftoff, apogee = truth.events["liftoff_s"], truth.events["apogee_s"]
    keep = (log.imu_time_s >= liftoff - 2.0) & (log.imu_time_s <= apogee)
    t = log.imu_time_s[keep]
    accel = log.accel_mps2[keep] @ board.T  # (along, across, through)
    gyro = np.degrees(log.gyro_rps[keep] @ board.T)  # (roll, pitch, yaw)
    pressure = np.interp(t, log.baro_time_s, log.baro_pressure_pa)
    height = -np.interp(t, truth.time_s, truth.pos_ned_m[:, 2])
    axial = log.accel_mps2[keep] @ truth.rocket_axis_b - 9.80665
    header = ["version", "time", "state", "state_name", "acceleration", "pressure", "height"]
    header += ["accel_x", "accel_y", "accel_z", "gyro_roll", "gyro_pitch", "gyro_yaw"]
    with open(path, "w", newline="") as f:
        writer = csv.writer(f)
        writer.writerow(["#" + header[0], *header[1:]])
        for i in range(len(t)):
            state = "pad" if t[i] < liftoff else "boost"
            writer.writerow(
                [
                    6,
                    f"{t[i] - liftoff:.3f}",
                    3,
                    state,
                    f"{axial[i]:.2f}",
                    f"{pressure[i]:.2f}",
                    f"{height[i]:.2f}",
                ]
                + [f"{v:.3f}" for v in (*accel[i], *gyro[i])]
            )


def _gyro_tilt_deg(time_s, accel, gyro, axis_b, liftoff_s):
    """Plain integration from the pad: q0 takes the mean pad specific force to NED up."""
    pad = time_s < liftoff_s - 0.5
    up_b = accel[pad].mean(axis=0)
    up_b /= np.linalg.norm(up_b)
    down = np.array([0.0, 0.0, -1.0])  # NED up is −z
    axis = np.cross(up_b, down)
    angle = np.arctan2(np.linalg.norm(axis), up_b @ down)
    q0 = quat.exp(axis / np.linalg.norm(axis) * angle)
    q = integrate_gyro(q0, time_s, gyro)
    nose_up = -quat.rotate(q, np.broadcast_to(axis_b, (len(q), 3)))[:, 2]
    return np.degrees(np.arccos(np.clip(nose_up, -1.0, 1.0)))


@pytest.mark.parametrize("board_name", sorted(BOARDS))
def test_altos_axes_give_one_right_handed_frame(tmp_path: Path, flight, board_name: str) -> None:
    sim, board = flight[board_name], BOARDS[board_name]
    assert np.linalg.det(board) == pytest.approx(-1.0), "AltOS's along/across/through is left-handed"
    path = tmp_path / "telemega.csv"
    _write_altosui_csv(sim, board, path)
    imported = import_flight("altos", [path])
    log = imported.log
    liftoff = sim.truth.events["liftoff_s"]
    shift = imported.report.time_offset_s - liftoff  # vehicle time = simulated time + shift
    # the importer's body frame, as an axis: the nose is along = body +x
    assert "pad up axis +x" in imported.report.axis_note, imported.report.axis_note
    tilt = _gyro_tilt_deg(
        log.imu_time_s, log.accel_mps2, log.gyro_rps, np.array([1.0, 0, 0]), liftoff + shift
    )
    truth_tilt = np.interp(log.imu_time_s - shift, sim.truth.time_s, sim.truth.tilt_deg())
    flying = log.imu_time_s - shift >= liftoff
    err = tilt[flying] - truth_tilt[flying]
    rms = float(np.sqrt(np.mean(err**2)))
    assert rms < 1.0, f"{board_name}: gyro-integrated tilt {rms:.2f}° RMS off the truth (allowed 1°)"
    # the export read as if (accel_x, accel_y, accel_z) were a right-handed triple: the mirror image
    as_exported = np.array([1.0, 1.0, -1.0])
    tilt_m = _gyro_tilt_deg(
        log.imu_time_s,
        log.accel_mps2 * as_exported,
        log.gyro_rps * as_exported,
        np.array([1.0, 0, 0]),
        liftoff + shift,
    )
    rms_m = float(np.sqrt(np.mean((tilt_m[flying] - truth_tilt[flying]) ** 2)))
    assert rms_m > 3.0 * rms, f"{board_name}: as exported {rms_m:.2f}° RMS, as imported {rms:.2f}°"
