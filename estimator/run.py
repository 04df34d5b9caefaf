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
from dataclasses import dataclass, field, replace

import numpy as np
from numba import njit
from numpy.typing import NDArray

from estimator.config import EstimatorConfig
from estimator.eskf.fuse_gps import GPS_ROWS
from estimator.eskf.fuse_static import STATIC_ROWS
from estimator.eskf.memory import (
    HISTORY_COLS,
    HISTORY_LEN,
    LANDED,
    MAX_STAGES,
    PHASES,
    counters,
    new_memory,
)
from estimator.eskf.params import FilterParams
from estimator.eskf.state_layout import (
    BA_I,
    BG_I,
    DBA_I,
    DP_I,
    DSG_I,
    DTHETA_I,
    DV_I,
    NE,
    NX,
    P_I,
    Q_I,
    SG_I,
    V_I,
)
from estimator.eskf.step import (
    IMU_ALIGNED,
    IMU_NOT_ALIGNED,
    IMU_OK,
    IMU_SKIP_NAN,
    baro_step,
    gps_step,
    imu_step,
    state_summary,
)
from estimator.math import nbmath
from estimator.math.euler import euler_from_quat
from estimator.samples import SensorLog
from estimator.state import EVENT_KEYS, Phase

FloatArray = NDArray[np.float64]

ROW_NONE = 0
"""No row (time went backwards, repeated, or is NaN)."""
ROW_STATE = 1
ROW_HELD = 2
"""A NaN sample: the state of the previous row, held."""
ROW_PRE_ALIGN = 3
"""Before the pad alignment: back-filled with the first aligned state."""


def _opt(value: float) -> float | None:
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
        m = mem[0]
        n = min(int(m["n_burnout"]), MAX_STAGES)
        return cls(
            liftoff_s=_opt(m["liftoff_s"]),
            burnout_s=[float(v) for v in m["burnout_s"][:n]],
            apogee_s=_opt(m["apogee_s"]),
            apogee_m=_opt(m["apogee_m"]),
            drogue_s=_opt(m["drogue_s"]),
            main_s=_opt(m["main_s"]),
            landing_s=_opt(m["landing_s"]),
            landing_north_m=_opt(m["landing_n_m"]),
            landing_east_m=_opt(m["landing_e_m"]),
        )

    def to_dict(self) -> dict[str, float | list[float] | None]:
        """The est.events.json object, keys in docs/contracts.md's order."""
        return {key: getattr(self, key) for key in EVENT_KEYS}


@dataclass(frozen=True)
class Estimate:
    """A flight's estimate as columns, one row per IMU sample (see the module docstring)."""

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

    def __len__(self) -> int:
        return len(self.time_s)


@njit(cache=True)
def axial_accel_row(x, f_m, w_m, axis_b, mem, t, thrust_t, thrust_over_mass, out) -> None:
    """out = (seed axial acceleration, measured axial acceleration) (m/s²), one row of the diagnostic.

    Implements: a_seed = [T/m a − ω×v_b + g_b]·a (the seed's (thrust + Coriolis + gravity)/m) and
    a_meas = [f − b_a − ω×v_b + g_b]·a, with v_b = Rᵀ v, g_b = Rᵀ (0, 0, g), ω = ω_m − b_g.
    """
    R = np.empty((3, 3))
    nbmath.q_to_R(x[Q_I : Q_I + 4], R)
    v_b = np.empty(3)
    nbmath.mat_t_vec(R, x[V_I : V_I + 3], v_b)
    g0 = mem[0].g0
    w = np.empty(3)
    for c in range(3):
        w[c] = w_m[c] - x[BG_I + c]
    wxv0 = w[1] * v_b[2] - w[2] * v_b[1]
    wxv1 = w[2] * v_b[0] - w[0] * v_b[2]
    wxv2 = w[0] * v_b[1] - w[1] * v_b[0]
    common = -(wxv0 * axis_b[0] + wxv1 * axis_b[1] + wxv2 * axis_b[2])
    common += g0 * (R[2, 0] * axis_b[0] + R[2, 1] * axis_b[1] + R[2, 2] * axis_b[2])
    f_axial = 0.0
    for c in range(3):
        f_axial += (f_m[c] - x[BA_I + c]) * axis_b[c]
    out[1] = f_axial + common
    liftoff = mem[0].liftoff_s
    if thrust_t.shape[0] > 1 and math.isfinite(liftoff) and t >= liftoff:
        out[0] = np.interp(t - liftoff, thrust_t, thrust_over_mass) + common
    else:
        out[0] = math.nan


