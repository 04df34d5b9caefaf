"""Real flights: Apogee's estimate against what the flight computer (or autopilot) computed itself.

For every real flight of ``../shared/data/real`` (the committed MIT cuts in ``tests/data`` when the
shared folder is absent):

- rocket flight computers (CATS, AltOS TeleMega and TeleMetrum, TARS): import → tlog →
  ``replay.mavio.decode.read_sensor_log`` → ``estimator.run.run`` — the same path the ground station
  replays — then apogee height vs the onboard maximum, phase event times vs the onboard states,
  the number of boosts (stages), tilt vs the onboard tilt where there is one, and our position at
  the last GPS fix vs that fix; and the GPS truth proxy (replay/gps_truth.py) where the fixes
  have an altitude: tilt vs the GPS flight-path tilt in coast above 100 m/s, height vs GPS height
  liftoff → apogee, our maximum height vs the GPS apogee — the same for the flight computer's own
  numbers beside ours, for scale;
- MAVLink tlogs with an autopilot's own ATTITUDE (dronekit radio log, ArduPilot SITL VTOL): our
  attitude vs the autopilot's, RMS of the rotation angle between them and of the roll, pitch and
  yaw differences.

Prints one table per kind and writes a PNG per flight into ``bench/out/``.

Run: ``python -m bench real_flights`` (or ``python -m bench.real_flights``).
"""

from __future__ import annotations

import argparse
import math
import sys
import time
import traceback
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
SHARED = REPO.parent / "shared" / "data" / "real"
TEST_DATA = REPO / "tests" / "data"
OUT = REPO / "bench" / "out"
EARTH_RADIUS_M = 6_371_000.0

ROCKET_FLIGHTS = (
    # name, format, shared inputs, committed-cut inputs
    ("CATS Hedy", "cats", [SHARED / "cats_hedy"], [TEST_DATA / "cats_hedy_cut"]),
    (
        "AltOS TeleMega Prometheus",
        "altos",
        [SHARED / "altos_prometheus" / "2022-06-24-serial-6583-flight-0003-TeleMega.csv"],
        [TEST_DATA / "altos_prometheus_cut" / "2022-06-24-serial-6583-flight-0003-TeleMega.csv.gz"],
    ),
    (
        "AltOS TeleMetrum Prometheus",
        "altos",
        [SHARED / "altos_prometheus" / "2022-06-24-serial-5115-flight-0001-TeleMetrum.csv"],
        [TEST_DATA / "altos_prometheus_cut" / "2022-06-24-serial-5115-flight-0001-TeleMetrum.csv.gz"],
    ),
    ("TARS Intrepid III", "tars", [SHARED / "tars_intrepid3"], []),
    (
        "AltOS TeleMega Kairos booster",
        "altos",
        [SHARED / "altos_kairos_booster" / "Kairos-Booster-March-TeleMega.csv"],
        [],  # no licence stated: read from the shared folder only, never committed
    ),
)
TLOGS = (
    (
        "dronekit radio log",
        SHARED / "tlog" / "dronekit_flight.tlog",
        TEST_DATA / "tlog" / "dronekit_flight_cut.tlog",
    ),
    ("ArduPilot SITL VTOL", SHARED / "tlog" / "uavlogviewer_vtol.tlog", None),
)
EVENTS = ("liftoff_s", "burnout_s", "apogee_s", "drogue_s", "main_s", "landing_s")


@dataclass
class RocketResult:
    name: str
    source: str
    variant: str = "default"
    ok: bool = False
    error: str = ""
    apogee_m: float = math.nan
    onboard_apogee_m: float = math.nan
    event_dt: dict[str, float | None] = field(default_factory=dict)
    ours_events: dict = field(default_factory=dict)
    onboard_events: dict = field(default_factory=dict)
    stages: int = 0
    onboard_stages: int = 0
    tilt_rms_deg: float | None = None
    last_fix_distance_m: float = math.nan
    descent_vd_rms_mps: float = math.nan
    """Under the parachute (drogue + 5 s to landing or the end): our vertical speed vs the onboard one
    (its d(height)/dt over 2 s where the flight computer gives none), RMS."""
    descent_vd_step_mps: float = math.nan
    """… and the largest change of our vertical speed between two rows (a height reset's kick)."""
    gps: object = None
    """Ours against the GPS truth proxy (replay.gps_truth.GpsComparison), None without 3-D fixes."""
    gps_onboard: object = None
    """The flight computer's own tilt and height against the same proxy."""
    baro_resets: int = 0
    attitude: bool = True
    seconds: float = 0.0
    warnings: int = 0
    png: str = ""


