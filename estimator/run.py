"""The headless estimator: a whole :class:`~estimator.samples.SensorLog` in, an :class:`Estimate` out.

The per-sample loop is one numba kernel (:func:`run_kernel`) that merges the IMU, GPS and
baro streams in vehicle-time order (IMU first on ties, as :meth:`SensorLog.samples` does)
and calls the same step kernels as the live :class:`~estimator.filter.Estimator`, writing
into preallocated columns. Hindsight used here (allowed headless, docs/contracts.md): the rows
before the pad alignment completed are back-filled with the first aligned state.

There is one row per IMU sample with a finite, increasing time stamp (samples whose time
goes backwards or repeats are counted and dropped; samples with NaN readings keep the
previous state).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import replace

import numpy as np

from estimator.config import EstimatorConfig
from estimator.eskf.columns import Inputs, Outputs, inputs_from_log, new_cursor, new_outputs
from estimator.eskf.filter_state import FilterState, new_filter_state
from estimator.eskf.memory import MAG_OFF, MAG_ON, PHASES, counters, gps_origin_deg
from estimator.eskf.output import imu_row
from estimator.eskf.params import FilterParams
from estimator.eskf.state_layout import BA_I, DBA_I, DKB_I, DMB_I, DMN_I, DSG_I, KB_I, MB_I, MN_I, SG_I
from estimator.eskf.step import baro_step, gps_step
from estimator.estimate import ROW_HELD, ROW_NONE, ROW_PRE_ALIGN, ROW_STATE, Estimate, FlightEvents
from estimator.jit import njit
from estimator.math.euler import euler_from_quat
from estimator.samples import SensorLog


@njit(cache=True)
def run_kernel(state: FilterState, inputs: Inputs, out: Outputs, cursor: np.ndarray, imu_stop: int) -> None:
    """Run the filter over the merged streams from ``cursor`` (:data:`~estimator.eskf.columns.CURSOR_DTYPE`)
    up to IMU row ``imu_stop`` (exclusive), in vehicle-time order, IMU first on ties; resumable (for
    progress reporting). After the last IMU row, the streams' tails."""
    c = cursor[0]
    imu, gps, baro = inputs.imu, inputs.gps, inputs.baro
    n_imu = imu.time_s.shape[0]
    n_gps = gps.time_s.shape[0]
    n_baro = baro.time_s.shape[0]
    i, j, k = c.imu, c.gps, c.baro
    while i < imu_stop:
        ti = imu.time_s[i]
        tg = gps.time_s[j] if j < n_gps else math.inf
        tb = baro.time_s[k] if k < n_baro else math.inf
        if j < n_gps and (tg < ti or math.isnan(tg)) and not (tb < tg):
            gps_step(state, gps, j, out.gps_fuse[j])
            j += 1
        elif k < n_baro and (tb < ti or math.isnan(tb)):
            baro_step(state, tb, baro.pressure_pa[k], out.baro_fuse[k])
            k += 1
        else:
            imu_row(state, imu, i, inputs.thrust, out, cursor)
            i += 1
    if imu_stop >= n_imu:
        while j < n_gps:
            gps_step(state, gps, j, out.gps_fuse[j])
            j += 1
        while k < n_baro:
            baro_step(state, baro.time_s[k], baro.pressure_pa[k], out.baro_fuse[k])
            k += 1
    c.imu = i
    c.gps = j
    c.baro = k


def run(
    log: SensorLog,
    *,
    config: EstimatorConfig | None = None,
    progress: Callable[[float], None] | None = None,
    hindsight: bool = True,
) -> Estimate:
    """Estimate attitude, trajectory, phases and events of a whole flight.

    Hindsight (headless only, docs/contracts.md allows it): the sensor errors the flight itself makes
    observable — the accelerometer bias (separated from the pad tilt by the boost) and the
    roll-axis gyro scale factor (observable once the rocket tumbles under its parachute) —
    are taken from a first causal pass and the flight is estimated again starting from them.
    The live :class:`~estimator.filter.Estimator` equals ``run(..., hindsight=False)``.

    Args:
        log: the flight's samples (any order within a stream is tolerated: backwards and
            repeated time stamps are counted and skipped).
        config: what is known about the flight (axis, launch azimuth, filter kind, params).
        progress: called with the fraction done (0..1) now and then.
        hindsight: allow the second pass described above.

    Returns:
        An :class:`Estimate` (columns, events, counters).
    """
    config = config or EstimatorConfig()
    if config.filter == "seed":
        from estimator.baseline.first_order_filter import run_first_order  # (its import: only for it)

        return run_first_order(log, config=config, progress=progress)
    if not hindsight or config.filter != "eskf":
        return _run_once(log, config, progress)
    half = None if progress is None else (lambda f: progress(0.5 * f))
    state, cursor, out = _pass(log, config, half)
    landed = cursor[0]["landed"] == 1
    x_end, P_end = (out.landed_x, out.landed_P) if landed else (state.x, state.P)
    liftoff_s = FlightEvents.from_memory(state.mem).liftoff_s
    refined = _hindsight_params(config.kernel_params(), liftoff_s, x_end, P_end, int(state.mem[0]["mag_on"]))
    if refined is None:
        if progress is not None:
            progress(1.0)
        return _assemble(log, config, state, cursor, out)
    first_counters = counters(state.mem)
    del state, cursor, out, x_end, P_end  # the first pass's columns are not kept (memory)
    second = None if progress is None else (lambda f: progress(0.5 + 0.5 * f))
    est = _run_once(log, replace(config, params=refined), second)
    # a safety net: a second pass that disagrees with the sensors more than the first is not kept
    rejected_first = first_counters["n_gps_rejected"] + first_counters["n_baro_rejected"]
    rejected_second = est.counters["n_gps_rejected"] + est.counters["n_baro_rejected"]
    if rejected_second > 1.5 * rejected_first + 20:
        return _run_once(log, config, None)  # the first pass again (deterministic), assembled
    return est


