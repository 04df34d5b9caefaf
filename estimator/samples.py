"""Typed sensor samples: SI units, vehicle time, body frame = the IMU's own frame.

One sample is a frozen dataclass (what a live source hands the estimator one at a
time); a whole flight is a :class:`SensorLog` of columns (what a tlog, an importer
or the simulator hands the headless estimator at once).

Fields carry their unit and frame in the name: ``time_s`` is vehicle time (the
MAVLink ``time_usec``/``time_boot_ms`` of the message, in seconds, never shifted);
``recv_time_s`` is the ground station's wall clock when the packet arrived (for
latency and recording), NaN when unknown (replay, import, simulation).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

FloatArray = NDArray[np.float64]


@dataclass(frozen=True, slots=True)
class ImuSample:
    """One IMU reading in the IMU's body frame."""

    time_s: float
    """Vehicle time of the reading (s)."""
    accel_mps2: FloatArray
    """Specific force, body frame (m/s², shape (3,)); reads −g·down on a still pad (≈ 9.81 up)."""
    gyro_rps: FloatArray
    """Angular rate, body frame (rad/s, shape (3,))."""
    recv_time_s: float = math.nan
    """Ground-station receive time (s, wall clock), NaN when not received live."""
    source_id: int = 0
    """Which IMU of the vehicle (0 = first: HIGHRES_IMU id / SCALED_IMU, 1 = SCALED_IMU2, ...)."""
    mag_gauss: FloatArray = field(default_factory=lambda: np.full(3, np.nan))
    """Magnetic field, body frame (gauss, as MAVLink and AltOS give it; shape (3,)); NaN when the
    IMU has no magnetometer. Only its direction matters to an estimator."""


@dataclass(frozen=True, slots=True)
class GpsSample:
    """One GNSS fix. Velocity is NaN when the receiver does not report it."""

    time_s: float
    """Vehicle time of the fix (s)."""
    lat_deg: float
    """WGS-84 latitude (°)."""
    lon_deg: float
    """WGS-84 longitude (°)."""
    alt_m: float
    """Altitude above mean sea level (m)."""
    vel_ned_mps: FloatArray = field(default_factory=lambda: np.full(3, np.nan))
    """Velocity north, east, down (m/s, shape (3,)); NaN components when unknown."""
    fix_type: int = 3
    """MAVLink GPS_FIX_TYPE: 0-1 no fix, 2 = 2D, 3 = 3D, 4+ = DGPS/RTK."""
    satellites: int = 255
    """Satellites used (255 = unknown, as in MAVLink)."""
    h_acc_m: float = math.nan
    """Horizontal 1σ position accuracy (m), NaN when unknown."""
    v_acc_m: float = math.nan
    """Vertical 1σ position accuracy (m), NaN when unknown."""
    vel_acc_mps: float = math.nan
    """1σ speed accuracy (m/s), NaN when unknown."""
    recv_time_s: float = math.nan


@dataclass(frozen=True, slots=True)
class BaroSample:
    """One static-pressure reading."""

    time_s: float
    """Vehicle time (s)."""
    pressure_pa: float
    """Absolute static pressure (Pa)."""
    temperature_c: float = math.nan
    """Sensor temperature (°C), NaN when unknown."""
    recv_time_s: float = math.nan


Sample = ImuSample | GpsSample | BaroSample


