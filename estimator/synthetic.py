"""A short noiseless vertical flight through every phase: what warms the estimator's kernels.

Pad, a constant-acceleration boost, a drag-free coast to apogee, a drogue descent — each phase
takes the estimator through its own paths (alignment, predict, GPS and baro fusion, the phase
detector), so running it once loads (or compiles) every numba kernel the estimator calls.
"""

from __future__ import annotations

import numpy as np

from estimator.math.constants import STANDARD_GRAVITY_MPS2
from estimator.samples import SensorLog


def synthetic_flight(
    *, rate_hz: float = 400.0, pad_s: float = 3.0, burn_s: float = 2.0, thrust_accel_mps2: float = 30.0
) -> SensorLog:
    """A vertical flight without noise: pad, a constant-acceleration boost, a drag-free coast to
    apogee, then a drogue descent at constant speed (specific force ``g`` up). IMU body frame: the
    nose along +x. Baro from the ISA troposphere, p = 101325 (1 − 2.25577e-5 h)^5.25588 Pa; GPS
    10 Hz with its velocity."""
    v_burnout = thrust_accel_mps2 * burn_s
    t_apogee = pad_s + burn_s + v_burnout / STANDARD_GRAVITY_MPS2
    h_burnout = 0.5 * thrust_accel_mps2 * burn_s**2
    h_apogee = h_burnout + v_burnout**2 / (2 * STANDARD_GRAVITY_MPS2)
    descent_mps = 20.0
    t_end = t_apogee + 8.0

    def truth(t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(height m, vertical speed m/s, specific force along the nose m/s²) at times t."""
        tb = np.clip(t - pad_s, 0.0, burn_s)
        tc = np.clip(t - pad_s - burn_s, 0.0, t_apogee - pad_s - burn_s)
        td = np.clip(t - t_apogee, 0.0, None)
        h = 0.5 * thrust_accel_mps2 * tb**2 + v_burnout * tc - 0.5 * STANDARD_GRAVITY_MPS2 * tc**2
        h = h - np.minimum(td * descent_mps, h_apogee)
        v = np.where(t < pad_s + burn_s, thrust_accel_mps2 * tb, v_burnout - STANDARD_GRAVITY_MPS2 * tc)
        v = np.where(td > 0, -descent_mps, v)
        f = np.where(t < pad_s, STANDARD_GRAVITY_MPS2, 0.0)
        f = np.where((t >= pad_s) & (t < pad_s + burn_s), thrust_accel_mps2 + STANDARD_GRAVITY_MPS2, f)
        f = np.where(td > 0.5, STANDARD_GRAVITY_MPS2, f)  # under the drogue after a 0.5 s free fall
        return h, v, f

    t = np.arange(0.0, t_end, 1.0 / rate_hz)
    _, _, f = truth(t)
    accel = np.zeros((t.size, 3))
    accel[:, 0] = f  # the accelerometer reads specific force: +g along the nose on the pad
    gyro = np.zeros((t.size, 3))
    gyro[:, 0] = np.where(t >= pad_s, np.radians(180.0), 0.0)  # a roll, so the rotation paths run
    tb = np.arange(0.0, t_end, 1 / 50.0)
    hb, _, _ = truth(tb)
    tg = np.arange(0.0, t_end, 1 / 10.0)
    hg, vg, _ = truth(tg)
    vel = np.zeros((tg.size, 3))
    vel[:, 2] = -vg
    return SensorLog(
        imu_time_s=t,
        accel_mps2=accel,
        gyro_rps=gyro,
        gps_time_s=tg,
        gps_lat_deg=np.full(tg.size, 47.0),
        gps_lon_deg=np.full(tg.size, 8.0),
        gps_alt_m=500.0 + hg,
        gps_vel_ned_mps=vel,
        gps_fix_type=np.full(tg.size, 3, dtype=np.int64),
        gps_satellites=np.full(tg.size, 12, dtype=np.int64),
        baro_time_s=tb,
        baro_pressure_pa=101325.0 * (1.0 - 2.25577e-5 * (500.0 + hb)) ** 5.25588,
        baro_temperature_c=np.full(tb.size, 15.0),
    )