def _hindsight_params(
    params: FilterParams, liftoff_s: float | None, x: np.ndarray, P: np.ndarray, mag_on: int = MAG_OFF
) -> FilterParams | None:
    """Initial accelerometer bias, roll-axis scale and barometer scale from a first pass, when it
    learnt them; and the Earth's field and the hard iron, when the magnetometer was fused (``mag_on``):
    the second pass then has its heading on the pad (fuse_mag), if they leave one.

    ``liftoff_s`` is the first pass's liftoff; ``x``, ``P`` its state at landing (before any
    static update on the ground, where the rocket lies at an unknown attitude) or at the end of
    the data.
    """
    if liftoff_s is None or not np.all(np.isfinite(x)):
        return None
    changes: dict[str, float] = {}
    sg_sigma = math.sqrt(max(P[DSG_I, DSG_I], 0.0))
    if params.estimate_gyro_scale > 0.5 and sg_sigma < 0.5 * params.gyro_scale_sigma0:
        changes["gyro_scale0"] = float(x[SG_I])
        changes["gyro_scale_sigma0"] = max(2.0 * sg_sigma, 1e-4)
    ba_sigma = np.sqrt(np.maximum(np.diag(P)[DBA_I : DBA_I + 3], 0.0))
    if np.all(ba_sigma < 0.5 * params.accel_bias_sigma0_mps2):
        changes["accel_bias_x0_mps2"] = float(x[BA_I])
        changes["accel_bias_y0_mps2"] = float(x[BA_I + 1])
        changes["accel_bias_z0_mps2"] = float(x[BA_I + 2])
        changes["accel_bias_sigma0_mps2"] = max(2.0 * float(ba_sigma.max()), 0.02)
    kb_sigma = math.sqrt(max(P[DKB_I, DKB_I], 0.0))
    if kb_sigma < 0.5 * params.baro_scale_sigma0:
        changes["baro_scale0"] = float(x[KB_I])
        changes["baro_scale_sigma0"] = max(2.0 * kb_sigma, 0.002)
    if mag_on == MAG_ON and params.use_magnetometer > 0.5:
        sigma_h = np.sqrt(np.maximum(np.diag(P)[DMB_I : DMB_I + 3], 0.0))
        sigma_mn = float(np.sqrt(np.maximum(np.diag(P)[DMN_I : DMN_I + 3], 0.0)).max())
        for k, axis in enumerate("xyz"):
            changes[f"mag_hard_iron_{axis}0_gauss"] = float(x[MB_I + k])
            changes[f"mag_hard_iron_sigma_{axis}0_gauss"] = max(2.0 * float(sigma_h[k]), 0.005)
        for k, axis in enumerate("ned"):
            changes[f"mag_field_{axis}0_gauss"] = float(x[MN_I + k])
        changes["mag_field_sigma0_gauss"] = max(2.0 * sigma_mn, 0.005)
    return replace(params, **changes) if changes else None


def _run_once(log: SensorLog, config: EstimatorConfig, progress) -> Estimate:
    """One causal pass, assembled into an :class:`Estimate`."""
    return _assemble(log, config, *_pass(log, config, progress))


def _start(log: SensorLog, config: EstimatorConfig) -> tuple[FilterState, Inputs, Outputs, np.ndarray]:
    """run_kernel's arguments before a pass: a new filter, the log's columns, empty outputs, the cursor."""
    inputs = inputs_from_log(log, config)
    out = new_outputs(len(inputs.imu.time_s), len(inputs.gps.time_s), len(inputs.baro.time_s))
    return new_filter_state(config), inputs, out, new_cursor()


def native_calls() -> list[tuple[Callable, tuple]]:
    """The kernel this module calls from Python, with arguments as :func:`_pass` makes them
    (for :mod:`estimator.native.build`)."""
    from estimator.synthetic import synthetic_flight

    return [(run_kernel, (*_start(synthetic_flight(), EstimatorConfig(axis="+x")), 0))]