@dataclass
class AttitudeResult:
    name: str
    source: str
    ok: bool = False
    error: str = ""
    rows: int = 0
    imu_hz: float = math.nan
    imu_type: str = ""
    angle_rms_deg: float = math.nan
    angle_p95_deg: float = math.nan
    roll_rms_deg: float = math.nan
    pitch_rms_deg: float = math.nan
    yaw_rms_deg: float = math.nan
    tilt_rms_deg: float = math.nan
    peer_angle_rms_deg: float = math.nan
    """The autopilot's second estimator (AHRS2, DCM) vs its ATTITUDE (EKF): what two onboard
    estimators with the full-rate IMU disagree by, for scale."""
    peer_tilt_rms_deg: float = math.nan
    seconds: float = 0.0
    png: str = ""


# ----------------------------------------------------------------------------- helpers


def _first_existing(*candidates: list[Path]) -> tuple[list[Path], str] | None:
    for label, paths in zip(("shared", "cut"), candidates, strict=True):
        if paths and all(p.exists() for p in paths):
            return paths, label
    return None


def _euler_zyx_deg(q: np.ndarray) -> np.ndarray:
    """ZYX roll, pitch, yaw (°) of q_nb (w, x, y, z); the aerospace convention of ATTITUDE."""
    w, x, y, z = q[:, 0], q[:, 1], q[:, 2], q[:, 3]
    roll = np.arctan2(2 * (w * x + y * z), 1 - 2 * (x * x + y * y))
    pitch = np.arcsin(np.clip(2 * (w * y - z * x), -1.0, 1.0))
    yaw = np.arctan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))
    return np.degrees(np.column_stack([roll, pitch, yaw]))


def _wrap_deg(a: np.ndarray) -> np.ndarray:
    return (a + 180.0) % 360.0 - 180.0


def _angle_deg(p: np.ndarray, q: np.ndarray) -> np.ndarray:
    """Rotation angle between two stacks of unit quaternions (°)."""
    dot = np.abs(np.sum(p * q, axis=1))
    return np.degrees(2 * np.arccos(np.clip(dot, 0.0, 1.0)))


def _body_z_down_deg(p: np.ndarray, q: np.ndarray) -> np.ndarray:
    """Angle between the two attitudes' body z axes in NED (°): the tilt difference, yaw-free."""

    def z_axis(qq: np.ndarray) -> np.ndarray:
        w, x, y, z = qq[:, 0], qq[:, 1], qq[:, 2], qq[:, 3]
        return np.column_stack([2 * (x * z + w * y), 2 * (y * z - w * x), 1 - 2 * (x * x + y * y)])

    c = np.sum(z_axis(p) * z_axis(q), axis=1)
    return np.degrees(np.arccos(np.clip(c, -1.0, 1.0)))


def _ne_from(lat0: float, lon0: float, lat: np.ndarray, lon: np.ndarray) -> np.ndarray:
    """Local north/east (m) of lat/lon from an origin (equirectangular: < 1 mm error at a few km)."""
    north = np.radians(lat - lat0) * EARTH_RADIUS_M
    east = np.radians(lon - lon0) * EARTH_RADIUS_M * math.cos(math.radians(lat0))
    return np.column_stack([north, east])


def _rms(x: np.ndarray) -> float:
    x = x[np.isfinite(x)]
    return float(np.sqrt(np.mean(x**2))) if x.size else math.nan


def _fmt(value: float | None, spec: str = "+.2f") -> str:
    if value is None or (isinstance(value, float) and not math.isfinite(value)):
        return "—"
    return format(value, spec)


# ----------------------------------------------------------------------------- rocket flights