@njit(cache=True)
def run_kernel(
    imu_t,
    imu_f,
    imu_w,
    gps_t,
    gps_lat,
    gps_lon,
    gps_alt,
    gps_vel,
    gps_fix,
    gps_sats,
    gps_hacc,
    gps_vacc,
    gps_velacc,
    baro_t,
    baro_p,
    x,
    P,
    mem,
    hist,
    prm,
    axis_b,
    azimuth_rad,
    cursor,
    imu_stop,
    out_kind,
    out_q,
    out_p,
    out_v,
    out_phase,
    out_sum,
    out_axial,
    out_pred,
    out_patt,
    out_sig,
    out_seed,
    thrust_t,
    thrust_over_mass,
    gps_res,
    baro_res,
    snap_x,
    snap_P,
):
    """Run the filter over the merged streams from ``cursor = [i_imu, i_gps, i_baro, first_aligned_row]``
    up to IMU index ``imu_stop``; resumable (for progress reporting). Returns the cursor."""
    n_imu = imu_t.shape[0]
    n_gps = gps_t.shape[0]
    n_baro = baro_t.shape[0]
    i, j, k = cursor[0], cursor[1], cursor[2]
    static_res = np.zeros((STATIC_ROWS, 4))
    ws_m = np.empty((4, 3, 3))
    ws_v = np.empty((18, 4))
    summ = np.empty(5)
    vel = np.empty(3)
    last_row_t = -math.inf if cursor[4] == 0 else imu_t[cursor[5]]
    while i < imu_stop:
        ti = imu_t[i]
        tg = gps_t[j] if j < n_gps else math.inf
        tb = baro_t[k] if k < n_baro else math.inf
        if j < n_gps and (tg < ti or math.isnan(tg)) and not (tb < tg):
            for c in range(3):
                vel[c] = gps_vel[j, c]
            gps_step(
                x,
                P,
                mem,
                hist,
                prm,
                tg,
                gps_lat[j],
                gps_lon[j],
                gps_alt[j],
                vel,
                gps_fix[j],
                gps_sats[j],
                gps_hacc[j],
                gps_vacc[j],
                gps_velacc[j],
                gps_res[j],
            )
            j += 1
            continue
        if k < n_baro and (tb < ti or math.isnan(tb)):
            baro_step(x, P, mem, hist, prm, tb, baro_p[k], baro_res[k])
            k += 1
            continue
        phase_before = mem[0].phase
        code = imu_step(
            x, P, mem, hist, prm, axis_b, azimuth_rad, ti, imu_f[i], imu_w[i], static_res, ws_m, ws_v
        )
        if mem[0].phase == LANDED and phase_before != LANDED and cursor[6] == 0:
            snap_x[:] = x  # the state at landing, before static updates on the ground
            snap_P[:, :] = P
            cursor[6] = 1
        kind = 0
        if code in (IMU_OK, IMU_ALIGNED):
            kind = ROW_STATE
        elif code == IMU_NOT_ALIGNED:
            kind = ROW_PRE_ALIGN
        elif code == IMU_SKIP_NAN and math.isfinite(ti) and ti > last_row_t:
            kind = ROW_HELD if mem[0].aligned == 1 else ROW_PRE_ALIGN
        out_kind[i] = kind
        if kind != 0:
            last_row_t = ti
            cursor[4] = 1
            cursor[5] = i
        if kind in (ROW_STATE, ROW_HELD):
            if code == IMU_ALIGNED and cursor[3] < 0:
                cursor[3] = i
            for c in range(4):
                out_q[i, c] = x[Q_I + c]
            for c in range(3):
                out_p[i, c] = x[P_I + c]
                out_v[i, c] = x[V_I + c]
                out_sig[i, c] = math.sqrt(max(P[DP_I + c, DP_I + c], 0.0))
                out_sig[i, 3 + c] = math.sqrt(max(P[DV_I + c, DV_I + c], 0.0))
            out_phase[i] = mem[0].phase
            state_summary(x, P, axis_b, summ)
            out_sum[i, 0] = summ[0]
            out_sum[i, 1] = summ[1]
            out_axial[i] = mem[0].last_axial_mps2
            axial_accel_row(x, imu_f[i], imu_w[i], axis_b, mem, ti, thrust_t, thrust_over_mass, out_seed[i])
            out_pred[i, 0] = mem[0].pred_apogee_m
            out_pred[i, 1] = mem[0].pred_apogee_s
            out_pred[i, 2] = mem[0].pred_land_n_m
            out_pred[i, 3] = mem[0].pred_land_e_m
            out_patt[i, 0] = P[DTHETA_I, DTHETA_I]
            out_patt[i, 1] = P[DTHETA_I, DTHETA_I + 1]
            out_patt[i, 2] = P[DTHETA_I, DTHETA_I + 2]
            out_patt[i, 3] = P[DTHETA_I + 1, DTHETA_I + 1]
            out_patt[i, 4] = P[DTHETA_I + 1, DTHETA_I + 2]
            out_patt[i, 5] = P[DTHETA_I + 2, DTHETA_I + 2]
        i += 1
    # the streams' tails after the last IMU sample
    if imu_stop >= n_imu:
        while j < n_gps:
            for c in range(3):
                vel[c] = gps_vel[j, c]
            gps_step(
                x,
                P,
                mem,
                hist,
                prm,
                gps_t[j],
                gps_lat[j],
                gps_lon[j],
                gps_alt[j],
                vel,
                gps_fix[j],
                gps_sats[j],
                gps_hacc[j],
                gps_vacc[j],
                gps_velacc[j],
                gps_res[j],
            )
            j += 1
        while k < n_baro:
            baro_step(x, P, mem, hist, prm, baro_t[k], baro_p[k], baro_res[k])
            k += 1
    cursor[0] = i
    cursor[1] = j
    cursor[2] = k
    return cursor


