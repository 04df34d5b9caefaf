"""The GPS truth proxy: flight-path tilt from successive fixes, height and apogee (replay/gps_truth.py)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from estimator.math.constants import EARTH_RADIUS_M
from replay.gps_truth import compare_to_gps, gps_path


def _fixes(t, north, east, up, lat0=37.0, lon0=-97.0, alt0=380.0):
    lat = lat0 + np.degrees(north / EARTH_RADIUS_M)
    lon = lon0 + np.degrees(east / (EARTH_RADIUS_M * math.cos(math.radians(lat0))))
    return lat, lon, alt0 + up


def test_path_tilt_of_a_straight_climb_is_its_angle_from_vertical() -> None:
    t = np.arange(0.0, 10.0, 1.0)
    speed, tilt = 200.0, math.radians(30.0)
    north = speed * math.sin(tilt) * math.cos(0.7) * t
    east = speed * math.sin(tilt) * math.sin(0.7) * t
    up = speed * math.cos(tilt) * t
    path = gps_path(t, *_fixes(t, north, east, up))
    np.testing.assert_allclose(path.tilt_deg, 30.0, atol=1e-6)
    np.testing.assert_allclose(path.speed_mps, 200.0, rtol=1e-6)
    np.testing.assert_allclose(path.time_s, t[:-1] + 0.5)


def test_compare_counts_only_coast_above_100_mps_and_measures_height_against_the_pad() -> None:
    t = np.arange(-3.0, 20.0, 1.0)
    v_up = np.where(t < 0, 0.0, 250.0 - 12.0 * np.maximum(t, 0))  # 250 m/s falling to 10 at 20 s
    up = np.concatenate([[0.0], np.cumsum(v_up[:-1])])
    north = np.where(t < 0, 0.0, 40.0 * np.maximum(t, 0))
    lat, lon, alt = _fixes(t, north, 0 * t, up)
    est_t = np.linspace(-3, 20, 500)
    est_h = np.interp(est_t, t, up) + 10.0  # ours 10 m high everywhere
    path_tilt = np.degrees(np.arctan2(40.0, v_up))
    est_tilt = np.interp(est_t, t[:-1] + 0.5, path_tilt[:-1]) + 2.0  # ours 2° more
    c = compare_to_gps(
        est_time_s=est_t,
        est_tilt_deg=est_tilt,
        est_height_m=est_h,
        gps_time_s=t,
        gps_lat_deg=lat,
        gps_lon_deg=lon,
        gps_alt_m=alt,
        liftoff_s=0.0,
        coast_start_s=2.0,
        apogee_s=19.5,
    )
    fast = (t[:-1] + 0.5 > 2.0) & (np.hypot(40.0, (up[1:] - up[:-1])) > 100.0)
    assert c.tilt_pairs == int(fast.sum()) > 3
    assert c.tilt_rms_deg == pytest.approx(2.0, abs=0.05)
    assert c.height_rms_m == pytest.approx(10.0, abs=0.1)  # ours resampled on a finer grid
    assert c.gps_apogee_m == pytest.approx(up.max(), abs=0.01)
    assert c.max_height_m == pytest.approx(up.max() + 10.0, abs=0.5)