def rocket_flights(name: str, fmt: str, inputs: list[Path], label: str, workdir: Path) -> list[RocketResult]:
    """Import once and estimate with the default configuration (no per-flight tuning)."""
    from estimator.config import EstimatorConfig
    from replay.importers import import_flight, read_onboard_reference, write_imported_tlog
    from replay.mavio.decode import read_sensor_log

    t0 = time.perf_counter()
    flight = import_flight(fmt, inputs)
    slug = name.lower().replace(" ", "_")
    tlog = workdir / f"{slug}.tlog"
    write_imported_tlog(flight, tlog)
    log = read_sensor_log(tlog)
    ref = read_onboard_reference(tlog)
    seconds = time.perf_counter() - t0
    r = rocket_flight(name, label, flight, log, ref, EstimatorConfig(), slug)
    r.seconds += seconds
    return [r]


def rocket_flight(name, label, flight, log, ref, config, slug: str) -> RocketResult:
    from estimator.run import run
    from replay.importers import reference_events

    result = RocketResult(name=name, source=label)
    t0 = time.perf_counter()
    result.attitude = flight.report.attitude_available
    result.warnings = len(flight.report.warnings)
    onboard = reference_events(ref)
    result.onboard_events = onboard
    result.onboard_apogee_m = onboard["apogee_m"] if onboard["apogee_m"] is not None else math.nan
    result.onboard_stages = len(onboard["burnout_s"] or [])
    try:
        est = run(log, config=config)
    except Exception as exc:  # the bench reports a failure of the estimator, it does not hide it
        result.error = f"estimator failed: {type(exc).__name__}: {exc}"
        result.seconds = time.perf_counter() - t0
        traceback.print_exc(file=sys.stderr)
        return result
    ours = est.events.to_dict()
    result.ours_events = ours
    result.apogee_m = ours["apogee_m"] if ours["apogee_m"] is not None else math.nan
    result.stages = len(ours["burnout_s"] or [])
    for key in EVENTS:
        a, b = ours.get(key), onboard.get(key)
        if key == "burnout_s":
            a = a[0] if a else None
            b = b[0] if b else None
        result.event_dt[key] = (a - b) if (a is not None and b is not None) else None
    # tilt vs onboard tilt during the ascent (liftoff → apogee), where the flight computer gives one
    has_tilt = np.isfinite(ref.tilt_deg)
    if onboard["liftoff_s"] is not None and onboard["apogee_s"] is not None:
        has_tilt &= (ref.time_s >= onboard["liftoff_s"]) & (ref.time_s <= onboard["apogee_s"])
    if has_tilt.any() and result.attitude:
        idx = np.clip(np.searchsorted(est.time_s, ref.time_s[has_tilt]), 0, len(est.time_s) - 1)
        result.tilt_rms_deg = _rms(est.tilt_deg[idx] - ref.tilt_deg[has_tilt])
    # our position at the last GPS fix vs that fix (horizontal)
    good = log.gps_fix_type >= 2
    if good.any() and len(est.time_s):
        lat, lon, t_fix = log.gps_lat_deg[good], log.gps_lon_deg[good], log.gps_time_s[good]
        liftoff = ours["liftoff_s"]
        on_pad = t_fix < liftoff if liftoff is not None else np.zeros(len(t_fix), dtype=bool)
        origin = (lat[on_pad].mean(), lon[on_pad].mean()) if on_pad.any() else (lat[0], lon[0])
        ne_fix = _ne_from(origin[0], origin[1], lat[-1:], lon[-1:])[0]
        i = min(int(np.searchsorted(est.time_s, t_fix[-1])), len(est.time_s) - 1)
        result.last_fix_distance_m = float(np.hypot(*(est.pos_ned_m[i, :2] - ne_fix)))
    _descent_quality(result, est, ref, ours)
    result.gps, result.gps_onboard = _gps_proxy(log, est, ref, ours, onboard)
    result.ok = True
    result.seconds = time.perf_counter() - t0
    result.png = _plot_rocket(name, est, ref, ours, onboard, flight.report.attitude_available, slug)
    return result