def _column(log: SensorLog, name: str, m: int) -> FloatArray:
    value = getattr(log, name, None)
    if value is None:
        return np.full(m, np.nan)
    return np.ascontiguousarray(value, dtype=np.float64)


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
        from estimator.baseline.first_order_filter import run_first_order

        return run_first_order(log, config=config, progress=progress)
    if not hindsight or config.filter != "eskf":
        return _run_once(log, config, progress)
    half = None if progress is None else (lambda f: progress(0.5 * f))
    first, x_end, P_end = _run_once(log, config, half, want_state=True)
    refined = _hindsight_params(config.kernel_params(), first, x_end, P_end)
    if refined is None:
        if progress is not None:
            progress(1.0)
        return first
    second = None if progress is None else (lambda f: progress(0.5 + 0.5 * f))
    est = _run_once(log, replace(config, params=refined), second)
    # a safety net: a second pass that disagrees with the sensors more than the first is not kept
    rejected_first = first.counters["n_gps_rejected"] + first.counters["n_baro_rejected"]
    rejected_second = est.counters["n_gps_rejected"] + est.counters["n_baro_rejected"]
    if rejected_second > 1.5 * rejected_first + 20:
        return first
    return est


def _hindsight_params(
    params: FilterParams, first: Estimate, x: np.ndarray, P: np.ndarray
) -> FilterParams | None:
    """Initial accelerometer bias and roll-axis scale from a first pass, when it learnt them.

    ``x``, ``P`` are the first pass's state at landing (before any static update on the ground,
    where the rocket lies at an unknown attitude) or at the end of the data.
    """
    if first.events.liftoff_s is None or not np.all(np.isfinite(x)):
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
    return replace(params, **changes) if changes else None


