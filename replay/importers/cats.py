"""CATS flight computer exports (the CATS Configurator's CSV file set).

Files (``.csv`` or ``.csv.gz``), all stamped ``ts`` in seconds of the flight computer's clock
(0 = liftoff detection):

- ``imu.csv``: ``ts, id, Ax, Ay, Az, Gx, Gy, Gz`` — accel (m/s²) and gyro (°/s), 100 Hz, in the
  IMU's frame; several IMUs are told apart by ``id`` (the first is used);
- ``baro.csv``: ``ts, id, T, P`` — temperature (°C), pressure (Pa);
- ``gnssInfo.csv``: ``ts, latitude, longitude, satellites`` — no altitude, so fixes are written
  as 2-D (``fix_type = 2``); rows repeat the last position when only the satellite count changed;
- ``flightInfo.csv``: ``ts, height, velocity, acceleration`` — the flight computer's own
  estimate (m above the pad, m/s up, m/s²): the reference;
- ``flightStates.csv`` (optional): ``ts, state`` — the onboard state machine.

The body frame is the IMU's own; on the pad of the Hedy flight the IMU's −y axis points up.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np

from estimator.samples import SensorLog
from estimator.state import Phase
from replay.importers.common import (
    CsvTable,
    ImportedFlight,
    ImportReport,
    OnboardReference,
    check_gyro_unit,
    check_reference,
    clean_times,
    describe_timing,
    find_file,
    gps_fixes_from_repeated_rows,
    infer_accel_unit,
    infer_pressure_scale,
    pad_up_axis,
    phase_array,
    read_csv,
    report_pad_time,
    vehicle_time_offset,
)

FILES = ("imu", "baro", "gnssInfo", "flightInfo", "flightStates")

STATE_TO_PHASE: dict[str, Phase] = {
    "calibrating": Phase.PAD,
    "moving": Phase.PAD,
    "ready": Phase.PAD,
    "thrusting": Phase.BOOST,
    "coasting": Phase.COAST,
    "drogue": Phase.DROGUE,
    "main": Phase.MAIN,
    "touchdown": Phase.LANDED,
}
"""CATS flight states → Phase (CATS enters ``drogue`` at apogee)."""

SATELLITES_INVALID = 100
"""A satellite count at or above this is not a count (the Hedy log starts with 193)."""


def _resolve_inputs(inputs: Sequence[str | Path]) -> dict[str, Path]:
    """Map file roles (imu, baro, ...) to paths, from a directory or from the files themselves."""
    paths = [Path(p) for p in inputs]
    found: dict[str, Path] = {}
    if len(paths) == 1 and paths[0].is_dir():
        for stem in FILES:
            p = find_file(paths[0], stem)
            if p is not None:
                found[stem] = p
    else:
        for p in paths:
            if not p.is_file():
                raise ValueError(f"cats: {p} is neither the CATS directory nor one of its files")
            name = p.name.removesuffix(".gz").removesuffix(".csv")
            role = next((stem for stem in FILES if name.lower().endswith(stem.lower())), None)
            if role is None:
                raise ValueError(f"cats: {p.name} is not one of {', '.join(f + '.csv' for f in FILES)}")
            found[role] = p
    if "imu" not in found:
        where = paths[0] if len(paths) == 1 else "the files given"
        raise ValueError(
            f"cats: no imu.csv in {where} (the CATS file set is {', '.join(f + '.csv' for f in FILES)})"
        )
    return found


def _first_id(table: CsvTable, stream: str, report: ImportReport) -> np.ndarray:
    ids = table.text.get("id")
    if ids is None or len(ids) == 0:
        return np.ones(table.rows, dtype=bool)
    names, counts = np.unique(ids, return_counts=True)
    first = ids[0]
    if len(names) > 1:
        others = ", ".join(f"{n} ({c} rows)" for n, c in zip(names, counts, strict=True) if n != first)
        report.warn(f"{stream}: several sensors in the file; using {first}, ignoring {others}")
    return ids == first


def import_cats(inputs: Sequence[str | Path]) -> ImportedFlight:
    """Import a CATS file set (a directory holding imu.csv ..., or the files themselves).

    Raises:
        ValueError: no imu.csv, a file that is not part of the set, or a missing column.
    """
    files = _resolve_inputs(inputs)
    report = ImportReport(format="cats", device="CATS", sources=[str(p) for p in files.values()])
    missing = [f"{stem}.csv" for stem in FILES[:4] if stem not in files]
    if missing:
        report.warn(f"missing {', '.join(missing)}")

    imu = read_csv(
        files["imu"], numeric=["ts", "Ax", "Ay", "Az", "Gx", "Gy", "Gz"], text=["id"], optional=["id"]
    )
    tables = {"imu": imu}
    if "baro" in files:
        tables["baro"] = read_csv(files["baro"], numeric=["ts", "T", "P"], text=["id"], optional=["id", "T"])
    if "gnssInfo" in files:
        tables["gnssInfo"] = read_csv(
            files["gnssInfo"], numeric=["ts", "latitude", "longitude", "satellites"], optional=["satellites"]
        )
    if "flightInfo" in files:
        tables["flightInfo"] = read_csv(
            files["flightInfo"],
            numeric=["ts", "height", "velocity", "acceleration"],
            optional=["acceleration"],
        )
    if "flightStates" in files:
        tables["flightStates"] = read_csv(files["flightStates"], numeric=["ts"], text=["state"])
    for table in tables.values():
        report.skipped_rows[table.path.name] = table.skipped
    offset = vehicle_time_offset(*(float(np.nanmin(t.numeric["ts"])) for t in tables.values() if t.rows))
    report.time_offset_s = offset

    # ----- IMU
    sel = _first_id(imu, "imu", report)
    cols = {c: imu.numeric[c][sel] for c in ("Ax", "Ay", "Az", "Gx", "Gy", "Gz")}
    t_imu, cols = clean_times("imu", imu.numeric["ts"][sel] + offset, cols, report)
    report.found.append(describe_timing("imu", t_imu, report, nominal_hz=100.0))
    accel_raw = np.column_stack([cols["Ax"], cols["Ay"], cols["Az"]])
    accel = accel_raw * infer_accel_unit("imu", accel_raw, "m/s²", report)
    gyro_raw = np.column_stack([cols["Gx"], cols["Gy"], cols["Gz"]])
    gyro = gyro_raw * check_gyro_unit("imu", gyro_raw, "°/s", report)
    axis, lean = pad_up_axis(accel)
    report.axis_note = (
        f"the IMU's own frame; on the pad its {axis} axis points up ({lean:.1f}° from vertical)"
    )
    _report_clipping("imu accel", accel_raw, ("Ax", "Ay", "Az"), report)
    _report_clipping("imu gyro", gyro_raw, ("Gx", "Gy", "Gz"), report)
    report_pad_time("imu", t_imu, accel, report)

    # ----- barometer
    baro_t = baro_p = baro_temp = np.zeros(0)
    if "baro" in tables:
        baro = tables["baro"]
        sel = _first_id(baro, "baro", report)
        bcols = {"P": baro.numeric["P"][sel], "T": baro.numeric.get("T", np.full(baro.rows, np.nan))[sel]}
        baro_t, bcols = clean_times("baro", baro.numeric["ts"][sel] + offset, bcols, report)
        report.found.append(describe_timing("baro", baro_t, report))
        baro_p = bcols["P"] * infer_pressure_scale("baro", bcols["P"], report)
        baro_temp = bcols["T"]
        lag = _clock_offset(t_imu, baro_t)
        if lag:
            report.found.append(f"clocks: baro samples {1e3 * lag:+.1f} ms from the IMU's (same clock)")
    else:
        report.warn("no baro.csv: altitude from the accelerometer alone")

    # ----- GNSS (no altitude → 2-D fixes)
    gps = _gnss(tables.get("gnssInfo"), offset, report)

    log = SensorLog(
        imu_time_s=t_imu,
        accel_mps2=accel,
        gyro_rps=gyro,
        gps_time_s=gps["time_s"],
        gps_lat_deg=gps["lat"],
        gps_lon_deg=gps["lon"],
        gps_alt_m=np.full(len(gps["time_s"]), np.nan),
        gps_vel_ned_mps=np.full((len(gps["time_s"]), 3), np.nan),
        gps_fix_type=gps["fix_type"],
        gps_satellites=gps["satellites"],
        baro_time_s=baro_t,
        baro_pressure_pa=baro_p,
        baro_temperature_c=baro_temp,
    )

    # ----- reference: the flight computer's own height / velocity, and its states if given
    reference = OnboardReference.empty()
    if "flightInfo" in tables:
        info = tables["flightInfo"]
        icols = {
            c: info.numeric.get(c, np.full(info.rows, np.nan)) for c in ("height", "velocity", "acceleration")
        }
        t_ref, icols = clean_times("flightInfo", info.numeric["ts"] + offset, icols, report)
        states = _states(tables.get("flightStates"), t_ref, offset, report)
        reference = OnboardReference(
            time_s=t_ref,
            height_m=icols["height"],
            vertical_speed_mps=icols["velocity"],
            tilt_deg=np.full(len(t_ref), np.nan),
            accel_mps2=icols["acceleration"],
            state=states,
        )
        i = int(np.nanargmax(icols["height"]))
        report.found.append(
            f"reference: flightInfo height (max {icols['height'][i]:.1f} m at t = {t_ref[i]:.2f} s), "
            f"velocity (max {np.nanmax(icols['velocity']):.1f} m/s), acceleration; no onboard tilt"
        )
        lag = _clock_offset(t_imu, t_ref)
        if lag:
            report.found.append(f"clocks: flightInfo samples {1e3 * lag:+.1f} ms from the IMU's (same clock)")
        if "flightStates" not in tables:
            report.warn(
                "no flightStates.csv: onboard phase events unavailable (apogee from the height maximum)"
            )
    else:
        report.warn("no flightInfo.csv: no onboard reference to compare with")
    if len(reference) and reference.height_m[-1] > 20.0 and abs(reference.vertical_speed_mps[-1]) > 2.0:
        report.warn(
            f"the log ends in flight: onboard height {reference.height_m[-1]:.0f} m, velocity "
            f"{reference.vertical_speed_mps[-1]:.1f} m/s at t = {reference.time_s[-1]:.1f} s — "
            "no landing recorded"
        )
    check_reference(reference, report)
    return ImportedFlight(log=log, reference=reference, report=report)


def _clock_offset(t_a: np.ndarray, t_b: np.ndarray) -> float:
    """Median offset of stream b's samples from the nearest earlier sample of a, when both run at
    the same rate (s); 0 when they coincide or the rates differ."""
    if len(t_a) < 10 or len(t_b) < 10:
        return 0.0
    idx = np.clip(np.searchsorted(t_a, t_b, side="right") - 1, 0, len(t_a) - 1)
    d = t_b - t_a[idx]
    period = float(np.median(np.diff(t_a)))
    off = float(np.median(d))
    return off if 1e-6 < abs(off) < period else 0.0


def _report_clipping(stream: str, values: np.ndarray, names: Sequence[str], report: ImportReport) -> None:
    """Samples sitting at a column's extreme value, a sign of a saturated sensor."""
    for k, name in enumerate(names):
        col = values[:, k]
        for extreme in (np.nanmax(col), np.nanmin(col)):
            n = int(np.sum(col == extreme))
            if n >= 5 and abs(extreme) > 0:
                report.warn(
                    f"{stream}: {name} sits at its extreme {extreme:.4g} on {n} samples — possibly clipped"
                )


