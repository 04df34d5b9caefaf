"""The estimator's output: one :class:`FlightState` per IMU sample, and the flight phases."""

from __future__ import annotations

import enum
import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

FloatArray = NDArray[np.float64]


class Phase(enum.StrEnum):
    """Flight phase, as the ``phase`` column of est.csv names it."""

    PAD = "pad"
    BOOST = "boost"
    COAST = "coast"
    APOGEE = "apogee"
    DROGUE = "drogue"
    MAIN = "main"
    LANDED = "landed"


@dataclass(frozen=True, slots=True)
class FlightState:
    """Estimated state of the rocket at one vehicle time. SI units, local NED from the pad."""

    time_s: float
    """Vehicle time (s), the IMU sample's ``time_usec`` / 1e6."""
    q_nb: FloatArray
    """Attitude, Hamilton scalar-first, body → NED (shape (4,))."""
    pos_ned_m: FloatArray
    """Position north, east, down from the pad (m)."""
    vel_ned_mps: FloatArray
    """Velocity north, east, down (m/s)."""
    phase: Phase
    tilt_deg: float
    """Angle between the rocket axis and NED up (°): 0 = vertical."""
    tilt_sigma_deg: float = math.nan
    """1σ tilt uncertainty from the filter covariance (°)."""
    accel_body_mps2: FloatArray | None = None
    """Bias-corrected specific force in the body frame (m/s²)."""
    gyro_body_rps: FloatArray | None = None
    """Bias-corrected angular rate in the body frame (rad/s)."""
    predicted_apogee_m: float = math.nan
    """Predicted apogee above the pad (m), during boost/coast."""
    predicted_apogee_s: float = math.nan
    """Predicted apogee vehicle time (s)."""
    predicted_landing_ne_m: tuple[float, float] | None = None
    """Predicted landing point north, east of the pad (m), during descent."""
    seed_accel_mps2: float = math.nan
    """The seed dynamics model's predicted axial acceleration (m/s²), a diagnostic."""


EST_CSV_COLUMNS: tuple[str, ...] = (
    "time_s",
    "qw",
    "qx",
    "qy",
    "qz",
    "tilt_deg",
    "roll_deg",
    "pitch_deg",
    "yaw_deg",
    "north_m",
    "east_m",
    "down_m",
    "vn_mps",
    "ve_mps",
    "vd_mps",
    "phase",
)
"""The public columns of est.csv and TRUTH.csv, in order (docs/contracts.md); extra columns may follow."""

EVENT_KEYS: tuple[str, ...] = (
    "liftoff_s",
    "burnout_s",
    "apogee_s",
    "apogee_m",
    "drogue_s",
    "main_s",
    "landing_s",
    "landing_north_m",
    "landing_east_m",
)
"""The keys of est.events.json (docs/contracts.md): absent events are null, ``burnout_s`` is a list."""