def _gps_proxy(log, est, ref, ours: dict, onboard: dict):
    """Ours and the onboard estimate against the GPS proxy; the window (liftoff, burnout, apogee)
    from the onboard events where the flight computer gives them, else ours."""
    from replay.gps_truth import compare_to_gps

    fix = log.gps_fix_type >= 3
    if fix.sum() < 3:
        return None, None

    def event(key: str):
        value = onboard.get(key) if onboard.get(key) not in (None, []) else ours.get(key)
        return (value[0] if value else None) if isinstance(value, list) else value

    liftoff, burnout, apogee = event("liftoff_s"), event("burnout_s"), event("apogee_s")
    if liftoff is None or apogee is None:
        return None, None
    fixes = dict(
        gps_time_s=log.gps_time_s[fix],
        gps_lat_deg=log.gps_lat_deg[fix],
        gps_lon_deg=log.gps_lon_deg[fix],
        gps_alt_m=log.gps_alt_m[fix],
        liftoff_s=liftoff,
        coast_start_s=burnout if burnout is not None else liftoff,
        apogee_s=apogee,
    )
    theirs = None
    ours_vs = compare_to_gps(
        est_time_s=est.time_s, est_tilt_deg=est.tilt_deg, est_height_m=-est.pos_ned_m[:, 2], **fixes
    )
    if len(ref.time_s):
        theirs = compare_to_gps(
            est_time_s=ref.time_s, est_tilt_deg=ref.tilt_deg, est_height_m=ref.height_m, **fixes
        )
    return ours_vs, theirs


def gps_proxy_table(results: list[RocketResult]) -> str:
    head = (
        "| flight | tilt rms vs GPS path, ours / onboard (fix pairs) | height rms vs GPS, ours / onboard "
        "| max height ours / onboard / GPS apogee (m) | Δ ours vs GPS apogee |"
    )
    lines = [head, "|" + "---|" * 5]
    for r in results:
        if not r.ok or r.gps is None:
            continue
        g, o = r.gps, r.gps_onboard
        o_tilt = _fmt(o.tilt_rms_deg, ".1f") if o is not None else "—"
        o_h = _fmt(o.height_rms_m, ".0f") if o is not None else "—"
        o_max = _fmt(o.max_height_m, ".0f") if o is not None else "—"
        d = g.max_height_m - g.gps_apogee_m
        pct = 100 * d / g.gps_apogee_m if g.gps_apogee_m else math.nan
        lines.append(
            f"| {r.name} | {_fmt(g.tilt_rms_deg, '.1f')}° / {o_tilt}° ({g.tilt_pairs}) "
            f"| {_fmt(g.height_rms_m, '.0f')} / {o_h} m | {_fmt(g.max_height_m, '.0f')} / {o_max} / "
            f"{_fmt(g.gps_apogee_m, '.0f')} | {_fmt(d, '+.0f')} m ({_fmt(pct, '+.1f')} %) |"
        )
    return "\n".join(lines)


def _onboard_vertical_speed(ref) -> np.ndarray:
    """The flight computer's vertical speed (m/s up); where it gives none, the slope of its height
    over 2 s (a least-squares line through the samples within ±1 s)."""
    v = np.asarray(ref.vertical_speed_mps, dtype=np.float64)
    if len(v) and np.isfinite(v).mean() >= 0.8:
        return v
    t, h = np.asarray(ref.time_s), np.asarray(ref.height_m)
    out = np.full(len(t), np.nan)
    lo = np.searchsorted(t, t - 1.0)
    hi = np.searchsorted(t, t + 1.0)
    for i in range(len(t)):
        tt, hh = t[lo[i] : hi[i]], h[lo[i] : hi[i]]
        ok = np.isfinite(hh)
        if ok.sum() >= 3:
            out[i] = np.polyfit(tt[ok], hh[ok], 1)[0]
    return out


def _descent_quality(result: RocketResult, est, ref, ours: dict) -> None:
    result.baro_resets = int(est.counters.get("n_baro_reset", 0))
    if ours["drogue_s"] is None or not len(ref.time_s):
        return
    end = min(
        ours["landing_s"] if ours["landing_s"] is not None else math.inf,
        float(est.time_s[-1]),
        float(ref.time_s[-1]),
    )
    s = (est.time_s > ours["drogue_s"] + 5.0) & (est.time_s < end)
    if s.sum() < 10:
        return
    ref_v = _onboard_vertical_speed(ref)
    finite = np.isfinite(ref_v)
    ours_v = -est.vel_ned_mps[s, 2]
    onboard_v = np.interp(est.time_s[s], ref.time_s[finite], ref_v[finite])
    result.descent_vd_rms_mps = _rms(ours_v - onboard_v)
    result.descent_vd_step_mps = float(np.abs(np.diff(ours_v)).max())


