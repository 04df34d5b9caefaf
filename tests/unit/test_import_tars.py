"""The TARS importer on a flight written here in TARS's file layout (the real Intrepid III files
carry no licence and stay out of the repository): tick-rate inference, the low-g/high-g merge
with differently mounted IMUs, hPa and mm units, the four state machines."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from replay.importers import import_flight, reference_events
from replay.importers.common import STANDARD_GRAVITY_MPS2 as G0

TICK_HZ = 100_000.0
START_TICK = 194_850_000
CLIP_G = 1.9986
BOOST_G = 10.0
LIFTOFF_S, BURN_S, DESCENT_MPS = 2.0, 3.0, 30.0


def _profile(t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Height (m) and vertical specific force (g) of a vertical flight: pad, 10 g boost, a drag-free
    coast, then a steady parachute descent."""
    v_b = BOOST_G * G0 * BURN_S
    h_b = 0.5 * BOOST_G * G0 * BURN_S**2
    t_apo = BURN_S + v_b / G0
    h_apo = h_b + v_b**2 / (2 * G0)
    tau = t - LIFTOFF_S
    h = np.where(
        tau < 0,
        0.0,
        np.where(
            tau < BURN_S,
            0.5 * BOOST_G * G0 * tau**2,
            np.where(
                tau < t_apo,
                h_b + v_b * (tau - BURN_S) - 0.5 * G0 * (tau - BURN_S) ** 2,
                h_apo - DESCENT_MPS * (tau - t_apo),
            ),
        ),
    )
    h = np.maximum(h, 0.0)
    f = np.where(tau < 0, 1.0, np.where(tau < BURN_S, BOOST_G + 1.0, np.where(tau < t_apo, 0.0, 1.0)))
    f = np.where(h <= 0.0, 1.0, f)
    return h, f


def _state_code(t: np.ndarray, h: np.ndarray) -> np.ndarray:
    tau = t - LIFTOFF_S
    t_apo = BURN_S + BOOST_G * BURN_S
    code = np.full(len(t), 1)
    code[tau >= 0.05] = 3
    code[tau >= BURN_S + 0.2] = 6
    code[tau >= t_apo + 0.3] = 8
    code[tau >= t_apo + 0.4] = 10
    code[(tau > t_apo) & (h < 300)] = 12
    code[(tau > t_apo) & (h <= 0)] = 14
    return code


def write_tars_flight(directory: Path, rng: np.random.Generator) -> dict[str, float]:
    t_end = LIFTOFF_S + BURN_S + BOOST_G * BURN_S + 200.0
    n = int(t_end * 38.3)
    ticks = START_TICK + np.cumsum(rng.integers(2500, 2700, n))
    t = (ticks - START_TICK) / TICK_HZ
    h, f = _profile(t)
    lateral = 0.3 * np.sin(2 * np.pi * t / 7.0), 0.3 * np.cos(2 * np.pi * t / 5.0)
    low = np.column_stack([lateral[0], lateral[1], f]) + 0.004 * rng.standard_normal((n, 3))
    low_clipped = np.clip(low, -CLIP_G, CLIP_G)
    gyro = 2.0 * rng.standard_normal((n, 3))
    mag = 0.3 * np.ones((n, 3))
    rows = [
        "lowG_data.timeStamp_lowG,has_lowG_data,lowG_data.ax,lowG_data.ay,lowG_data.az,lowG_data.gx,"
        "lowG_data.gy,lowG_data.gz,lowG_data.mx,lowG_data.my,lowG_data.mz"
    ]
    rows += [
        f"{k},1,{a[0]:.6f},{a[1]:.6f},{a[2]:.6f},{g[0]:.4f},{g[1]:.4f},{g[2]:.4f},{m[0]},{m[1]},{m[2]}"
        for k, a, g, m in zip(ticks, low_clipped, gyro, mag, strict=True)
    ]
    (directory / "x_tars_lowg_imu.csv").write_text("\n".join(rows) + "\n")
    # the high-g IMU is mounted with x and y swapped and negated: x_h = −y, y_h = −x
    hticks = ticks + 70
    th = (hticks - START_TICK) / TICK_HZ
    _, fh = _profile(th)
    lat_h = 0.3 * np.sin(2 * np.pi * th / 7.0), 0.3 * np.cos(2 * np.pi * th / 5.0)
    high = np.column_stack([-lat_h[1], -lat_h[0], fh]) + 0.02 * rng.standard_normal((n, 3))
    rows = ["highG_data.timeStamp_highG,has_highG_data,highG_data.ax,highG_data.ay,highG_data.az"]
    rows += [f"{k},1,{a[0]:.5f},{a[1]:.5f},{a[2]:.5f}" for k, a in zip(hticks, high, strict=True)]
    (directory / "x_tars_highg_imu.csv").write_text("\n".join(rows) + "\n")
    bticks = ticks + 40
    hb, _ = _profile((bticks - START_TICK) / TICK_HZ)
    pressure_hpa = 1013.25 * (1 - 2.25577e-5 * (hb + 200.0)) ** 5.25588
    rows = [
        "barometer_data.timeStamp_barometer,has_barometer_data,barometer_data.temperature,"
        "barometer_data.altitude,barometer_data.pressure"
    ]
    rows += [f"{k},1,30.0,{a - 100.0:.3f},{p:.2f}" for k, a, p in zip(bticks, hb, pressure_hpa, strict=True)]
    (directory / "x_tars_barometer.csv").write_text("\n".join(rows) + "\n")
    gticks = np.arange(START_TICK + 1000, ticks[-1], 20_400)
    hg, _ = _profile((gticks - START_TICK) / TICK_HZ)
    rows = [
        "gps_data.timeStamp_GPS,has_gps_data,gps_data.altitude,gps_data.latitude,gps_data.longitude,"
        "gps_data.siv_count"
    ]
    rows += [f"{k},1,{(a + 200.0) * 1000:.0f},41.4877,-89.5063,13" for k, a in zip(gticks, hg, strict=True)]
    (directory / "x_tars_gps.csv").write_text("\n".join(rows) + "\n")
    code = _state_code(t, h)
    rows = [
        "rocketState_data.timeStamp_RS,has_rocketState_data,rocketState_data.rocketState0,"
        "rocketState_data.rocketState1,rocketState_data.rocketState2,rocketState_data.rocketState3"
    ]
    rows += [f"{k},1,{c},{c},{c},{min(c, 12)}" for k, c in zip(ticks + 10, code, strict=True)]
    (directory / "x_tars_fsm.csv").write_text("\n".join(rows) + "\n")
    return {"apogee_m": float(h.max()), "liftoff_s": LIFTOFF_S}


