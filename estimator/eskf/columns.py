"""The columns a run reads and writes, as named tuples the numba kernels take.

Inputs, one tuple per stream (:class:`ImuColumns`, :class:`GpsColumns`, :class:`BaroColumns`) and the
seed's thrust table (:class:`ThrustTable`), gathered in :class:`Inputs`; outputs, one row per IMU
sample and one per fix and reading, in :class:`Outputs`; where a resumable run is, in the
:data:`CURSOR_DTYPE` record. The headless run fills them from a whole
:class:`~estimator.samples.SensorLog`; the live :class:`~estimator.filter.Estimator` keeps one-row
columns and writes each sample into row 0 — the same kernels over the same types.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from estimator.config import EstimatorConfig
from estimator.eskf.fuse_gps import GPS_ROWS
from estimator.eskf.state_layout import NE, NX
from estimator.samples import SensorLog


class ImuColumns(NamedTuple):
    time_s: np.ndarray
    """(N,) vehicle time (s)."""
    accel_mps2: np.ndarray
    """(N, 3) specific force, body (m/s²)."""
    gyro_rps: np.ndarray
    """(N, 3) angular rate, body (rad/s)."""
    mag_gauss: np.ndarray
    """(N, 3) magnetic field, body (gauss); NaN rows: no reading (or no magnetometer)."""


class GpsColumns(NamedTuple):
    time_s: np.ndarray
    lat_deg: np.ndarray
    lon_deg: np.ndarray
    alt_m: np.ndarray
    """Above the ellipsoid (m)."""
    vel_ned_mps: np.ndarray
    """(M, 3); NaN when the receiver sends none."""
    fix_type: np.ndarray
    satellites: np.ndarray
    h_acc_m: np.ndarray
    """Receiver-reported 1σ (m); NaN = unknown (the params' σ is used)."""
    v_acc_m: np.ndarray
    vel_acc_mps: np.ndarray


class BaroColumns(NamedTuple):
    time_s: np.ndarray
    pressure_pa: np.ndarray


class ThrustTable(NamedTuple):
    """The seed's thrust model over time from liftoff: T(t)/m(t) on a grid (a single row = no model)."""

    time_s: np.ndarray
    accel_mps2: np.ndarray


class Inputs(NamedTuple):
    imu: ImuColumns
    gps: GpsColumns
    baro: BaroColumns
    thrust: ThrustTable


class Outputs(NamedTuple):
    """What a run writes: per IMU row, per fix, per reading, and the state at landing."""

    kind: np.ndarray
    """(N,) int8 ROW_* (estimator.estimate)."""
    q: np.ndarray
    pos: np.ndarray
    vel: np.ndarray
    phase: np.ndarray
    """(N,) int64 phase code."""
    tilt: np.ndarray
    """(N, 2) tilt and its 1σ (rad)."""
    axial: np.ndarray
    """(N,) bias-corrected specific force along the axis (m/s²)."""
    predicted: np.ndarray
    """(N, 4) predicted apogee (m above the pad, s), predicted landing (N, E m)."""
    att_cov: np.ndarray
    """(N, 6) P_θθ upper triangle: NN, NE, ND, EE, ED, DD (rad²)."""
    sigma: np.ndarray
    """(N, 6) 1σ of p_ned (m) and v_ned (m/s)."""
    seed: np.ndarray
    """(N, 2) the seed model's and the measured axial acceleration (m/s²)."""
    gps_fuse: np.ndarray
    """(M, GPS_ROWS, 4) fuse results per fix."""
    baro_fuse: np.ndarray
    """(K, 4) fuse result per reading."""
    landed_x: np.ndarray
    """(NX,) x at landing, before the static updates on the ground (CURSOR landed = 1)."""
    landed_P: np.ndarray


CURSOR_DTYPE = np.dtype(
    [
        ("imu", np.int64),
        ("gps", np.int64),
        ("baro", np.int64),
        ("first_aligned_row", np.int64),
        ("last_row_time_s", np.float64),
        ("landed", np.int64),
    ]
)
"""Where a run is: the next row of each stream, the row that completed the alignment (−1 before),
the time of the last row written (−inf before), and whether the state at landing was kept (0/1)."""


def new_cursor() -> np.ndarray:
    cursor = np.zeros(1, dtype=CURSOR_DTYPE)
    cursor[0]["first_aligned_row"] = -1
    cursor[0]["last_row_time_s"] = -math.inf
    return cursor


def _column(values, n: int) -> np.ndarray:
    if values is None:
        return np.full(n, np.nan)
    return np.ascontiguousarray(values, dtype=np.float64)


def thrust_table(config: EstimatorConfig) -> ThrustTable:
    """The seed's T(t)/m(t) on a 2 ms grid from liftoff (one zero row without a thrust model)."""
    if config.thrust is None or config.mass is None:
        return ThrustTable(np.zeros(1), np.zeros(1))
    grid = np.arange(0.0, 60.0, 0.002)
    thrust = np.asarray(config.thrust.thrust_n(grid), dtype=np.float64)
    mass = np.asarray(config.mass.mass_kg(grid), dtype=np.float64)
    return ThrustTable(grid, thrust / mass)


def inputs_from_log(log: SensorLog, config: EstimatorConfig) -> Inputs:
    """A log's streams as float64 columns (receiver accuracies NaN where the log has none)."""
    m = len(log.gps_time_s)
    f64 = np.float64
    return Inputs(
        imu=ImuColumns(
            np.ascontiguousarray(log.imu_time_s, dtype=f64),
            np.ascontiguousarray(log.accel_mps2, dtype=f64),
            np.ascontiguousarray(log.gyro_rps, dtype=f64),
            np.ascontiguousarray(log.mag_gauss, dtype=f64),
        ),
        gps=GpsColumns(
            np.ascontiguousarray(log.gps_time_s, dtype=f64),
            np.ascontiguousarray(log.gps_lat_deg, dtype=f64),
            np.ascontiguousarray(log.gps_lon_deg, dtype=f64),
            np.ascontiguousarray(log.gps_alt_m, dtype=f64),
            np.ascontiguousarray(log.gps_vel_ned_mps, dtype=f64).reshape(m, 3),
            np.ascontiguousarray(log.gps_fix_type, dtype=f64),
            np.ascontiguousarray(log.gps_satellites, dtype=f64),
            _column(getattr(log, "gps_h_acc_m", None), m),
            _column(getattr(log, "gps_v_acc_m", None), m),
            _column(getattr(log, "gps_vel_acc_mps", None), m),
        ),
        baro=BaroColumns(
            np.ascontiguousarray(log.baro_time_s, dtype=f64),
            np.ascontiguousarray(log.baro_pressure_pa, dtype=f64),
        ),
        thrust=thrust_table(config),
    )


def empty_imu(n: int) -> ImuColumns:
    return ImuColumns(np.zeros(n), np.zeros((n, 3)), np.zeros((n, 3)), np.full((n, 3), np.nan))


def empty_gps(n: int) -> GpsColumns:
    return GpsColumns(*(np.zeros((n, 3)) if k == 4 else np.zeros(n) for k in range(len(GpsColumns._fields))))


def new_outputs(n_imu: int, n_gps: int, n_baro: int) -> Outputs:
    """Output columns before a run: NaN, kind ROW_NONE, phase 0."""
    n = n_imu
    return Outputs(
        kind=np.zeros(n, dtype=np.int8),
        q=np.full((n, 4), np.nan),
        pos=np.full((n, 3), np.nan),
        vel=np.full((n, 3), np.nan),
        phase=np.zeros(n, dtype=np.int64),
        tilt=np.full((n, 2), np.nan),
        axial=np.full(n, np.nan),
        predicted=np.full((n, 4), np.nan),
        att_cov=np.full((n, 6), np.nan),
        sigma=np.full((n, 6), np.nan),
        seed=np.full((n, 2), np.nan),
        gps_fuse=np.full((n_gps, GPS_ROWS, 4), np.nan),
        baro_fuse=np.full((n_baro, 4), np.nan),
        landed_x=np.zeros(NX),
        landed_P=np.zeros((NE, NE)),
    )