def _plot_rocket(name, est, ref, ours, onboard, attitude: bool, slug: str) -> str:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(3, 1, figsize=(11, 9), sharex=True)
    axes[0].plot(est.time_s, -est.pos_ned_m[:, 2], label="Apogee (ours)")
    axes[0].plot(ref.time_s, ref.height_m, "--", label="onboard")
    axes[0].set_ylabel("height above pad (m)")
    axes[1].plot(est.time_s, -est.vel_ned_mps[:, 2], label="Apogee (ours)")
    if np.isfinite(ref.vertical_speed_mps).any():
        axes[1].plot(ref.time_s, ref.vertical_speed_mps, "--", label="onboard")
    ref_vz = ref.vertical_speed_mps
    if np.isnan(ref_vz).mean() > 0.2 and len(ref.time_s) > 10:
        # the flight computer's speed is missing in places: show the slope of its height instead
        ref_vz = np.gradient(ref.height_m, ref.time_s)
        ref_vz = np.convolve(ref_vz, np.ones(9) / 9, mode="same")
        axes[1].plot(ref.time_s, ref_vz, ":", linewidth=0.8, label="onboard d(height)/dt")
    axes[1].set_ylabel("vertical speed (m/s)")
    axes[2].plot(est.time_s, est.tilt_deg, label="Apogee (ours)" + ("" if attitude else " — no usable gyro"))
    if np.isfinite(ref.tilt_deg).any():
        axes[2].plot(ref.time_s, ref.tilt_deg, "--", label="onboard")
    axes[2].set_ylabel("tilt (°)")
    axes[2].set_xlabel("vehicle time (s)")
    for key, colour in zip(EVENTS, ("g", "m", "r", "c", "b", "k"), strict=True):
        for events, style in ((ours, "-"), (onboard, ":")):
            value = events.get(key)
            values = value if isinstance(value, list) else [value]
            for v in values:
                if v is not None:
                    for ax in axes:
                        ax.axvline(v, color=colour, linestyle=style, linewidth=0.8, alpha=0.7)
    for ax, ours_y, ref_y in (
        (axes[0], -est.pos_ned_m[:, 2], ref.height_m),
        (axes[1], -est.vel_ned_mps[:, 2], ref_vz),
    ):
        finite = ref_y[np.isfinite(ref_y)]
        if finite.size:
            lo, hi = float(finite.min()), float(finite.max())
            span = max(hi - lo, 1.0)
            if np.nanmin(ours_y) < lo - span or np.nanmax(ours_y) > hi + span:
                ax.set_ylim(lo - 0.3 * span, hi + 0.3 * span)
                ax.text(0.01, 0.05, "ours leaves the plot", transform=ax.transAxes, color="C0", fontsize=8)
    for ax in axes:
        ax.grid(True, alpha=0.3)
        ax.legend(loc="upper right", fontsize=8)
    fig.suptitle(f"{name}: Apogee vs onboard (event lines: solid ours, dotted onboard)")
    fig.tight_layout()
    OUT.mkdir(parents=True, exist_ok=True)
    path = OUT / f"real_{slug}.png"
    fig.savefig(path, dpi=90)
    plt.close(fig)
    return str(path.relative_to(REPO))


# ----------------------------------------------------------------------------- autopilot tlogs


