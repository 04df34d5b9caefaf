"""AltosUI CSV exports (Altus Metrum TeleMega, EasyMega, TeleMetrum, TeleMini...).

One CSV per flight, one row per recorded sample (AltosUI repeats rows that share a time; the
first of each time is kept). Columns used, by the names of the export's header (version 6):

- ``time`` (s from boost detection; the rows before 0 are the pre-launch history, labelled
  ``boost`` by the export and taken as ``pad`` in the reference), ``state``/``state_name``
  (startup, idle, pad, boost, fast, coast, drogue, main, landed);
- ``acceleration`` (m/s², along the rocket, 0 on the pad: AltOS subtracts the pad reading),
  ``pressure`` (Pa), ``temperature`` (°C), ``height`` (m above the pad) and ``speed`` (m/s,
  up) — AltosUI's own estimate, the *reference*;
- TeleMega/EasyMega only: ``accel_x/y/z`` (m/s²), ``gyro_roll/pitch/yaw`` (°/s), ``tilt`` (°);
- GPS boards (TeleMega, TeleMetrum): ``nsat``, ``locked``, ``latitude``, ``longitude``, the
  second ``altitude`` column (GPS, m MSL; the first is the barometric altitude) and the GPS
  time of day (``hour``, ``minute``, ``second``). The export repeats the last fix on every
  row; a new fix starts where these values change.

Body frame. AltOS names its IMU axes by the board: *along* (+ toward the nose), *across*, *through*
(the board's normal), and each IMU driver maps its chip's axes onto them per board revision (for
TeleMega v6's BMI088: along = +x, across = −y, through = +z of the chip; v1–v3's MPU: along = +y,
across = +x); AltosUI's CSV writes ``accel_x, accel_y, accel_z`` = along, across, through and
``gyro_roll, gyro_pitch, gyro_yaw`` = the rates about those same axes, each positive
counter-clockwise looking down the axis (right-handed about it), ``mag_x/y/z`` likewise (gauss).
(along, across, through) is a *left-handed* triple on every board — a signed permutation of
the chip's axes with determinant −1 — so a rate vector read in it is the mirror image of the
true one: integrated as is, the attitude turns the wrong way (on the Kairos TeleMega v6 flight
a plain gyro integration 14° RMS off the onboard tilt, the default estimate 18°). The importer's
body frame is the right-handed (x, y, z) = (along, across, −through): accel (accel_x, accel_y,
−accel_z), gyro (roll, pitch, −yaw), mag (mag_x, mag_y, −mag_z). (AltOS itself integrates in the
left-handed frame with the quaternion product in world order, which undoes the mirror: its tilt
is right.) The sources of all this: docs/pitfalls.md, "AltOS IMU axes".

Without a usable 3-axis IMU (TeleMetrum; or a TeleMega whose IMU columns are dead, as in the
Prometheus export) the only accelerometer is the single axial one, so the IMU is written as
*axial only*: body +x = the rocket axis, ``accel_x = acceleration + g₀`` (the pad reading AltOS
subtracted is assumed to be 1 g along the axis — the rail's lean of a few degrees makes it
cos(lean)·g, an error of < 1.5 % of g), ``accel_y = accel_z = 0`` (lateral specific force not
measured) and gyro = 0 (not measured). Attitude is then unavailable and the report says so;
altitude and phases still come from the axial accelerometer and the barometer.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from estimator.samples import SensorLog
from estimator.state import Phase
from replay.importers.common import (
    STANDARD_GRAVITY_MPS2,
    ImportedFlight,
    ImportReport,
    OnboardReference,
    check_gyro_unit,
    check_reference,
    clean_times,
    column_health,
    describe_timing,
    gps_fixes_from_repeated_rows,
    infer_accel_unit,
    infer_pressure_scale,
    pad_up_axis,
    phase_array,
    read_csv,
    report_pad_time,
    vehicle_time_offset,
)

STATE_TO_PHASE: dict[str, Phase | None] = {
    "startup": Phase.PAD,
    "idle": Phase.PAD,
    "pad": Phase.PAD,
    "boost": Phase.BOOST,
    "fast": Phase.COAST,
    "coast": Phase.COAST,
    "drogue": Phase.DROGUE,
    "main": Phase.MAIN,
    "landed": Phase.LANDED,
    "invalid": None,
    "stateless": None,
}
"""AltOS flight states (ao_flight.h) → Phase. AltOS enters ``fast`` at motor burnout (coast with
the barometer ignored: docs/pitfalls.md) and ``drogue`` at apogee."""

IMU_ACCEL = ("accel_x", "accel_y", "accel_z")
IMU_GYRO = ("gyro_roll", "gyro_pitch", "gyro_yaw")
IMU_MAG = ("mag_x", "mag_y", "mag_z")
ALTOS_TO_BODY = np.array([1.0, 1.0, -1.0])
"""(along, across, through) → the right-handed body (along, across, −through), for every vector
column (accel, gyro, mag): see the module docstring."""
GPS_COLUMNS = ("nsat", "latitude", "longitude", "altitude#2", "hour", "minute", "second")
OPTIONAL = (
    *IMU_ACCEL,
    *IMU_GYRO,
    *IMU_MAG,
    "tilt",
    "speed",
    "temperature",
    "locked",
    "serial",
    "flight",
    *GPS_COLUMNS,
)


def _device_name(path: Path, has_imu: bool, has_gps: bool, serial: float, flight: float) -> str:
    for product in ("TeleMega", "EasyMega", "TeleMetrum", "TeleMini", "EasyMini", "TeleGPS"):
        if product.lower() in path.name.lower():
            break
    else:
        product = (
            "TeleMega"
            if has_imu and has_gps
            else "EasyMega"
            if has_imu
            else "TeleMetrum"
            if has_gps
            else "AltOS"
        )
    extra = ""
    if math.isfinite(serial):
        extra += f" serial {int(serial)}"
    if math.isfinite(flight):
        extra += f" flight {int(flight)}"
    return product + extra


def import_altos(inputs: Sequence[str | Path]) -> ImportedFlight:
    """Import one AltosUI CSV export.

    Args:
        inputs: exactly one path, the ``.csv`` (or ``.csv.gz``) file.

    Returns:
        The SensorLog (vehicle time = AltOS time + a whole-second offset so it starts ≥ 0),
        AltosUI's height/speed/tilt/state as the reference, and the report.

    Raises:
        ValueError: not exactly one file, or a required column (time, state_name, acceleration,
            pressure, height) missing.
    """
    if len(inputs) != 1:
        raise ValueError(f"altos: expected one AltosUI CSV file, got {len(inputs)} inputs")
    path = Path(inputs[0])
    if path.is_dir():
        raise ValueError(f"altos: {path} is a directory; give the AltosUI CSV export file")
    if not path.is_file():
        raise ValueError(f"altos: {path} is not a file (give the AltosUI CSV export)")
    table = read_csv(
        path,
        numeric=["time", "acceleration", "pressure", "height", *OPTIONAL],
        text=["state_name"],
        optional=OPTIONAL,
    )
    num = table.numeric
    report = ImportReport(format="altos", sources=[str(path)])
    report.skipped_rows[path.name] = table.skipped
    has_imu = all(c in num for c in (*IMU_ACCEL, *IMU_GYRO))
    has_gps = all(c in num for c in GPS_COLUMNS)
    first = lambda c: float(num[c][0]) if c in num and len(num[c]) else math.nan  # noqa: E731
    report.device = _device_name(path, has_imu, has_gps, first("serial"), first("flight"))
    if table.rows < 2:
        raise ValueError(f"altos: {path.name} has {table.rows} data rows; nothing to import")

    # GPS first, from every row: a new fix can arrive on a row whose time repeats the previous one.
    gps_cols: dict[str, np.ndarray] = {}
    if has_gps:
        keys = np.column_stack(
            [num[c] for c in ("hour", "minute", "second", "latitude", "longitude", "altitude#2")]
        )
        starts = gps_fixes_from_repeated_rows(keys)
        gps_cols = {c: num[c][starts] for c in ("nsat", "latitude", "longitude", "altitude#2")}
        gps_cols["locked"] = num["locked"][starts] if "locked" in num else np.ones(int(starts.sum()))
        gps_time = num["time"][starts]
    else:
        gps_time = np.zeros(0)
        report.warn(
            "no GPS columns in this export (EasyMega has no GPS receiver): landing position unavailable"
        )

    offset = vehicle_time_offset(
        float(np.nanmin(num["time"])), float(gps_time[0]) if len(gps_time) else math.nan
    )
    report.time_offset_s = offset
    columns = {k: v for k, v in num.items() if k != "time"}
    columns["state_name"] = table.text["state_name"]
    t, cols = clean_times("samples", num["time"] + offset, columns, report)
    report.found.append(describe_timing("samples", t, report))

    # ----- IMU: 3-axis when its columns are alive, else the axial accelerometer alone
    imu_ok = False
    if has_imu:
        health = {
            c: column_health(c, cols[c], zero_tol=0.5, stuck_min_abs=math.inf, stuck_band=0.5)
            for c in IMU_ACCEL
        }
        health |= {
            c: column_health(c, cols[c], zero_tol=0.05, stuck_min_abs=10.0, stuck_band=1.0) for c in IMU_GYRO
        }
        dead_accel = [c for c in IMU_ACCEL if health[c].problem]
        dead_gyro = [c for c in IMU_GYRO if health[c].problem]
        if len(dead_accel) == 3 and all(health[c].problem == "all zero" for c in dead_accel):
            peak = float(np.max(np.abs(cols["acceleration"])))
            report.warn(
                f"accel_x/y/z are all zero (|value| ≤ 0.5 m/s² throughout, while the axial "
                f"accelerometer reads up to {peak:.0f} m/s²): the 3-axis IMU accelerometer is dead"
            )
        else:
            for c in dead_accel:
                report.warn(f"{c} is {health[c].problem}" + _value_text(health[c].value))
        stuck = [c for c in dead_gyro if health[c].problem == "stuck"]
        if stuck:
            level = np.mean([health[c].value for c in stuck])
            others = [f"{c} {health[c].problem}" for c in dead_gyro if c not in stuck]
            detail = ", ".join(
                f"{c} within ±1.5 °/s of {health[c].value:.1f} °/s in {100 * health[c].fraction:.0f} % "
                "of the rows"
                for c in stuck
            )
            pad = ", ".join(f"{c} {cols[c][: min(20, len(t))].mean():.1f}" for c in stuck)
            report.warn(
                f"gyro columns stuck at {level:.0f} — attitude unavailable ({detail}; on the pad {pad} °/s, "
                "where a working gyro reads ≈ 0" + (f"; {', '.join(others)}" if others else "") + ")"
            )
        elif dead_gyro:
            report.warn(
                ", ".join(f"{c} is {health[c].problem}" for c in dead_gyro) + " — attitude unavailable"
            )
        imu_ok = not dead_accel and not dead_gyro
    mag = None
    if imu_ok:
        accel_raw = np.column_stack([cols[c] for c in IMU_ACCEL])
        accel = accel_raw * infer_accel_unit("imu", accel_raw, "m/s²", report) * ALTOS_TO_BODY
        gyro_raw = np.column_stack([cols[c] for c in IMU_GYRO])
        gyro = gyro_raw * check_gyro_unit("imu", gyro_raw, "°/s", report) * ALTOS_TO_BODY
        if all(c in cols for c in IMU_MAG):
            mag = np.column_stack([cols[c] for c in IMU_MAG]) * ALTOS_TO_BODY
            report.found.append("mag: mag_x/y/z (gauss), uncalibrated as exported")
        axis, lean = pad_up_axis(accel)
        report.axis_note = (
            "AltOS along/across/through made right-handed: x = along (accel_x, gyro_roll), y = across "
            f"(accel_y, gyro_pitch), z = −through (−accel_z, −gyro_yaw); pad up axis {axis} "
            f"({lean:.1f}° from vertical)"
        )
    else:
        report.attitude_available = False
        axial = cols["acceleration"] + STANDARD_GRAVITY_MPS2
        accel = np.column_stack([axial, np.zeros_like(axial), np.zeros_like(axial)])
        gyro = np.zeros_like(accel)
        report.axis_note = (
            "axial accelerometer only: body +x = rocket axis, accel_x = acceleration + g0 (AltOS reads 0 on "
            "the pad), lateral accel and gyro not measured (written as 0)"
        )
        report.found.append(
            f"imu: axial accelerometer, {len(t)} samples, "
            f"peak {np.max(np.abs(cols['acceleration'])):.1f} m/s² (relative to the pad)"
        )
        if not has_imu:
            report.warn("no gyro in this export (single-axis accelerometer board) — attitude unavailable")
    report_pad_time("imu", t, accel, report)

    # ----- barometer
    pressure = cols["pressure"] * infer_pressure_scale("baro", cols["pressure"], report)
    temperature = cols.get("temperature", np.full(len(t), np.nan))
    baro_ok = np.isfinite(pressure) & (pressure > 0)
    if (~baro_ok).any():
        report.warn(f"baro: {int((~baro_ok).sum())} rows without a valid pressure skipped")

    # ----- GPS
    if has_gps:
        lat, lon, alt = gps_cols["latitude"], gps_cols["longitude"], gps_cols["altitude#2"]
        nsat = gps_cols["nsat"].astype(np.int64)
        valid = (gps_cols["locked"] > 0) & (nsat >= 4) & ((lat != 0) | (lon != 0))
        fix_type = np.where(valid, 3, 0).astype(np.int64)
        report.found.append(
            f"gps: {len(gps_time)} fixes ({int(valid.sum())} locked with ≥ 4 satellites), "
            f"{nsat.min() if len(nsat) else 0}–{nsat.max() if len(nsat) else 0} satellites"
        )
        if len(gps_time) > 1:
            describe_timing("gps", gps_time + offset, report)
        if not valid.any():
            report.warn("gps: no locked fix in the export: landing position unavailable")
        if len(gps_time):
            hh, mm, ss = (int(num[c][0]) for c in ("hour", "minute", "second"))
            report.found.append(
                f"clocks: GPS time of day {hh:02d}:{mm:02d}:{ss:02d} UTC at AltOS time {gps_time[0]:.2f} s "
                "(whole seconds: the offset between the clocks is known to ±1 s)"
            )
    else:
        lat = lon = alt = np.zeros(0)
        nsat = fix_type = np.zeros(0, dtype=np.int64)

    log = SensorLog(
        imu_time_s=t,
        accel_mps2=accel,
        gyro_rps=gyro,
        gps_time_s=gps_time + offset,
        gps_lat_deg=lat,
        gps_lon_deg=lon,
        gps_alt_m=alt,
        gps_vel_ned_mps=np.full((len(gps_time), 3), np.nan),
        gps_fix_type=fix_type,
        gps_satellites=nsat,
        baro_time_s=t[baro_ok],
        baro_pressure_pa=pressure[baro_ok],
        baro_temperature_c=temperature[baro_ok],
        mag_gauss=mag,
    )

    # ----- reference: AltosUI's height, speed, tilt and the onboard state
    names = [str(s).strip().lower() for s in cols["state_name"]]
    unknown = sorted({n for n in names if n not in STATE_TO_PHASE})
    if unknown:
        report.warn(f"unknown AltOS state names {unknown}; left blank in the reference")
    states = [STATE_TO_PHASE.get(n) or "" for n in names]
    # AltOS time counts from its boost detection; the rows before it (the pre-launch history the
    # log keeps) carry the state "boost" in the export, but the flight computer was on the pad.
    before = (t - offset < 0) & np.isin(names, ["boost", "fast"])
    if before.any():
        states = [Phase.PAD if b else s for s, b in zip(states, before.tolist(), strict=True)]
        report.found.append(
            f"reference: the {int(before.sum())} rows before AltOS time 0 (its boost detection) are labelled "
            "boost in the export; taken as pad, so the onboard liftoff is AltOS time 0"
        )
    tilt = cols.get("tilt", np.full(len(t), np.nan))
    if "tilt" in cols and not np.isfinite(tilt).any():
        report.warn("tilt column is all NaN: no onboard tilt to compare with")
    speed = cols.get("speed", np.full(len(t), np.nan))
    if "speed" in cols and np.isnan(speed).any():
        report.warn(f"speed column is NaN in {int(np.isnan(speed).sum())} of {len(speed)} rows")
    reference = OnboardReference(
        time_s=t,
        height_m=cols["height"],
        vertical_speed_mps=speed,
        tilt_deg=tilt,
        accel_mps2=cols["acceleration"],
        state=phase_array(states),
    )
    transitions = [
        f"{names[i + 1]} at {t[i + 1]:.2f} s" for i in range(len(names) - 1) if names[i + 1] != names[i]
    ]
    report.found.append(
        f"reference: height (max {np.nanmax(cols['height']):.1f} m), speed, tilt, states from "
        f"{names[0]}: " + ", ".join(transitions)
    )
    check_reference(reference, report)
    return ImportedFlight(log=log, reference=reference, report=report)


def _value_text(value: float) -> str:
    return f" at {value:.3g}" if math.isfinite(value) else ""
