"""Headless estimation of a recording: tlog → :class:`~estimator.estimate.Estimate` → est.csv and its events.

``est.csv`` has exactly the columns of docs/contracts.md first —
``time_s,qw,qx,qy,qz,tilt_deg,roll_deg,pitch_deg,yaw_deg,north_m,east_m,down_m,vn_mps,ve_mps,vd_mps,phase`` —
then extra columns (uncertainties, the axial acceleration, the seed diagnostic, predictions),
one row per IMU sample from the first to the last, ``time_s`` the vehicle time unshifted.
``est.events.json`` beside it holds the events (absent = null, ``apogee_m`` above the pad).
"""

from __future__ import annotations

import json
import math
import os
from dataclasses import replace
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from estimator.config import EstimatorConfig
from estimator.eskf.params import FilterParams
from estimator.estimate import Estimate
from estimator.math.constants import STANDARD_GRAVITY_MPS2
from estimator.run import run
from estimator.state import EST_CSV_COLUMNS
from replay.csv_text import REPR, TEXT, CsvBlock

if TYPE_CHECKING:
    from estimator.calibration.fit import Calibration
    from replay.mavio.decode import DecodeStats
    from replay.mavio.sanity import ScreenCounts
    from replay.sim.rocket_config import RocketConfig

CSV_COLUMNS = EST_CSV_COLUMNS
"""The est.csv columns of docs/contracts.md, in order."""
EXTRA_COLUMNS = (
    "tilt_sigma_deg",
    "north_sigma_m",
    "east_sigma_m",
    "down_sigma_m",
    "vn_sigma_mps",
    "ve_sigma_mps",
    "vd_sigma_mps",
    "axial_accel_mps2",
    "seed_accel_mps2",
    "measured_accel_mps2",
    "predicted_apogee_m",
    "predicted_apogee_s",
    "predicted_landing_north_m",
    "predicted_landing_east_m",
)


def estimator_config_from_rocket(
    rocket: RocketConfig, *, axis: str | None = None, filter: str = "eskf", params: FilterParams | None = None
) -> EstimatorConfig:
    """What a rocket.toml tells the estimator: axis, azimuth, sensor noise, latencies, the seed's motor.

    Args:
        rocket: the rocket configuration.
        axis: overrides ``[sensors] axis`` (the ``--axis`` option).
        filter: ``eskf``, ``seed`` or ``gyro``.
        params: start from these instead of the defaults.
    """
    s = rocket.sensors
    base = params or FilterParams()
    g0 = STANDARD_GRAVITY_MPS2
    baro_sigma_m = max(0.5, 2.0 * s.baro.noise_pa / (1.0 * g0))
    p = replace(
        base,
        gyro_noise_rps_rthz=max(math.radians(s.gyro.noise_density_dps_per_rthz), 1e-5),
        accel_noise_mps2_rthz=max(s.accel.noise_density_mps2_per_rthz, 1e-4),
        gyro_bias_walk_rps_rts=max(
            math.radians(s.gyro.bias_random_walk_dps_per_rts), base.gyro_bias_walk_rps_rts
        ),
        accel_bias_walk_mps2_rts=max(s.accel.bias_random_walk_mps2_per_rts, base.accel_bias_walk_mps2_rts),
        accel_range_mps2=max(s.accel.range_g, s.accel.highg_range_g) * g0,  # a high-g part takes over
        gyro_range_rps=math.radians(s.gyro.range_dps),
        gps_delay_s=s.gps.latency_s,
        gps_pos_sigma_h_m=max(math.hypot(s.gps.horizontal_sigma_m, s.gps.drift_sigma_m), 0.5),
        gps_pos_sigma_v_m=max(math.hypot(s.gps.vertical_sigma_m, 1.5 * s.gps.drift_sigma_m), 1.0),
        gps_vel_sigma_mps=max(s.gps.velocity_sigma_mps, 0.05),
        baro_sigma_m=baro_sigma_m,
        baro_delay_s=s.baro.lag_s,
        pad_latitude_deg=rocket.launch.pad_lat_deg,
    )
    azimuth = rocket.launch.heading_deg if rocket.launch.inclination_deg >= 1.0 else None
    thrust, mass = _baseline_models(rocket)
    return EstimatorConfig(
        axis=axis or s.axis,
        launch_azimuth_deg=azimuth,
        launch_inclination_deg=rocket.launch.inclination_deg,
        filter=filter,
        params=p,
        thrust=thrust,
        mass=mass,
    )