@dataclass(slots=True)
class SensorLog:
    """A whole flight's samples as columns, each stream sorted by its own time.

    Shapes: ``imu_time_s (N,)``, ``accel_mps2 (N, 3)``, ``gyro_rps (N, 3)``;
    ``gps_time_s (M,)`` with ``gps_lat_deg``, ``gps_lon_deg``, ``gps_alt_m``,
    ``gps_vel_ned_mps (M, 3)``, ``gps_fix_type``, ``gps_satellites``;
    ``baro_time_s (K,)`` with ``baro_pressure_pa``, ``baro_temperature_c``;
    ``mag_gauss (N, 3)`` on the IMU's clock (all NaN without a magnetometer).
    """

    imu_time_s: FloatArray
    accel_mps2: FloatArray
    gyro_rps: FloatArray
    gps_time_s: FloatArray = field(default_factory=lambda: np.zeros(0))
    gps_lat_deg: FloatArray = field(default_factory=lambda: np.zeros(0))
    gps_lon_deg: FloatArray = field(default_factory=lambda: np.zeros(0))
    gps_alt_m: FloatArray = field(default_factory=lambda: np.zeros(0))
    gps_vel_ned_mps: FloatArray = field(default_factory=lambda: np.zeros((0, 3)))
    gps_fix_type: NDArray[np.int64] = field(default_factory=lambda: np.zeros(0, dtype=np.int64))
    gps_satellites: NDArray[np.int64] = field(default_factory=lambda: np.zeros(0, dtype=np.int64))
    baro_time_s: FloatArray = field(default_factory=lambda: np.zeros(0))
    baro_pressure_pa: FloatArray = field(default_factory=lambda: np.zeros(0))
    baro_temperature_c: FloatArray = field(default_factory=lambda: np.zeros(0))
    gps_h_acc_m: FloatArray | None = None
    """Horizontal 1σ position accuracy per fix (m, (M,)); None → all NaN (unknown)."""
    gps_v_acc_m: FloatArray | None = None
    """Vertical 1σ position accuracy per fix (m, (M,)); None → all NaN (unknown)."""
    gps_vel_acc_mps: FloatArray | None = None
    """1σ speed accuracy per fix (m/s, (M,)); None → all NaN (unknown)."""
    mag_gauss: FloatArray | None = None
    """Magnetic field per IMU row, body frame (gauss, (N, 3)); None → all NaN (no magnetometer)."""

    def __post_init__(self) -> None:
        m = len(self.gps_time_s)
        for name in ("gps_h_acc_m", "gps_v_acc_m", "gps_vel_acc_mps"):
            if getattr(self, name) is None:
                setattr(self, name, np.full(m, np.nan))
            elif len(getattr(self, name)) != m:
                raise ValueError(f"SensorLog: {name} has {len(getattr(self, name))} rows, gps_time_s {m}")
        n = len(self.imu_time_s)
        if self.mag_gauss is None or (
            np.shape(self.mag_gauss) != (n, 3) and np.all(np.isnan(self.mag_gauss))
        ):
            # no magnetometer (also after dataclasses.replace() cut the IMU columns of such a log)
            self.mag_gauss = np.full((n, 3), np.nan)
        elif np.shape(self.mag_gauss) != (n, 3):
            raise ValueError(
                f"SensorLog: mag_gauss {np.shape(self.mag_gauss)} must be ({n}, 3) to match imu_time_s"
            )
        if self.accel_mps2.shape != (n, 3) or self.gyro_rps.shape != (n, 3):
            raise ValueError(
                f"SensorLog: accel {self.accel_mps2.shape} and gyro {self.gyro_rps.shape} "
                f"must both be ({n}, 3) to match imu_time_s"
            )
        m = len(self.gps_time_s)
        for name in ("gps_lat_deg", "gps_lon_deg", "gps_alt_m", "gps_fix_type", "gps_satellites"):
            if len(getattr(self, name)) != m:
                raise ValueError(f"SensorLog: {name} has {len(getattr(self, name))} rows, gps_time_s {m}")
        if self.gps_vel_ned_mps.shape != (m, 3):
            raise ValueError(f"SensorLog: gps_vel_ned_mps must be ({m}, 3), got {self.gps_vel_ned_mps.shape}")
        k = len(self.baro_time_s)
        if len(self.baro_pressure_pa) != k or len(self.baro_temperature_c) != k:
            raise ValueError("SensorLog: baro columns must match baro_time_s in length")

    def samples(self) -> list[Sample]:
        """All samples as dataclasses, merged in vehicle-time order (IMU first on ties)."""
        out: list[tuple[float, int, Sample]] = []
        for i in range(len(self.imu_time_s)):
            t = float(self.imu_time_s[i])
            imu = ImuSample(
                t, self.accel_mps2[i].copy(), self.gyro_rps[i].copy(), mag_gauss=self.mag_gauss[i].copy()
            )
            out.append((t, 0, imu))
        for i in range(len(self.gps_time_s)):
            t = float(self.gps_time_s[i])
            out.append(
                (
                    t,
                    1,
                    GpsSample(
                        t,
                        float(self.gps_lat_deg[i]),
                        float(self.gps_lon_deg[i]),
                        float(self.gps_alt_m[i]),
                        self.gps_vel_ned_mps[i].copy(),
                        int(self.gps_fix_type[i]),
                        int(self.gps_satellites[i]),
                        float(self.gps_h_acc_m[i]),
                        float(self.gps_v_acc_m[i]),
                        float(self.gps_vel_acc_mps[i]),
                    ),
                )
            )
        for i in range(len(self.baro_time_s)):
            t = float(self.baro_time_s[i])
            out.append(
                (t, 2, BaroSample(t, float(self.baro_pressure_pa[i]), float(self.baro_temperature_c[i])))
            )
        out.sort(key=lambda item: (item[0], item[1]))
        return [s for _, _, s in out]