@pytest.fixture(scope="module")
def tars(tmp_path_factory):
    directory = tmp_path_factory.mktemp("tars")
    truth = write_tars_flight(directory, np.random.default_rng(7))
    return import_flight("tars", [directory]), truth


def test_tick_rate_is_inferred_not_assumed(tars) -> None:
    flight, _ = tars
    assert any("board ticks at 100000 Hz" in f for f in flight.report.found), flight.report.found
    assert any("not ms" in w for w in flight.report.warnings), flight.report.warnings
    dt = np.median(np.diff(flight.log.imu_time_s))
    assert dt == pytest.approx(2600 / TICK_HZ, rel=0.02)


def test_low_g_clipping_is_filled_from_the_differently_mounted_high_g(tars) -> None:
    flight, _ = tars
    log, report = flight.log, flight.report
    assert any("x ← −y, y ← −x, z ← +z" in f for f in report.found), report.found
    assert any("mounted differently" in w for w in report.warnings)
    tau = log.imu_time_s - (START_TICK / TICK_HZ + LIFTOFF_S + report.time_offset_s)
    boost = (tau > 0.3) & (tau < BURN_S - 0.3)
    expected = (BOOST_G + 1.0) * G0
    assert boost.sum() > 50, boost.sum()
    az = log.accel_mps2[boost, 2]
    assert np.all(np.abs(az - expected) < 1.0), (
        f"boost accel {az.min():.2f}..{az.max():.2f}, expected {expected:.2f}"
    )
    pad = tau < -0.2
    assert pad.sum() > 50, pad.sum()
    assert np.all(np.abs(log.accel_mps2[pad, 2] - G0) < 0.2)
    assert any("low-g clips at ±" in f for f in report.found)


def test_units_gps_and_state_machines(tars) -> None:
    flight, truth = tars
    log, report = flight.log, flight.report
    assert any("pressure unit hPa" in f for f in report.found)
    assert 90_000 < log.baro_pressure_pa[0] < 100_000
    assert log.gps_alt_m[0] == pytest.approx(200.0, abs=0.01)  # mm → m
    assert any("rounded to 1e-4°" in w for w in report.warnings)
    assert any("state machine 3 disagrees" in w for w in report.warnings)
    events = reference_events(flight.reference)
    assert events["apogee_m"] == pytest.approx(truth["apogee_m"], abs=1.0)
    liftoff = START_TICK / TICK_HZ + truth["liftoff_s"] + report.time_offset_s
    assert events["liftoff_s"] == pytest.approx(liftoff, abs=0.1)
    assert len(events["burnout_s"]) == 1
    assert events["main_s"] is not None and events["landing_s"] is not None