def _baseline_models(rocket: RocketConfig):
    """The seed's F(t) and m(t) of the first stage (the diagnostic is for single-stage flights)."""
    from estimator.baseline.motor import LinearMass, PiecewiseThrustCurve

    stage = rocket.stages[0]
    upper_mass = sum(_stage_mass(st) for st in rocket.stages[1:])
    airframe = rocket.rocket.dry_mass_kg + upper_mass
    if stage.eng is not None:
        return stage.eng, stage.eng.mass_model(airframe_mass_kg=airframe)
    if stage.peak_thrust_n > 0 and stage.propellant_mass_kg > 0:
        curve = PiecewiseThrustCurve(
            peak_thrust_n=stage.peak_thrust_n,
            ramp_end_s=stage.ramp_end_s,
            hold_end_s=stage.hold_end_s,
            decay_n_per_s=stage.decay_n_per_s,
        )
        dry = max(stage.motor_dry_mass_kg, 0.0)
        mass = LinearMass(
            initial_kg=airframe + dry + stage.propellant_mass_kg,
            final_kg=airframe + dry,
            burnout_s=curve.burnout_s,
        )
        return curve, mass
    return None, None


def _stage_mass(stage) -> float:
    if stage.eng is not None:
        return stage.eng.total_mass_kg + stage.separation_mass_kg
    return max(stage.propellant_mass_kg, 0.0) + max(stage.motor_dry_mass_kg, 0.0) + stage.separation_mass_kg


def estimate_file(
    path: str | os.PathLike[str],
    *,
    config: EstimatorConfig | None = None,
    progress: bool = False,
    calibration: Calibration | None = None,
    stats: DecodeStats | None = None,
    screened: ScreenCounts | None = None,
) -> Estimate:
    """Read a tlog (:func:`replay.mavio.decode.read_sensor_log`), screen its samples as the ground
    station does (:func:`replay.mavio.sanity.screen_log`: a forged time, a value no sensor gives),
    and run the estimator over it, its IMU samples corrected by ``calibration`` first when one is
    given. ``stats`` and ``screened``, when given, are filled in with what the reader and the
    screen counted (``apogee estimate`` prints them).

    Raises:
        ValueError: the file holds no IMU data.
        OSError: the file cannot be read.
    """
    from replay.mavio.decode import read_sensor_log
    from replay.mavio.sanity import screen_log

    log = read_sensor_log(path, progress=progress, stats=stats)
    log, _ = screen_log(log, screened)
    if len(log.imu_time_s) == 0:
        raise ValueError(f"{path}: no IMU samples (HIGHRES_IMU, SCALED_IMU*, RAW_IMU) in the file")
    if calibration is not None:
        log = calibration.apply_to(log)
    bar = None
    callback = None
    if progress:
        from tqdm import tqdm

        bar = tqdm(total=100, desc="estimate", unit="%", leave=False, file=None)

        def callback(fraction: float) -> None:
            bar.n = round(100 * fraction)
            bar.refresh()

    try:
        return run(log, config=config, progress=callback)
    finally:
        if bar is not None:
            bar.close()


def _csv_columns(est: Estimate) -> tuple[list[np.ndarray], list[int]]:
    """est.csv's columns in order, each with its format (docs/contracts.md, :mod:`replay.csv_text`).

    ``time_s`` as Python's shortest round-trip ``repr``, the contract's other numbers to 9
    significant digits (``%.9g``), ``phase`` as text, the extras to 7; a non-finite number is an
    empty field (``time_s`` is always finite: run() keeps only finite times).
    """
    numeric = [
        est.q_nb[:, 0],
        est.q_nb[:, 1],
        est.q_nb[:, 2],
        est.q_nb[:, 3],
        est.tilt_deg,
        est.roll_deg,
        est.pitch_deg,
        est.yaw_deg,
        est.pos_ned_m[:, 0],
        est.pos_ned_m[:, 1],
        est.pos_ned_m[:, 2],
        est.vel_ned_mps[:, 0],
        est.vel_ned_mps[:, 1],
        est.vel_ned_mps[:, 2],
    ]
    extras = [
        est.tilt_sigma_deg,
        est.pos_sigma_m[:, 0],
        est.pos_sigma_m[:, 1],
        est.pos_sigma_m[:, 2],
        est.vel_sigma_mps[:, 0],
        est.vel_sigma_mps[:, 1],
        est.vel_sigma_mps[:, 2],
        est.axial_accel_mps2,
        est.seed_accel_mps2,
        est.measured_accel_mps2,
        est.predicted_apogee_m,
        est.predicted_apogee_s,
        est.predicted_landing_ne_m[:, 0],
        est.predicted_landing_ne_m[:, 1],
    ]
    columns = [est.time_s, *numeric, est.phase, *extras]
    kinds = [REPR] + [9] * len(numeric) + [TEXT] + [7] * len(extras)
    return columns, kinds