def _pass(log: SensorLog, config: EstimatorConfig, progress) -> tuple[FilterState, np.ndarray, Outputs]:
    """One causal pass over the log: the filter state at the end, the cursor, the output columns."""
    state, inputs, out, cursor = _start(log, config)
    n = len(inputs.imu.time_s)
    chunk = n if progress is None else max(20_000, n // 50)
    stop = 0
    while True:
        stop = min(n, stop + chunk)
        run_kernel(state, inputs, out, cursor, stop)
        if progress is not None:
            progress(stop / n if n else 1.0)
        if stop >= n:
            break
    return state, cursor, out


def _assemble(
    log: SensorLog, config: EstimatorConfig, state: FilterState, cursor: np.ndarray, out: Outputs
) -> Estimate:
    """The :class:`Estimate` from a run's columns: held rows filled from the previous state row, the
    rows before the alignment back-filled from the first aligned one (hindsight), ROW_NONE dropped."""
    kind = out.kind
    first = int(cursor[0]["first_aligned_row"])
    # NaN samples hold the previous state row's state
    held = np.flatnonzero(kind == ROW_HELD)
    if len(held):
        state_rows = np.flatnonzero(kind == ROW_STATE)
        j = np.searchsorted(state_rows, held) - 1  # the last state row before each held one
        has = j >= 0
        dst, src = held[has], state_rows[j[has]]
        for arr in (out.q, out.pos, out.vel, out.phase, out.tilt, out.axial, out.predicted):
            arr[dst] = arr[src]
        for arr in (out.att_cov, out.sigma, out.seed):
            arr[dst] = arr[src]
    if first >= 0:
        pre = np.flatnonzero(kind[:first] == ROW_PRE_ALIGN)
        for arr in (out.q, out.phase, out.tilt, out.att_cov, out.sigma):
            arr[pre] = arr[first]
        out.pos[pre] = 0.0
        out.vel[pre] = 0.0
    keep = kind != ROW_NONE
    if first < 0:
        keep &= False  # never aligned: no state to report
    elif keep.all():
        keep = slice(None)  # every row: views, not copies
    q = out.q[keep]
    euler = np.degrees(euler_from_quat(q)) if len(q) else np.zeros((0, 3))
    patt = out.att_cov[keep]
    cov = np.empty((len(patt), 3, 3))
    cov[:, 0, 0], cov[:, 0, 1], cov[:, 0, 2] = patt[:, 0], patt[:, 1], patt[:, 2]
    cov[:, 1, 0], cov[:, 1, 1], cov[:, 1, 2] = patt[:, 1], patt[:, 3], patt[:, 4]
    cov[:, 2, 0], cov[:, 2, 1], cov[:, 2, 2] = patt[:, 2], patt[:, 4], patt[:, 5]
    phase_names = np.array([p.value for p in PHASES])
    mem = state.mem
    return Estimate(
        time_s=np.asarray(log.imu_time_s, dtype=np.float64)[keep],
        q_nb=q,
        pos_ned_m=out.pos[keep],
        vel_ned_mps=out.vel[keep],
        phase=phase_names[out.phase[keep]],
        tilt_deg=np.degrees(out.tilt[keep, 0]),
        tilt_sigma_deg=np.degrees(out.tilt[keep, 1]),
        roll_deg=euler[:, 0],
        pitch_deg=euler[:, 1],
        yaw_deg=euler[:, 2],
        axial_accel_mps2=out.axial[keep],
        predicted_apogee_m=out.predicted[keep, 0],
        predicted_apogee_s=out.predicted[keep, 1],
        predicted_landing_ne_m=out.predicted[keep, 2:4],
        attitude_cov_rad2=cov,
        pos_sigma_m=out.sigma[keep, :3],
        vel_sigma_mps=out.sigma[keep, 3:],
        row_kind=kind[keep],
        events=FlightEvents.from_memory(mem),
        counters=counters(mem),
        rocket_axis_b=state.axis_b.copy(),
        filter=config.filter,
        seed_accel_mps2=out.seed[keep, 0],
        measured_accel_mps2=out.seed[keep, 1],
        gps_time_s=np.asarray(log.gps_time_s, dtype=np.float64),
        gps_fuse=out.gps_fuse,
        baro_time_s=np.asarray(log.baro_time_s, dtype=np.float64),
        baro_fuse=out.baro_fuse,
        max_speed_mps=float(mem[0]["max_speed_mps"]),
        max_accel_mps2=float(mem[0]["max_accel_mps2"]),
        attitude_available=gyro_moves(log.gyro_rps),
        origin_deg=gps_origin_deg(mem),
    )


def gyro_moves(gyro_rps: np.ndarray) -> bool:
    """Whether a gyro stream carries attitude: some axis takes more than one value over its finite rows."""
    w = np.asarray(gyro_rps, dtype=np.float64)
    w = w[np.all(np.isfinite(w), axis=1)] if w.ndim == 2 else w[:0]
    return bool(len(w) > 1 and np.any(np.ptp(w, axis=0) > 0.0))


__all__ = ["run", "run_kernel"]