def attitude_flight(name: str, path: Path, label: str) -> AttitudeResult:
    from estimator.run import run
    from replay.mavio.decode import DecodeStats, read_sensor_log, read_vehicle_attitude

    result = AttitudeResult(name=name, source=label)
    t0 = time.perf_counter()
    stats = DecodeStats()
    log = read_sensor_log(path, stats=stats)
    result.imu_type = stats.imu_source or ""
    if len(log.imu_time_s) > 1:
        result.imu_hz = 1.0 / float(np.median(np.diff(log.imu_time_s)))
    t_att, q_att = read_vehicle_attitude(path)
    try:
        est = run(log)
    except Exception as exc:
        result.error = f"estimator failed: {type(exc).__name__}: {exc}"
        result.seconds = time.perf_counter() - t0
        traceback.print_exc(file=sys.stderr)
        return result
    from estimator.estimate import ROW_PRE_ALIGN

    aligned = est.row_kind != ROW_PRE_ALIGN
    inside = (t_att >= est.time_s[aligned][0]) & (t_att <= est.time_s[-1]) if aligned.any() else t_att < 0
    t_cmp, q_ref = t_att[inside], q_att[inside]
    idx = np.clip(np.searchsorted(est.time_s, t_cmp), 0, len(est.time_s) - 1)
    q_ours = est.q_nb[idx]
    result.rows = int(len(t_cmp))
    if result.rows:
        angle = _angle_deg(q_ours, q_ref)
        result.angle_rms_deg = _rms(angle)
        result.angle_p95_deg = float(np.percentile(angle, 95))
        e_ours, e_ref = _euler_zyx_deg(q_ours), _euler_zyx_deg(q_ref)
        d = _wrap_deg(e_ours - e_ref)
        result.roll_rms_deg, result.pitch_rms_deg, result.yaw_rms_deg = (_rms(d[:, k]) for k in range(3))
        result.tilt_rms_deg = _rms(_body_z_down_deg(q_ours, q_ref))
        result.png = _plot_attitude(name, t_cmp, e_ours, e_ref)
    result.peer_angle_rms_deg, result.peer_tilt_rms_deg = _ahrs2_vs_attitude(path)
    result.ok = True
    result.seconds = time.perf_counter() - t0
    return result


def _ahrs2_vs_attitude(path: Path) -> tuple[float, float]:
    """RMS rotation angle and tilt difference (°) of AHRS2 against ATTITUDE, matched by record time
    (AHRS2 carries no vehicle time stamp)."""
    from estimator.math.euler import quat_from_euler
    from replay.mavio.tlog import read_tlog

    att_t, att, ahrs_t, ahrs = [], [], [], []
    for record in read_tlog(path, types={"ATTITUDE", "AHRS2"}):
        msg = record.msg
        if (msg.get_srcSystem(), msg.get_srcComponent()) != (1, 1):
            continue
        target_t, target = (att_t, att) if msg.get_type() == "ATTITUDE" else (ahrs_t, ahrs)
        target_t.append(record.timestamp_us * 1e-6)
        target.append((msg.roll, msg.pitch, msg.yaw))
    if len(att) < 2 or len(ahrs) < 2:
        return math.nan, math.nan
    att_t_arr, ahrs_t_arr = np.asarray(att_t), np.asarray(ahrs_t)
    idx = np.clip(np.searchsorted(att_t_arr, ahrs_t_arr), 1, len(att_t_arr) - 1)
    prev_closer = np.abs(att_t_arr[idx - 1] - ahrs_t_arr) < np.abs(att_t_arr[idx] - ahrs_t_arr)
    idx = idx - prev_closer.astype(int)
    close = np.abs(att_t_arr[idx] - ahrs_t_arr) < 0.05
    a = np.asarray(att)[idx[close]]
    b = np.asarray(ahrs)[close]
    qa = quat_from_euler(a[:, 0], a[:, 1], a[:, 2])
    qb = quat_from_euler(b[:, 0], b[:, 1], b[:, 2])
    return _rms(_angle_deg(qa, qb)), _rms(_body_z_down_deg(qa, qb))


def _plot_attitude(name: str, t: np.ndarray, ours: np.ndarray, ref: np.ndarray) -> str:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(3, 1, figsize=(11, 8), sharex=True)
    for k, label in enumerate(("roll", "pitch", "yaw")):
        axes[k].plot(t, ours[:, k], ".", markersize=2, label="Apogee (ours)")
        axes[k].plot(t, ref[:, k], ".", markersize=2, label="autopilot ATTITUDE")
        axes[k].set_ylabel(f"{label} (°)")
        axes[k].grid(True, alpha=0.3)
        axes[k].legend(loc="upper right", fontsize=8)
    axes[2].set_xlabel("vehicle time (s)")
    fig.suptitle(f"{name}: Apogee attitude vs the autopilot's")
    fig.tight_layout()
    OUT.mkdir(parents=True, exist_ok=True)
    slug = name.lower().replace(" ", "_")
    path = OUT / f"real_{slug}.png"
    fig.savefig(path, dpi=90)
    plt.close(fig)
    return str(path.relative_to(REPO))


# ----------------------------------------------------------------------------- pad length

