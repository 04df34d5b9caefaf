"""TARS flight computer (Illinois Space Society) per-sensor CSV exports.

One file per sensor, each row stamped with the board's system tick (``timeStamp_*``), all on the
same board clock but sampled at different moments:

- ``*lowg_imu.csv``: ``lowG_data.ax/ay/az`` (g, ±2 g LSM9DS1, clips), ``gx/gy/gz`` (°/s),
  ``mx/my/mz`` (gauss, not used);
- ``*highg_imu.csv``: ``highG_data.ax/ay/az`` (g, KX134 high-g);
- ``*barometer.csv``: ``pressure`` (hPa), ``temperature`` (°C), ``altitude`` (m, the board's own
  barometric altitude — the reference height, relative to its pad value);
- ``*gps.csv``: ``altitude`` (mm), ``latitude``/``longitude`` (°), ``siv_count`` (satellites);
- ``*fsm.csv``: ``rocketState0..3`` — four state machines' states (0 Init … 14 Landed).

Time unit. The stamps are ChibiOS system ticks; the tick rate is inferred, not assumed: of the
candidates (1 kHz = ms, 100 kHz = 10 µs, 1 MHz = µs) the importer takes the one under which the
descent from the barometric maximum to the ground is physically possible (not faster than free
fall, slower than 2 m/s on average) and the GPS rate is plausible (0.1–20 Hz). Intrepid III's
stamps are 100 kHz ticks (their own plotting script divides by 100000); read as ms, the flight
would last five hours.

Accelerometer merge. The low-g IMU is the accelerometer of record (finer resolution); on every
sample where any low-g axis is within 2 % of its clip level, all three axes are replaced by the
high-g IMU's reading interpolated to the low-g time. The high-g axes are checked against the
low-g axes where both are valid (same orientation assumed; the report gives the mean difference).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from estimator.math.constants import STANDARD_GRAVITY_MPS2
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
    infer_accel_unit,
    infer_pressure_scale,
    pad_up_axis,
    phase_array,
    read_csv,
    report_pad_time,
    vehicle_time_offset,
)

FSM_STATES = (
    "Init",
    "Idle",
    "Launch Detect",
    "Boost",
    "Burnout Detect",
    "Coast Pre GNC",
    "Coast GNC",
    "Apogee Detect",
    "Apogee",
    "Drogue Detect",
    "Drogue Descent",
    "Main Detect",
    "Main Descent",
    "Landed Detect",
    "Landed",
)
"""TARS FSM state names by code (as the team's flight-data plotting script lists them)."""

FSM_TO_PHASE: dict[int, Phase] = {
    0: Phase.PAD,
    1: Phase.PAD,
    2: Phase.PAD,  # launch detect: not yet confirmed
    3: Phase.BOOST,
    4: Phase.BOOST,  # burnout detect: not yet confirmed
    5: Phase.COAST,
    6: Phase.COAST,
    7: Phase.COAST,  # apogee detect
    8: Phase.APOGEE,
    9: Phase.APOGEE,  # drogue detect
    10: Phase.DROGUE,
    11: Phase.DROGUE,  # main detect
    12: Phase.MAIN,
    13: Phase.MAIN,  # landed detect
    14: Phase.LANDED,
}
"""A "detect" state is the check before a transition: it keeps the previous phase."""

TICK_CANDIDATES_HZ = (1_000.0, 100_000.0, 1_000_000.0)
LOWG_CLIP_FRACTION = 0.98


def _files(inputs: Sequence[str | Path]) -> dict[str, Path]:
    paths = [Path(p) for p in inputs]
    if len(paths) == 1 and paths[0].is_dir():
        paths = sorted(paths[0].iterdir())
    roles = {"lowg_imu": None, "highg_imu": None, "barometer": None, "gps": None, "fsm": None}
    for p in paths:
        name = p.name.removesuffix(".gz").removesuffix(".csv")
        for role in roles:
            if name.endswith(role) and p.is_file():
                roles[role] = p
    if roles["lowg_imu"] is None:
        raise ValueError(
            f"tars: no *lowg_imu.csv among {', '.join(p.name for p in paths) or 'the inputs'} "
            "(the TARS set is *lowg_imu, *highg_imu, *barometer, *gps, *fsm .csv)"
        )
    return {k: v for k, v in roles.items() if v is not None}


def _prefixed(table: CsvTable, prefix: str) -> dict[str, np.ndarray]:
    """Columns without their ``lowG_data.``-style prefix; the time stamp column as ``tick``."""
    out = {}
    for name, values in table.numeric.items():
        short = name.split(".", 1)[1] if name.startswith(prefix) else name
        out["tick" if short.startswith("timeStamp") else short] = values
    return out


def match_axes(reference: np.ndarray, other: np.ndarray) -> tuple[list[tuple[int, int]], list[float]]:
    """For each axis of ``reference`` (N, 3), the axis of ``other`` that follows it best, and the sign.

    Returns ``([(j, sign), ...], [|corr|, ...])`` so that ``reference[:, i] ≈ sign · other[:, j]``.
    """
    corr = np.array([[np.corrcoef(reference[:, i], other[:, j])[0, 1] for j in range(3)] for i in range(3)])
    corr = np.nan_to_num(corr)
    mapping, strength = [], []
    for i in range(3):
        j = int(np.argmax(np.abs(corr[i])))
        mapping.append((j, 1 if corr[i, j] >= 0 else -1))
        strength.append(float(abs(corr[i, j])))
    return mapping, strength


def infer_tick_hz(
    baro_tick: np.ndarray, baro_alt_m: np.ndarray, gps_tick: np.ndarray, report: ImportReport
) -> float:
    """The board tick rate (Hz) under which the flight is physically possible.

    Implements: a descent from height h cannot take less than the free-fall time √(2h/g), and a
    rocket's recovery descends faster than 2 m/s on average; a GPS reports at 0.1–20 Hz.
    """
    h0 = float(np.median(baro_alt_m[: max(1, min(20, len(baro_alt_m)))]))
    i_top = int(np.nanargmax(baro_alt_m))
    h = float(baro_alt_m[i_top]) - h0
    after = np.nonzero(baro_alt_m[i_top:] < h0 + 0.1 * h)[0]
    i_down = i_top + int(after[0]) if after.size else len(baro_alt_m) - 1
    ticks = float(baro_tick[i_down] - baro_tick[i_top])
    gps_dt = float(np.median(np.diff(gps_tick))) if len(gps_tick) > 1 else math.nan
    verdicts = []
    chosen = math.nan
    for hz in TICK_CANDIDATES_HZ:
        descent_s = ticks / hz
        free_fall_s = math.sqrt(2 * 0.9 * h / STANDARD_GRAVITY_MPS2) if h > 0 else 0.0
        rate_ok = descent_s >= free_fall_s and (0.9 * h / descent_s if descent_s > 0 else math.inf) >= 2.0
        gps_ok = math.isnan(gps_dt) or 0.05 <= gps_dt / hz <= 10.0
        verdicts.append(f"{hz:g} Hz: descent {descent_s:.4g} s, GPS every {gps_dt / hz:.3g} s")
        if rate_ok and gps_ok and math.isnan(chosen):
            chosen = hz
    if math.isnan(chosen):
        chosen = 1_000.0
        report.warn(
            "time stamps: no tick rate makes the flight physical (" + "; ".join(verdicts) + "); ms assumed"
        )
    else:
        report.found.append(
            f"time stamps: board ticks at {chosen:g} Hz, inferred from the descent of {0.9 * h:.0f} m "
            "and the GPS rate (" + "; ".join(verdicts) + ")"
        )
        if chosen != 1_000.0:
            report.warn(
                f"time stamps are {chosen:g} Hz ticks, not ms: read as ms the {0.9 * h:.0f} m descent "
                f"would take {ticks / 1_000.0 / 3600:.1f} h"
            )
    return chosen


def import_tars(inputs: Sequence[str | Path], *, tick_hz: float | None = None) -> ImportedFlight:
    """Import a TARS per-sensor CSV set (a directory, or the files).

    Args:
        inputs: the directory, or its files.
        tick_hz: the board tick rate; inferred from the data when None.

    Raises:
        ValueError: no low-g IMU file, or a missing column.
    """
    files = _files(inputs)
    report = ImportReport(format="tars", device="TARS", sources=[str(p) for p in files.values()])
    lowg_t = read_csv(
        files["lowg_imu"],
        numeric=[
            "lowG_data.timeStamp_lowG",
            *(f"lowG_data.{c}" for c in ("ax", "ay", "az", "gx", "gy", "gz")),
        ],
    )
    tables = {"lowg_imu": lowg_t}
    if "highg_imu" in files:
        tables["highg_imu"] = read_csv(
            files["highg_imu"],
            numeric=["highG_data.timeStamp_highG", "highG_data.ax", "highG_data.ay", "highG_data.az"],
        )
    if "barometer" in files:
        tables["barometer"] = read_csv(
            files["barometer"],
            numeric=[
                "barometer_data.timeStamp_barometer",
                "barometer_data.pressure",
                "barometer_data.temperature",
                "barometer_data.altitude",
            ],
        )
    if "gps" in files:
        tables["gps"] = read_csv(
            files["gps"],
            numeric=[
                "gps_data.timeStamp_GPS",
                "gps_data.altitude",
                "gps_data.latitude",
                "gps_data.longitude",
                "gps_data.siv_count",
            ],
        )
    if "fsm" in files:
        tables["fsm"] = read_csv(
            files["fsm"],
            numeric=[
                "rocketState_data.timeStamp_RS",
                *(f"rocketState_data.rocketState{i}" for i in range(4)),
            ],
            optional=[f"rocketState_data.rocketState{i}" for i in range(1, 4)],
        )
    for table in tables.values():
        report.skipped_rows[table.path.name] = table.skipped
    prefix = {
        "lowg_imu": "lowG_data.",
        "highg_imu": "highG_data.",
        "barometer": "barometer_data.",
        "gps": "gps_data.",
        "fsm": "rocketState_data.",
    }
    data = {k: _prefixed(v, prefix[k]) for k, v in tables.items()}
    for role in ("highg_imu", "barometer", "gps", "fsm"):
        if role not in data:
            report.warn(f"no *{role}.csv in the set")

    if tick_hz is None:
        if "barometer" in data:
            b = data["barometer"]
            tick_hz = infer_tick_hz(
                b["tick"], b["altitude"], data.get("gps", {}).get("tick", np.zeros(0)), report
            )
        else:
            tick_hz = 1_000.0
            report.warn("time stamps: no barometer to infer the tick rate from; ms assumed")
    else:
        report.found.append(f"time stamps: board ticks at {tick_hz:g} Hz (given)")
    first = min(float(d["tick"][0]) for d in data.values() if len(d["tick"]))
    offset_s = vehicle_time_offset(first / tick_hz)
    report.time_offset_s = offset_s
    secs = lambda tick: tick / tick_hz + offset_s  # noqa: E731

    # ----- IMU: low-g, with high-g where low-g clips
    low = data["lowg_imu"]
    cols = {c: low[c] for c in ("ax", "ay", "az", "gx", "gy", "gz")}
    t_imu, cols = clean_times("lowg imu", secs(low["tick"]), cols, report)
    report.found.append(describe_timing("lowg imu", t_imu, report))
    acc_low = np.column_stack([cols["ax"], cols["ay"], cols["az"]])
    scale = infer_accel_unit("lowg imu", acc_low, "g", report)
    clip = float(np.nanmax(np.abs(acc_low)))
    clipped = np.any(np.abs(acc_low) >= LOWG_CLIP_FRACTION * clip, axis=1)
    accel = acc_low * scale
    if "highg_imu" in data:
        high = data["highg_imu"]
        hcols = {c: high[c] for c in ("ax", "ay", "az")}
        t_high, hcols = clean_times("highg imu", secs(high["tick"]), hcols, report)
        report.found.append(describe_timing("highg imu", t_high, report))
        acc_high = np.column_stack([hcols["ax"], hcols["ay"], hcols["az"]])
        hscale = infer_accel_unit("highg imu", acc_high, "g", report)
        on_low = np.column_stack([np.interp(t_imu, t_high, acc_high[:, k]) for k in range(3)]) * hscale
        both = ~clipped & (t_imu >= t_high[0]) & (t_imu <= t_high[-1])
        if both.sum() > 10:
            mapping, corr = match_axes(accel[both], on_low[both])
            on_low = on_low[:, [j for j, _ in mapping]] * np.array([sign for _, sign in mapping])
            names = ", ".join(
                f"{'xyz'[i]} ← {'+' if sign > 0 else '−'}{'xyz'[j]}" for i, (j, sign) in enumerate(mapping)
            )
            diff = np.mean(on_low[both] - accel[both], axis=0)
            report.found.append(
                f"imu merge: high-g axes onto the low-g frame by correlation where both are valid: {names} "
                f"(correlation {', '.join(f'{c:.2f}' for c in corr)}; mean high − low "
                + ", ".join(f"{d:+.2f}" for d in diff)
                + " m/s²)"
            )
            if sorted(j for j, _ in mapping) != [0, 1, 2] or min(corr) < 0.5:
                report.warn(
                    f"imu merge: the high-g axes do not match the low-g axes clearly ({names}, correlation "
                    f"{', '.join(f'{c:.2f}' for c in corr)}): the merged boost accelerations are doubtful"
                )
            elif names != "x ← +x, y ← +y, z ← +z":
                report.warn(f"imu merge: the high-g IMU is mounted differently from the low-g IMU ({names})")
        offset_ms = 1e3 * float(
            np.median(t_high[np.clip(np.searchsorted(t_high, t_imu), 0, len(t_high) - 1)] - t_imu)
        )
        report.found.append(
            f"clocks: high-g samples are {offset_ms:+.1f} ms from the low-g ones (interpolated)"
        )
        accel = np.where(clipped[:, None], on_low, accel)
        report.found.append(
            f"imu merge: low-g clips at ±{clip:.4g} g on {int(clipped.sum())} of {len(t_imu)} samples; "
            f"high-g used there (peak {np.max(np.abs(acc_high)):.1f} g)"
        )
    elif clipped.any():
        report.warn(
            f"low-g accel clips at ±{clip:.4g} g on {int(clipped.sum())} samples and there is no high-g file"
        )
    gyro_raw = np.column_stack([cols["gx"], cols["gy"], cols["gz"]])
    gyro = gyro_raw * check_gyro_unit("lowg imu", gyro_raw, "°/s", report)
    axis, lean = pad_up_axis(accel)
    report.axis_note = (
        f"the low-g IMU's frame; on the pad its {axis} axis points up ({lean:.1f}° from vertical)"
    )
    report_pad_time("imu", t_imu, accel, report)

    # ----- barometer
    baro_t = baro_p = baro_temp = np.zeros(0)
    ref_height = np.zeros(0)
    if "barometer" in data:
        b = data["barometer"]
        bcols = {c: b[c] for c in ("pressure", "temperature", "altitude")}
        baro_t, bcols = clean_times("barometer", secs(b["tick"]), bcols, report)
        report.found.append(describe_timing("barometer", baro_t, report))
        baro_p = bcols["pressure"] * infer_pressure_scale("barometer", bcols["pressure"], report)
        baro_temp = bcols["temperature"]
        pad_alt = float(np.median(bcols["altitude"][: min(20, len(baro_t))]))
        ref_height = bcols["altitude"] - pad_alt
        report.found.append(
            f"reference: the board's barometric altitude, {pad_alt:.1f} m on the pad, taken as 0"
        )

    # ----- GPS
    gps_t = np.zeros(0)
    lat = lon = alt = np.zeros(0)
    sats = fix = np.zeros(0, dtype=np.int64)
    if "gps" in data:
        g = data["gps"]
        gcols = {c: g[c] for c in ("altitude", "latitude", "longitude", "siv_count")}
        gps_t, gcols = clean_times("gps", secs(g["tick"]), gcols, report)
        report.found.append(describe_timing("gps", gps_t, report))
        lat, lon = gcols["latitude"], gcols["longitude"]
        alt = gcols["altitude"] / 1000.0
        sats = gcols["siv_count"].astype(np.int64)
        fix = np.where((sats >= 4) & ((lat != 0) | (lon != 0)), 3, 0).astype(np.int64)
        report.found.append(
            f"gps: altitude in mm (pad {alt[0]:.1f} m MSL), {int((fix == 3).sum())} of {len(fix)} fixes "
            "with ≥ 4 satellites"
        )
        coords = np.concatenate([lat, lon]) * 1e4
        if len(coords) > 4 and np.all(np.abs(coords - np.round(coords)) < 1e-6):
            report.warn(
                "gps: latitude/longitude are rounded to 1e-4° (≈ 11 m): landing position to ±6 m at best"
            )
        if (fix == 0).any():
            report.warn(f"gps: {int((fix == 0).sum())} fixes with fewer than 4 satellites marked as no fix")
    else:
        report.warn("no GPS: landing position unavailable")

    log = SensorLog(
        imu_time_s=t_imu,
        accel_mps2=accel,
        gyro_rps=gyro,
        gps_time_s=gps_t,
        gps_lat_deg=lat,
        gps_lon_deg=lon,
        gps_alt_m=alt,
        gps_vel_ned_mps=np.full((len(gps_t), 3), np.nan),
        gps_fix_type=fix,
        gps_satellites=sats,
        baro_time_s=baro_t,
        baro_pressure_pa=baro_p,
        baro_temperature_c=baro_temp,
    )

    # ----- reference: barometric height on the baro clock, FSM state forward-filled onto it
    reference = OnboardReference.empty()
    if len(baro_t):
        state = phase_array([""] * len(baro_t))
        if "fsm" in data:
            f = data["fsm"]
            fcols = {c: f[c] for c in f if c.startswith("rocketState")}
            t_fsm, fcols = clean_times("fsm", secs(f["tick"]), fcols, report)
            codes = fcols["rocketState0"].astype(int)
            _report_fsm(t_fsm, fcols, report)
            phases = phase_array([FSM_TO_PHASE.get(int(c), "") for c in codes])
            idx = np.searchsorted(t_fsm, baro_t, side="right") - 1
            state = np.where(idx >= 0, phases[np.clip(idx, 0, None)], "").astype("<U8")
        else:
            report.warn("no fsm file: onboard phase events unavailable")
        nan = np.full(len(baro_t), np.nan)
        reference = OnboardReference(baro_t, ref_height, nan, nan.copy(), nan.copy(), state)
    check_reference(reference, report)
    return ImportedFlight(log=log, reference=reference, report=report)


def _report_fsm(t: np.ndarray, cols: dict[str, np.ndarray], report: ImportReport) -> None:
    """Transitions of state machine 0 (the reference), and where the other three disagree."""
    codes = cols["rocketState0"].astype(int)
    changes = [0, *(np.nonzero(np.diff(codes))[0] + 1).tolist()]
    name = lambda c: FSM_STATES[c] if 0 <= c < len(FSM_STATES) else f"state {c}"  # noqa: E731
    report.found.append("reference: fsm 0 " + ", ".join(f"{name(codes[i])} at {t[i]:.2f} s" for i in changes))
    for k in range(1, 4):
        other = cols.get(f"rocketState{k}")
        if other is None:
            continue
        other = other.astype(int)
        differ = other != codes
        if differ.any():
            report.warn(
                f"fsm: state machine {k} disagrees with machine 0 on {int(differ.sum())} of {len(codes)} "
                f"rows (ends in {name(int(other[-1]))}, machine 0 in {name(int(codes[-1]))})"
            )
