"""The estimator's bookkeeping between samples, as one numpy record with named fields.

Everything the causal filter remembers besides ``x`` and ``P`` — the previous IMU sample,
the pad means, the GPS origin, the phase detector, the events and the bad-input counters —
lives in one row of :data:`MEMORY_DTYPE`, so that the numba kernels read it by name
(``m.liftoff_s``) and the Python side can copy, pickle or inspect it.

Phase codes are the positions in :class:`estimator.state.Phase` (``PHASES[code]``).
"""

from __future__ import annotations

import math

import numpy as np

from estimator.state import Phase

PHASES: tuple[Phase, ...] = tuple(Phase)
PAD, BOOST, COAST, APOGEE, DROGUE, MAIN, LANDED = range(7)
YAW_DECOUPLED = 2
"""``yaw_aligned`` value: no heading, the horizontal channel is GPS-driven (estimator/eskf/fuse_gps.py)."""
BARO_SCALE_OFF, BARO_SCALE_LEARNING, BARO_SCALE_HELD = range(3)
"""``baro_scale_on``: k_baro not estimated (no GPS height yet), learnt, held (step.hold_baro_scale)."""
MAG_OFF, MAG_ON, MAG_GIVEN_UP = range(3)
"""``mag_on``: the magnetometer's states not started (no heading yet, or no magnetometer), fused, or
given up (its readings did not fit the model: fuse_mag.MAG_GIVE_UP_FRACTION)."""
assert PHASES[APOGEE] is Phase.APOGEE and PHASES[LANDED] is Phase.LANDED

MAX_STAGES = 8
"""At most this many burnouts are recorded."""
HISTORY_LEN = 2048
"""Past states kept for latency-compensated GPS fusion: ≥ 2 s at 1 kHz, 5 s at 400 Hz (a lagging
receiver's fix is up to gps_lag_max_s old, its derived velocity up to 1.5 s more)."""
HISTORY_COLS = 7
"""time_s, p_ned (3), v_ned (3)."""

COUNTERS: tuple[str, ...] = (
    "n_imu",
    "n_imu_nan",
    "n_imu_backwards",
    "n_imu_duplicate",
    "n_imu_gap",
    "n_accel_clipped",
    "n_gyro_clipped",
    "n_gps",
    "n_gps_fused",
    "n_gps_bad_fix",
    "n_gps_nan",
    "n_gps_rejected",
    "n_gps_reset",
    "n_gps_backwards",
    "n_baro",
    "n_baro_fused",
    "n_baro_nan",
    "n_baro_rejected",
    "n_baro_speed_gated",
    "n_static_fuse",
    "n_align_short_pad",
    "n_align_in_boost",
    "n_gps_2d",
    "n_baro_reset",
    "n_mag",
    "n_mag_fused",
    "n_mag_rejected",
    "n_mag_bad",
    "n_mag_given_up",
)
"""Counters reported to the user (see :attr:`Estimate.counters`)."""