PAD_LENGTHS_S = (0.3, 3.0)
"""Pad data before liftoff in the simulated check: as short as the real logs, and comfortable."""


def pad_length_check() -> list[str]:
    """The simulator's two-stage flight with a real log's short pad and with a long one, through
    the CATS files and importer: is the pad length what separates the real flights from the sims?"""
    from estimator.run import run
    from replay.importers import import_flight, write_imported_tlog
    from replay.importers.cats import write_cats
    from replay.mavio.decode import read_sensor_log
    from replay.sim.simulate import simulate

    lines = [
        "| pad before liftoff | apogee ours / truth (m) | Δ apogee | boosts ours / truth | burnouts ours "
        "| truth |",
        "|---|---|---|---|---|---|",
    ]
    import tempfile

    for pad_s in PAD_LENGTHS_S:
        sim = simulate("two-stage", seed=0, imu_rate_hz=100.0, pad_time_s=pad_s)
        with tempfile.TemporaryDirectory() as tmp:
            write_cats(sim.log, Path(tmp) / "cats", time_shift_s=-sim.truth.events["liftoff_s"])
            flight = import_flight("cats", [Path(tmp) / "cats"])
            write_imported_tlog(flight, Path(tmp) / "f.tlog")
            est = run(read_sensor_log(Path(tmp) / "f.tlog"))
        shift = flight.report.time_offset_s - sim.truth.events["liftoff_s"]
        truth_apo = sim.truth.events["apogee_m"]
        ours_apo = est.events.apogee_m if est.events.apogee_m is not None else math.nan
        truth_b = [b + shift for b in sim.truth.events["burnout_s"]]
        ours_b = ", ".join(f"{b:.2f}" for b in est.events.burnout_s)
        lines.append(
            f"| {pad_s:g} s | {_fmt(ours_apo, '.0f')} / {truth_apo:.0f} "
            f"| {_fmt(ours_apo - truth_apo, '+.0f')} m | {len(est.events.burnout_s)} / {len(truth_b)} "
            f"| {ours_b} | {', '.join(f'{b:.2f}' for b in truth_b)} |"
        )
    return lines


# ----------------------------------------------------------------------------- tables


def _events_text(events: dict) -> str:
    parts = []
    for key, value in events.items():
        if isinstance(value, list):
            parts.append(f"{key}=[{', '.join(f'{v:.2f}' for v in value)}]")
        elif value is not None:
            parts.append(f"{key}={value:.2f}")
    return " ".join(parts)


def rocket_table(results: list[RocketResult]) -> str:
    head = (
        "| flight | data | estimator | apogee ours / onboard (m) | Δ apogee | Δt liftoff | Δt burnout "
        "| Δt apogee | Δt drogue | Δt main | Δt landing | boosts ours/onboard | tilt rms vs onboard, ascent "
        "| at last fix | descent v_d rms vs onboard / max step / baro resets | attitude |"
    )
    lines = [head, "|" + "---|" * 16]
    for r in results:
        if not r.ok:
            lines.append(f"| {r.name} | {r.source} | {r.variant} | {r.error} |" + " |" * 12)
            continue
        d_apo = r.apogee_m - r.onboard_apogee_m
        pct = 100 * d_apo / r.onboard_apogee_m if math.isfinite(r.onboard_apogee_m) else math.nan
        dts = " | ".join(
            _fmt(r.event_dt.get(k), "+.2f") + (" s" if r.event_dt.get(k) is not None else "") for k in EVENTS
        )
        lines.append(
            f"| {r.name} | {r.source} | {r.variant} "
            f"| {_fmt(r.apogee_m, '.0f')} / {_fmt(r.onboard_apogee_m, '.0f')} "
            f"| {_fmt(d_apo, '+.0f')} m ({_fmt(pct, '+.1f')} %) | {dts} | {r.stages}/{r.onboard_stages} "
            f"| {_fmt(r.tilt_rms_deg, '.1f')} | {_fmt(r.last_fix_distance_m, '.0f')} m "
            f"| {_fmt(r.descent_vd_rms_mps, '.1f')} m/s / {_fmt(r.descent_vd_step_mps, '.1f')} m/s / "
            f"{r.baro_resets} "
            f"| {'yes' if r.attitude else 'no gyro'} |"
        )
    return "\n".join(lines)