def write_estimate_csv(est: Estimate, path: str | os.PathLike[str]) -> tuple[Path, Path]:
    """Write ``est.csv`` (the contract's columns, then extras) and ``est.events.json`` beside it.

    The rows are formatted from the column arrays by one compiled pass, a block of rows at a
    time (:mod:`replay.csv_text`, byte for byte what Python's ``%.9g``/``repr`` give); lines end
    in CRLF, as Python's csv module writes them.

    Returns:
        ``(csv_path, events_path)``; the events file is ``<stem>.events.json``.
    """
    path = Path(path)
    events_path = path.with_name(path.stem + ".events.json")
    with open(path, "wb") as fh:
        fh.write((",".join(CSV_COLUMNS + EXTRA_COLUMNS) + "\r\n").encode())
        CsvBlock(*_csv_columns(est)).write(fh)
    with open(events_path, "w") as fh:
        json.dump(est.events.to_dict(), fh, indent=2)
        fh.write("\n")
    return path, events_path


def screened_line(stats: DecodeStats, screened: ScreenCounts) -> str:
    """What `apogee estimate` left out of the file before estimating, in one line."""
    forged = stats.ahead_of_clock + sum(screened.ahead.values())
    return (
        f"screened      {forged + sum(screened.out_of_range.values())} samples dropped "
        f"(time far ahead of the clock: {forged}; out of range: "
        + (", ".join(f"{k} {v}" for k, v in screened.out_of_range.items() if v) or "none")
        + f"); {stats.out_of_order} out of order, {stats.non_finite} not finite"
    )


def summary_lines(est: Estimate) -> list[str]:
    """The one-screen summary `apogee estimate` prints."""
    ev = est.events
    lines = [
        f"samples       {len(est)} IMU rows, {est.time_s[0]:.3f} → {est.time_s[-1]:.3f} s"
        if len(est)
        else "samples 0"
    ]
    lines.append(f"rocket axis   {_axis_text(est.rocket_axis_b)} (filter {est.filter})")
    lines.append(f"liftoff       {_t(ev.liftoff_s)}")
    lines.append("burnout       " + (", ".join(f"{b:.2f} s" for b in ev.burnout_s) if ev.burnout_s else "—"))
    if ev.apogee_m is not None:
        lines.append(f"apogee        {ev.apogee_m:.1f} m above the pad at {_t(ev.apogee_s)}")
    else:
        lines.append("apogee        —")
    lines.append(f"max speed     {est.max_speed_mps:.1f} m/s")
    lines.append(
        f"max accel     {est.max_accel_mps2:.1f} m/s² ({est.max_accel_mps2 / STANDARD_GRAVITY_MPS2:.1f} g)"
    )
    lines.append(f"drogue, main  {_t(ev.drogue_s)}, {_t(ev.main_s)}")
    if ev.landing_s is not None:
        lines.append(
            f"landing       {_t(ev.landing_s)} at {ev.landing_north_m:.1f} m N, "
            f"{ev.landing_east_m:.1f} m E of the pad"
        )
    else:
        lines.append("landing       —")
    bad = {k: v for k, v in est.counters.items() if v and k not in ("n_imu", "n_gps", "n_baro")}
    lines.append("counters      " + ", ".join(f"{k[2:]}={v}" for k, v in bad.items()))
    return lines


def _t(value: float | None) -> str:
    return "—" if value is None else f"{value:.2f} s"


def _axis_text(axis_b: np.ndarray) -> str:
    from estimator.rocket_axis import axis_name

    return axis_name(axis_b) if np.linalg.norm(axis_b) > 0 else "not detected"