_FIELDS: list[tuple] = [(name, np.int64) for name in COUNTERS] + [
    # --- alignment and the previous sample ---
    ("aligned", np.int64),
    ("align_n", np.int64),
    ("align_t0", np.float64),
    ("align_f_sum", np.float64, (3,)),
    ("align_w_sum", np.float64, (3,)),
    ("align_fn_sum", np.float64),
    ("align_fn_sq", np.float64),
    ("align_w_sq", np.float64, (3,)),
    ("static_accel_tol", np.float64),
    ("static_gyro_max", np.float64),
    ("landing_gyro_max", np.float64),
    ("f_flat_n", np.int64, (3,)),
    ("w_flat_n", np.int64, (3,)),
    ("f_abs_max", np.float64),
    ("w_abs_max", np.float64),
    ("w_first", np.float64, (3,)),
    ("gyro_moved", np.int64),
    ("first_t", np.float64),
    ("have_prev", np.int64),
    ("t_last", np.float64),
    ("w_prev", np.float64, (3,)),
    ("f_prev", np.float64, (3,)),
    ("f_ema", np.float64, (3,)),
    ("w_ema", np.float64, (3,)),
    ("g0", np.float64),
    ("earth_rate_n", np.float64, (3,)),
    ("gravity_from_gps", np.int64),
    ("yaw_known", np.int64),
    ("yaw_aligned", np.int64),
    # --- static windows ---
    ("st_n", np.int64),
    ("st_t0", np.float64),
    ("st_f_sum", np.float64, (3,)),
    ("st_w_sum", np.float64, (3,)),
    ("pad_bias_n", np.float64),
    # --- GNSS origin and bookkeeping ---
    ("origin_set", np.int64),
    ("origin_from_pad", np.int64),
    ("pad_gps_n", np.float64),
    ("pad_gps_sum", np.float64, (3,)),
    ("origin_ecef", np.float64, (3,)),
    ("origin_lat_rad", np.float64),
    ("origin_lon_rad", np.float64),
    ("origin_alt_m", np.float64),
    ("R_en", np.float64, (3, 3)),
    ("gps_last_accept_t", np.float64),
    ("gps_last_t", np.float64),
    ("gps_ref_t", np.float64),
    ("gps_ref_ne", np.float64, (2,)),
    ("gps_lag_s", np.float64),
    ("gps_lag_var_s2", np.float64),
    ("gps_lag_t", np.float64),
    # --- barometer ---
    ("pad_baro_n", np.float64),
    ("pad_baro_sum", np.float64),
    ("p0_pa", np.float64),
    ("t_pad_k", np.float64),
    ("baro_hold_until", np.float64),
    ("baro_bad_t0", np.float64),
    ("baro_bad_h0", np.float64),
    ("baro_gate_t0", np.float64),
    ("baro_fused_t", np.float64),
    ("baro_scatter", np.float64, (4,)),
    ("canopy_baro_z", np.float64),
    ("canopy_z_t", np.float64),
    ("canopy_cv", np.int64),
    ("baro_rate_h", np.float64),
    ("baro_rate_t", np.float64),
    ("baro_rate_mps", np.float64),
    ("baro_scale_on", np.int64),
    ("baro_scale_var", np.float64),
    ("gps_height_t", np.float64),
    # --- magnetometer ---
    ("mag_on", np.int64),
    ("yaw_from_mag", np.int64),
    ("mag_reject_ema", np.float64),
    ("mag_t", np.float64),
    # --- the rocket axis from the boost's thrust ---
    ("thrust_f_sum", np.float64, (3,)),
    ("thrust_f_n", np.int64),
    # --- history ring for delayed fusion ---
    ("hist_i", np.int64),
    ("hist_n", np.int64),
    # --- phases and events ---
    ("phase", np.int64),
    ("phase_cand_t", np.float64),
    ("phase_start_t", np.float64),
    ("liftoff_s", np.float64),
    ("n_burnout", np.int64),
    ("burnout_s", np.float64, (MAX_STAGES,)),
    ("apogee_s", np.float64),
    ("apogee_m", np.float64),
    ("max_alt_m", np.float64),
    ("max_alt_s", np.float64),
    ("drogue_s", np.float64),
    ("main_s", np.float64),
    ("landing_s", np.float64),
    ("main_cand_s", np.float64),
    ("main_cand_vd", np.float64),
    ("main_slow_t", np.float64),
    ("vd_ema", np.float64),
    ("vd_last", np.float64),
    ("vd_last_t", np.float64),
    ("land_start_t", np.float64),
    ("deploy_floor_mps2", np.float64),
    ("deploy_cand_t", np.float64),
    ("deploy_start_t", np.float64),
    ("deploy_shock_t", np.float64),
    ("gps_speed_mps", np.float64),
    ("gps_speed_t", np.float64),
    ("landing_n_m", np.float64),
    ("landing_e_m", np.float64),
    ("axial_prev", np.float64),
    ("drag_k_per_m", np.float64),
    ("pred_apogee_m", np.float64),
    ("pred_apogee_s", np.float64),
    ("pred_land_n_m", np.float64),
    ("pred_land_e_m", np.float64),
    ("pred_last_t", np.float64),
    ("max_speed_mps", np.float64),
    ("max_accel_mps2", np.float64),
    ("last_axial_mps2", np.float64),
    ("last_tilt_rad", np.float64),
]
MEMORY_DTYPE = np.dtype(_FIELDS, align=True)


def new_memory() -> np.ndarray:
    """A fresh one-row memory: counters 0, times and events NaN, phase PAD."""
    mem = np.zeros(1, dtype=MEMORY_DTYPE)
    for name in MEMORY_DTYPE.names:
        if MEMORY_DTYPE[name].base == np.float64:
            mem[0][name] = np.nan
    for name in (
        "earth_rate_n",
        "align_f_sum",
        "align_w_sum",
        "align_fn_sum",
        "align_fn_sq",
        "align_w_sq",
        "f_abs_max",
        "w_abs_max",
        "w_prev",
        "f_prev",
        "f_ema",
        "w_ema",
        "st_f_sum",
        "st_w_sum",
        "thrust_f_sum",
        "mag_reject_ema",
    ):
        mem[0][name] = 0.0
    for name in ("pad_bias_n", "pad_gps_n", "pad_gps_sum", "pad_baro_n", "pad_baro_sum", "max_speed_mps"):
        mem[0][name] = 0.0
    mem[0]["max_accel_mps2"] = 0.0
    mem[0]["max_alt_m"] = -np.inf
    mem[0]["drag_k_per_m"] = 0.0
    mem[0]["phase"] = PAD
    return mem


def counters(mem: np.ndarray) -> dict[str, int]:
    """The bad-input and fusion counters of a memory row, by name."""
    return {name: int(mem[0][name]) for name in COUNTERS}


def gps_origin_deg(mem: np.ndarray) -> tuple[float, float, float] | None:
    """The GNSS origin the local NED frame is measured from: (latitude °, longitude °, altitude m
    MSL) — the mean of the good pad fixes, or the first fix when the filter started in flight —
    or None before the first fix set it."""
    m = mem[0]
    if int(m["origin_set"]) != 1:
        return None
    return (
        math.degrees(float(m["origin_lat_rad"])),
        math.degrees(float(m["origin_lon_rad"])),
        float(m["origin_alt_m"]),
    )