def _run_once(log, config, progress, want_state: bool = False):
    params = config.kernel_params()
    prm = params.to_record()
    n = len(log.imu_time_s)
    m = len(log.gps_time_s)
    kb = len(log.baro_time_s)
    imu_t = np.ascontiguousarray(log.imu_time_s, dtype=np.float64)
    imu_f = np.ascontiguousarray(log.accel_mps2, dtype=np.float64)
    imu_w = np.ascontiguousarray(log.gyro_rps, dtype=np.float64)
    x = np.zeros(NX)
    x[Q_I] = 1.0
    P = np.eye(NE)
    mem = new_memory()
    hist = np.zeros((HISTORY_LEN, HISTORY_COLS))
    axis_b = config.axis_b()
    out_kind = np.zeros(n, dtype=np.int8)
    out_q = np.full((n, 4), np.nan)
    out_p = np.full((n, 3), np.nan)
    out_v = np.full((n, 3), np.nan)
    out_phase = np.zeros(n, dtype=np.int64)
    out_sum = np.full((n, 2), np.nan)
    out_axial = np.full(n, np.nan)
    out_pred = np.full((n, 4), np.nan)
    out_patt = np.full((n, 6), np.nan)
    out_sig = np.full((n, 6), np.nan)
    gps_res = np.full((m, GPS_ROWS, 4), np.nan)
    baro_res = np.full((kb, 4), np.nan)
    cursor = np.array([0, 0, 0, -1, 0, 0, 0], dtype=np.int64)
    snap_x = np.zeros(NX)
    snap_P = np.zeros((NE, NE))
    args = (
        imu_t,
        imu_f,
        imu_w,
        np.ascontiguousarray(log.gps_time_s, dtype=np.float64),
        np.ascontiguousarray(log.gps_lat_deg, dtype=np.float64),
        np.ascontiguousarray(log.gps_lon_deg, dtype=np.float64),
        np.ascontiguousarray(log.gps_alt_m, dtype=np.float64),
        np.ascontiguousarray(log.gps_vel_ned_mps, dtype=np.float64).reshape(m, 3),
        np.ascontiguousarray(log.gps_fix_type, dtype=np.float64),
        np.ascontiguousarray(log.gps_satellites, dtype=np.float64),
        _column(log, "gps_h_acc_m", m),
        _column(log, "gps_v_acc_m", m),
        _column(log, "gps_vel_acc_mps", m),
        np.ascontiguousarray(log.baro_time_s, dtype=np.float64),
        np.ascontiguousarray(log.baro_pressure_pa, dtype=np.float64),
        x,
        P,
        mem,
        hist,
        prm,
        axis_b,
        config.azimuth_rad(),
    )
    out_seed = np.full((n, 2), np.nan)
    thrust_t, thrust_over_mass = thrust_table(config)
    outs = (
        out_kind,
        out_q,
        out_p,
        out_v,
        out_phase,
        out_sum,
        out_axial,
        out_pred,
        out_patt,
        out_sig,
        out_seed,
    )
    chunk = n if progress is None else max(20_000, n // 50)
    stop = 0
    while True:
        stop = min(n, stop + chunk)
        run_kernel(*args, cursor, stop, *outs, thrust_t, thrust_over_mass, gps_res, baro_res, snap_x, snap_P)
        if progress is not None:
            progress(stop / n if n else 1.0)
        if stop >= n:
            break
    est = _assemble(log, config, mem, axis_b, cursor, outs, gps_res, baro_res)
    if want_state and cursor[6] == 1:
        return est, snap_x, snap_P
    return (est, x, P) if want_state else est


def _assemble(log, config, mem, axis_b, cursor, outs, gps_res, baro_res) -> Estimate:
    out_kind, out_q, out_p, out_v, out_phase, out_sum, out_axial, out_pred, out_patt, out_sig, out_seed = outs
    first = int(cursor[3])
    # NaN samples hold the previous row's state
    held = np.flatnonzero(out_kind == ROW_HELD)
    for i in held:
        prev = i - 1
        while prev >= 0 and out_kind[prev] not in (ROW_STATE,):
            prev -= 1
        if prev >= 0:
            for arr in (
                out_q,
                out_p,
                out_v,
                out_phase,
                out_sum,
                out_axial,
                out_pred,
                out_patt,
                out_sig,
                out_seed,
            ):
                arr[i] = arr[prev]
    if first >= 0:
        pre = np.flatnonzero(out_kind[:first] == ROW_PRE_ALIGN)
        for arr in (out_q, out_phase, out_sum, out_patt, out_sig):
            arr[pre] = arr[first]
        out_p[pre] = 0.0
        out_v[pre] = 0.0
    keep = out_kind != ROW_NONE
    if first < 0:
        keep &= False  # never aligned: no state to report
    q = out_q[keep]
    euler = np.degrees(euler_from_quat(q)) if len(q) else np.zeros((0, 3))
    patt = out_patt[keep]
    cov = np.empty((len(patt), 3, 3))
    cov[:, 0, 0], cov[:, 0, 1], cov[:, 0, 2] = patt[:, 0], patt[:, 1], patt[:, 2]
    cov[:, 1, 0], cov[:, 1, 1], cov[:, 1, 2] = patt[:, 1], patt[:, 3], patt[:, 4]
    cov[:, 2, 0], cov[:, 2, 1], cov[:, 2, 2] = patt[:, 2], patt[:, 4], patt[:, 5]
    phase_names = np.array([p.value for p in PHASES])
    time_s = np.asarray(log.imu_time_s, dtype=np.float64)[keep]
    est_axis = axis_b.copy()
    seed_acc, meas_acc = out_seed[keep, 0], out_seed[keep, 1]
    return Estimate(
        time_s=time_s,
        q_nb=q,
        pos_ned_m=out_p[keep],
        vel_ned_mps=out_v[keep],
        phase=phase_names[out_phase[keep]],
        tilt_deg=np.degrees(out_sum[keep, 0]),
        tilt_sigma_deg=np.degrees(out_sum[keep, 1]),
        roll_deg=euler[:, 0],
        pitch_deg=euler[:, 1],
        yaw_deg=euler[:, 2],
        axial_accel_mps2=out_axial[keep],
        predicted_apogee_m=out_pred[keep, 0],
        predicted_apogee_s=out_pred[keep, 1],
        predicted_landing_ne_m=out_pred[keep, 2:4],
        attitude_cov_rad2=cov,
        pos_sigma_m=out_sig[keep, :3],
        vel_sigma_mps=out_sig[keep, 3:],
        row_kind=out_kind[keep],
        events=FlightEvents.from_memory(mem),
        counters=counters(mem),
        rocket_axis_b=est_axis,
        filter=config.filter,
        seed_accel_mps2=seed_acc,
        measured_accel_mps2=meas_acc,
        gps_time_s=np.asarray(log.gps_time_s, dtype=np.float64),
        gps_fuse=gps_res,
        baro_time_s=np.asarray(log.baro_time_s, dtype=np.float64),
        baro_fuse=baro_res,
        max_speed_mps=float(mem[0]["max_speed_mps"]),
        max_accel_mps2=float(mem[0]["max_accel_mps2"]),
        attitude_available=gyro_moves(log.gyro_rps),
    )


def gyro_moves(gyro_rps: np.ndarray) -> bool:
    """Whether a gyro stream carries attitude: some axis takes more than one value over its finite rows."""
    w = np.asarray(gyro_rps, dtype=np.float64)
    w = w[np.all(np.isfinite(w), axis=1)] if w.ndim == 2 else w[:0]
    return bool(len(w) > 1 and np.any(np.ptp(w, axis=0) > 0.0))


def thrust_table(config: EstimatorConfig) -> tuple[np.ndarray, np.ndarray]:
    """The seed's T(t)/m(t) on a 2 ms grid from liftoff (empty without a thrust model)."""
    if config.thrust is None or config.mass is None:
        return np.zeros(1), np.zeros(1)
    grid = np.arange(0.0, 60.0, 0.002)
    thrust = np.asarray(config.thrust.thrust_n(grid), dtype=np.float64)
    mass = np.asarray(config.mass.mass_kg(grid), dtype=np.float64)
    return grid, thrust / mass


__all__ = ["Estimate", "FlightEvents", "Phase", "run", "run_kernel"]
