"""What an estimator run hands back: the whole-flight :class:`Estimate` and its :class:`FlightEvents`.

Both runners build these — the headless :func:`estimator.run.run` (and the seed's filter,
:func:`estimator.baseline.first_order_filter.run_first_order`) an :class:`Estimate`, the live
:class:`estimator.filter.Estimator` the :class:`FlightEvents` so far — so they live here, below both.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from estimator.eskf.memory import MAX_STAGES
from estimator.state import EVENT_KEYS

FloatArray = NDArray[np.float64]

ROW_NONE = 0
"""No row (time went backwards, repeated, or is NaN)."""
ROW_STATE = 1
"""A state of the filter after this IMU sample."""
ROW_HELD = 2
"""A NaN sample: the state of the previous row, held."""
ROW_PRE_ALIGN = 3
"""Before the pad alignment: back-filled with the first aligned state."""


def optional_time(value: float) -> float | None:
    """A memory field as an event value: None when it is NaN (the event did not happen)."""
    return None if value is None or not math.isfinite(value) else float(value)


@dataclass(frozen=True)
class FlightEvents:
    """The events of a flight, as est.events.json names them (None = did not happen)."""

    liftoff_s: float | None = None
    burnout_s: list[float] = field(default_factory=list)
    apogee_s: float | None = None
    apogee_m: float | None = None
    """Apogee above the pad (m)."""
    drogue_s: float | None = None
    main_s: float | None = None
    landing_s: float | None = None
    landing_north_m: float | None = None
    landing_east_m: float | None = None

    @classmethod
    def from_memory(cls, mem: np.ndarray) -> FlightEvents:
        """The events recorded in a filter memory row (:mod:`estimator.eskf.memory`)."""
        m = mem[0]
        n = min(int(m["n_burnout"]), MAX_STAGES)
        return cls(
            liftoff_s=optional_time(m["liftoff_s"]),
            burnout_s=[float(v) for v in m["burnout_s"][:n]],
            apogee_s=optional_time(m["apogee_s"]),
            apogee_m=optional_time(m["apogee_m"]),
            drogue_s=optional_time(m["drogue_s"]),
            main_s=optional_time(m["main_s"]),
            landing_s=optional_time(m["landing_s"]),
            landing_north_m=optional_time(m["landing_n_m"]),
            landing_east_m=optional_time(m["landing_e_m"]),
        )

    def to_dict(self) -> dict[str, float | list[float] | None]:
        """The est.events.json object, keys in docs/contracts.md's order."""
        return {key: getattr(self, key) for key in EVENT_KEYS}


@dataclass(frozen=True)
class Estimate:
    """A flight's estimate as columns, one row per IMU sample (see :mod:`estimator.run`)."""

    time_s: FloatArray
    """Vehicle time (s), the IMU's, unshifted."""
    q_nb: FloatArray
    """(N, 4) attitude, body → NED."""
    pos_ned_m: FloatArray
    vel_ned_mps: FloatArray
    phase: NDArray[np.str_]
    tilt_deg: FloatArray
    tilt_sigma_deg: FloatArray
    roll_deg: FloatArray
    pitch_deg: FloatArray
    yaw_deg: FloatArray
    axial_accel_mps2: FloatArray
    """Bias-corrected specific force along the rocket axis (m/s²)."""
    predicted_apogee_m: FloatArray
    predicted_apogee_s: FloatArray
    predicted_landing_ne_m: FloatArray
    """(N, 2); NaN when there is no prediction."""
    attitude_cov_rad2: FloatArray
    """(N, 3, 3) covariance of the NED attitude error δθ (q_true = Exp(δθ) ⊗ q)."""
    pos_sigma_m: FloatArray
    vel_sigma_mps: FloatArray
    row_kind: NDArray[np.int8]
    """ROW_STATE, ROW_HELD or ROW_PRE_ALIGN per row."""
    events: FlightEvents
    counters: dict[str, int]
    rocket_axis_b: FloatArray
    filter: str
    seed_accel_mps2: FloatArray
    """The seed model's axial acceleration (thrust + ω×v + gravity)/m (m/s²); NaN without a model."""
    measured_accel_mps2: FloatArray
    """The same quantity from the measurement: (f + g_b − ω×v_b)·a (m/s²)."""
    gps_time_s: FloatArray
    gps_fuse: FloatArray
    """(M, 6, 4) per fix: innovation, its variance, test ratio, accepted; rows p_N p_E p_D v_N v_E v_D."""
    baro_time_s: FloatArray
    baro_fuse: FloatArray
    """(K, 4) per reading: innovation, variance, test ratio, accepted."""
    max_speed_mps: float
    max_accel_mps2: float
    attitude_available: bool = True
    """False when the gyro never moved (all readings equal: an axial-only TeleMetrum export, a dead or
    stuck gyro): the altitude, speed and phases stand, the attitude columns are the pad's and say
    nothing about the flight."""
    origin_deg: tuple[float, float, float] | None = None
    """The pad: the GNSS origin of the NED frame (lat °, lon °, alt m MSL); None without a GPS fix."""

    def __len__(self) -> int:
        return len(self.time_s)