def _gnss(table: CsvTable | None, offset: float, report: ImportReport) -> dict[str, np.ndarray]:
    empty = {
        "time_s": np.zeros(0),
        "lat": np.zeros(0),
        "lon": np.zeros(0),
        "fix_type": np.zeros(0, dtype=np.int64),
        "satellites": np.zeros(0, dtype=np.int64),
    }
    if table is None or table.rows == 0:
        report.warn("no GNSS data: landing position unavailable")
        return empty
    t = table.numeric["ts"] + offset
    lat, lon = table.numeric["latitude"], table.numeric["longitude"]
    sats = table.numeric.get("satellites", np.full(len(t), 255.0))
    starts = gps_fixes_from_repeated_rows(np.column_stack([lat, lon]))
    # the satellite count of a fix: the first row of it that has a valid count
    fix_id = np.cumsum(starts) - 1
    sat_valid = (sats < SATELLITES_INVALID) & np.isfinite(sats)
    satellites = np.full(int(starts.sum()), 255, dtype=np.int64)
    for i in np.nonzero(sat_valid)[0]:
        if satellites[fix_id[i]] == 255:
            satellites[fix_id[i]] = int(sats[i])
    bad = int((~sat_valid).sum())
    if bad:
        report.warn(
            f"gnss: satellites = {int(sats[~sat_valid][0])} in {bad} rows is not a count; written as unknown"
        )
    zero_pos = (lat[starts] == 0) & (lon[starts] == 0)
    fix_type = np.where(zero_pos | (satellites == 0), 0, 2).astype(np.int64)
    report.found.append(
        f"gnss: {len(t)} rows, {int(starts.sum())} distinct positions (new fixes), "
        f"{int((fix_type > 0).sum())} usable; no altitude in the file — written as 2-D fixes"
    )
    describe_timing("gnss", t[starts], report)
    if int((fix_type == 0).sum()):
        report.warn(
            f"gnss: {int((fix_type == 0).sum())} fixes with 0 satellites or at 0°,0° marked as no fix"
        )
    return {
        "time_s": t[starts],
        "lat": lat[starts],
        "lon": lon[starts],
        "fix_type": fix_type,
        "satellites": satellites,
    }