def attitude_table(results: list[AttitudeResult]) -> str:
    head = (
        "| tlog | data | IMU stream | IMU rate | compared rows | angle rms (p95) | roll rms | pitch rms "
        "| yaw rms | tilt rms | peer: AHRS2 vs ATTITUDE angle / tilt rms |"
    )
    lines = [head, "|" + "---|" * 11]
    for r in results:
        if not r.ok:
            lines.append(f"| {r.name} | {r.source} | {r.error} |" + " |" * 8)
            continue
        lines.append(
            f"| {r.name} | {r.source} | {r.imu_type} | {_fmt(r.imu_hz, '.1f')} Hz | {r.rows} "
            f"| {_fmt(r.angle_rms_deg, '.1f')}° ({_fmt(r.angle_p95_deg, '.1f')}°) "
            f"| {_fmt(r.roll_rms_deg, '.1f')}° | {_fmt(r.pitch_rms_deg, '.1f')}° "
            f"| {_fmt(r.yaw_rms_deg, '.1f')}° | {_fmt(r.tilt_rms_deg, '.1f')}° "
            f"| {_fmt(r.peer_angle_rms_deg, '.1f')}° / {_fmt(r.peer_tilt_rms_deg, '.1f')}° |"
        )
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m bench.real_flights", description=__doc__.splitlines()[0])
    parser.add_argument(
        "--cuts", action="store_true", help="use the committed cuts even when the shared data exists"
    )
    parser.add_argument("--no-sim", action="store_true", help="skip the simulated pad-length check (~1 min)")
    args = parser.parse_args(argv)
    import tempfile

    rockets: list[RocketResult] = []
    with tempfile.TemporaryDirectory() as tmp:
        for name, fmt, shared, cut in ROCKET_FLIGHTS:
            found = _first_existing([], cut) if args.cuts else _first_existing(shared, cut)
            if found is None:
                print(f"{name}: data not found, skipped", file=sys.stderr)
                continue
            paths, label = found
            print(f"{name}: {label} data …", file=sys.stderr, flush=True)
            try:
                rockets.extend(rocket_flights(name, fmt, paths, label, Path(tmp)))
            except Exception as exc:
                traceback.print_exc(file=sys.stderr)
                rockets.append(RocketResult(name=name, source=label, error=f"{type(exc).__name__}: {exc}"))
    tlogs: list[AttitudeResult] = []
    for name, shared, cut in TLOGS:
        path, label = (shared, "shared") if shared.exists() and not args.cuts else (cut, "cut")
        if path is None or not path.exists():
            print(f"{name}: data not found, skipped", file=sys.stderr)
            continue
        print(f"{name}: {label} data …", file=sys.stderr, flush=True)
        try:
            tlogs.append(attitude_flight(name, path, label))
        except Exception as exc:
            traceback.print_exc(file=sys.stderr)
            tlogs.append(AttitudeResult(name=name, source=label, error=f"{type(exc).__name__}: {exc}"))

    print("Rocket flights: Apogee's estimate vs the flight computer's own (Δ = ours − onboard)")
    print(rocket_table(rockets))
    for r in rockets:
        if r.ok:
            print(f"  {r.name} [{r.variant}]: ours {_events_text(r.ours_events)}")
            if r.variant == "default":
                print(f"  {r.name}: onboard {_events_text(r.onboard_events)}")
            print(f"  {r.name} [{r.variant}]: {r.warnings} import warnings; {r.seconds:.1f} s; plot {r.png}")
    print()
    print(
        "GPS truth proxy (3-D fixes): tilt vs the flight path in coast above 100 m/s, height vs GPS "
        "height liftoff → apogee, max height vs the GPS apogee"
    )
    print(gps_proxy_table(rockets))
    print()
    print("Autopilot tlogs: Apogee's attitude vs the autopilot's ATTITUDE (at the ATTITUDE times)")
    print(attitude_table(tlogs))
    for r in tlogs:
        if r.ok:
            print(f"  {r.name}: {r.seconds:.1f} s; plot {r.png}")
    if not args.no_sim:
        print()
        print(
            "Pad length: the simulated two-stage flight through the CATS files, with a real log's short pad"
        )
        print("\n".join(pad_length_check()))
    return 0


if __name__ == "__main__":
    sys.exit(main())