def _states(table: CsvTable | None, t_ref: np.ndarray, offset: float, report: ImportReport) -> np.ndarray:
    """The onboard state at each reference time (forward-filled from flightStates.csv)."""
    if table is None or table.rows == 0:
        return phase_array([""] * len(t_ref))
    names = [s.strip().lower() for s in table.text["state"]]
    unknown = sorted({n for n in names if n not in STATE_TO_PHASE})
    if unknown:
        report.warn(f"flightStates: unknown state names {unknown}; left blank")
    t_state = table.numeric["ts"] + offset
    phases = phase_array([STATE_TO_PHASE.get(n, "") for n in names])
    idx = np.searchsorted(t_state, t_ref, side="right") - 1
    out = np.where(idx >= 0, phases[np.clip(idx, 0, None)], "")
    report.found.append(
        "reference: flightStates "
        + ", ".join(f"{n} at {t:.2f} s" for n, t in zip(names, t_state, strict=True))
    )
    return out.astype("<U8")


def write_cats(
    log: SensorLog,
    directory: str | Path,
    *,
    reference: OnboardReference | None = None,
    time_shift_s: float = 0.0,
) -> list[Path]:
    """Write a SensorLog (and a reference) in the CATS file layout — the inverse of :func:`import_cats`.

    For round-trip tests and for feeding simulated flights through the importer. ``ts`` = vehicle
    time + ``time_shift_s``; accel m/s², gyro °/s, pressure Pa (whole pascals, as CATS logs),
    latitude/longitude as given (no altitude: CATS has none), satellites; flightInfo from the
    reference's height, vertical speed and acceleration.

    Returns:
        The files written.
    """
    out = Path(directory)
    out.mkdir(parents=True, exist_ok=True)
    written = []
    gyro_dps = np.degrees(log.gyro_rps)
    path = out / "imu.csv"
    with open(path, "w") as f:
        f.write("ts,id,Ax,Ay,Az,Gx,Gy,Gz\n")
        for t, a, g in zip(log.imu_time_s + time_shift_s, log.accel_mps2, gyro_dps, strict=True):
            f.write(f"{t:.3f},IMU0,{a[0]:.10g},{a[1]:.10g},{a[2]:.10g},{g[0]:.10g},{g[1]:.10g},{g[2]:.10g}\n")
    written.append(path)
    if len(log.baro_time_s):
        path = out / "baro.csv"
        with open(path, "w") as f:
            f.write("ts,id,T,P\n")
            for t, p, c in zip(
                log.baro_time_s + time_shift_s, log.baro_pressure_pa, log.baro_temperature_c, strict=True
            ):
                f.write(f"{t:.3f},BARO0,{c:.2f},{p:.0f}\n")
        written.append(path)
    if len(log.gps_time_s):
        path = out / "gnssInfo.csv"
        with open(path, "w") as f:
            f.write("ts,latitude,longitude,satellites\n")
            for t, lat, lon, n in zip(
                log.gps_time_s + time_shift_s,
                log.gps_lat_deg,
                log.gps_lon_deg,
                log.gps_satellites,
                strict=True,
            ):
                f.write(f"{t:.3f},{lat:.10g},{lon:.10g},{int(n)}\n")
        written.append(path)
    if reference is not None and len(reference):
        path = out / "flightInfo.csv"
        with open(path, "w") as f:
            f.write("ts,height,velocity,acceleration\n")
            accel = np.nan_to_num(reference.accel_mps2)
            for t, h, v, a in zip(
                reference.time_s + time_shift_s,
                reference.height_m,
                reference.vertical_speed_mps,
                accel,
                strict=True,
            ):
                f.write(f"{t:.3f},{h:.10g},{v:.10g},{a:.10g}\n")
        written.append(path)
    return written
