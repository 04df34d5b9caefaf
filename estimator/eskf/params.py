"""The filter's tuning, noise model and gates in one frozen dataclass, :class:`FilterParams`.

Every field carries its unit in its name. Gates are in standard deviations (σ) as in PX4
EKF2 (``test_ratio = y² / (gate² · S)``, accepted when ``test_ratio <= 1``). The numba
kernels read the same fields by name from :meth:`FilterParams.to_record` (a one-row numpy
record), so there is one source of truth and no positional packing.

Defaults describe a BMI088-class IMU, a u-blox-class GNSS receiver at 5–10 Hz and an
MS5611-class barometer; change them per flight with ``dataclasses.replace``.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, fields

import numpy as np

ATTITUDE_FIRST_ORDER = 0
"""Attitude model: the seed's A = I + Δt/2·Ω(ω), then normalised."""
ATTITUDE_MIDPOINT = 1
"""Attitude model: q ⊗ Exp(ω̄ Δt) with ω̄ the mid-point (mean of two samples) rate."""
ATTITUDE_CONING = 2
"""Attitude model: mid-point exponential plus the two-sample coning term Δt²/12 · ω₀ × ω₁."""


@dataclass(frozen=True, slots=True)
class FilterParams:
    """Noise densities, initial uncertainties, gates and phase thresholds of the estimator."""

    # --- IMU noise model (process noise) ---
    gyro_noise_rps_rthz: float = 3.0e-4
    """Gyro white noise density (rad/s/√Hz); BMI088: 0.014 °/s/√Hz ≈ 2.4e-4."""
    accel_noise_mps2_rthz: float = 2.0e-3
    """Accelerometer white noise density (m/s²/√Hz); BMI088: 175 µg/√Hz ≈ 1.7e-3."""
    accel_noise_flight_mps2_rthz: float = 0.05
    """Accelerometer noise density after liftoff (m/s²/√Hz): vibration, sculling, lever arm."""
    accel_noise_boost_mps2_rthz: float = 0.3
    """Accelerometer noise density while a motor burns (m/s²/√Hz): its buzz, ≈ 1.5 m/s² RMS at 400 Hz."""
    gyro_noise_flight_rps_rthz: float = 1.0e-3
    """Gyro noise density after liftoff (rad/s/√Hz): vibration and the mid-point rule's truncation."""
    gyro_bias_walk_rps_rts: float = 2.0e-5
    """Gyro bias random walk (rad/s/√s)."""
    accel_bias_walk_mps2_rts: float = 2.0e-4
    """Accelerometer bias random walk (m/s²/√s)."""
    gyro_scale_walk_rts: float = 1.0e-5
    """Roll-axis gyro scale factor random walk (1/√s)."""
    baro_bias_walk_m_rts: float = 0.2
    """Barometric altitude bias random walk (m/√s)."""
    baro_scale_walk_rts: float = 1.0e-4
    """Barometric scale error random walk (1/√s): a lapse rate other than the ISA's makes the scale
    change with height."""

    # --- initial uncertainties (1σ) ---
    tilt_sigma0_rad: float = math.radians(2.0)
    yaw_sigma_known_rad: float = math.radians(10.0)
    """Heading 1σ when the launch azimuth is configured."""
    launch_azimuth_sigma_rad: float = math.radians(1.0)
    """1σ of the configured launch azimuth (the direction the rail leans), fused on the pad."""
    yaw_sigma_unknown_rad: float = math.radians(10.0)
    """Heading 1σ held while no azimuth is known: the heading is then a guess that GPS is not
    compared with horizontally until the in-flight reset from GPS velocity (fuse_gps) turns the
    whole solution onto the right heading; a small σ keeps the linearisation valid until then."""
    gyro_bias_sigma0_rps: float = math.radians(0.3)
    accel_bias_sigma0_mps2: float = 0.1
    gyro_scale_sigma0: float = 0.003
    accel_bias_x0_mps2: float = 0.0
    """Initial accelerometer bias, body x (m/s²): 0, a calibration, or the hindsight pass's estimate."""
    accel_bias_y0_mps2: float = 0.0
    accel_bias_z0_mps2: float = 0.0
    gyro_scale0: float = 0.0
    """Initial roll-axis gyro scale factor: 0, a calibration, or the hindsight pass's estimate."""
    baro_bias_sigma0_m: float = 2.0
    baro_scale_sigma0: float = 0.06
    """1σ of the barometer's scale error, from the first 3-D GPS fix fused (without GPS heights it is
    not estimated): the ISA's error on days 10–30 K off it."""
    baro_scale0: float = 0.0
    """Initial barometer scale error: 0, or the hindsight pass's estimate."""
    estimate_gyro_scale: float = 1.0
    """1 = estimate the roll-axis gyro scale factor, 0 = hold it at 0."""

    # --- attitude model ---
    attitude_model: float = float(ATTITUDE_CONING)
    """ATTITUDE_FIRST_ORDER (0), ATTITUDE_MIDPOINT (1) or ATTITUDE_CONING (2)."""

    # --- alignment ---
    align_time_s: float = 1.0
    """The filter starts after this long of still pad data (s)."""
    align_timeout_s: float = 10.0
    """… or, never still, after this long from the first sample, from the mean of what there is."""
    align_min_samples: float = 3.0
    """A pad cut short by liftoff (real logs start 0.05–0.7 s before it): when the specific force
    leaves the still band upwards (> g + align_accel_tol) before align_time_s, the filter aligns at
    once on the still samples there are, if at least this many (with a larger initial covariance)."""
    align_accel_tol_mps2: float = 3.0
    """Before alignment a sample is "still" when | |f| − g | is below this (m/s²): wide enough for
    quantised real accelerometers (AltOS axial ±1.5 m/s² in 0.49 m/s² steps); also the cap of the
    adapted static tolerance."""
    align_gyro_max_rps: float = math.radians(20.0)
    """… and |ω| below this (rad/s): a TARS LSM9DS1 reads |ω| ≈ 8 °/s at rest; the cap of the adapted
    static gyro threshold."""
    static_noise_sigmas: float = 4.0
    """The static thresholds adapt to the pad noise measured while aligning: max(static_*, this × σ),
    capped at the align_* values above."""
    pad_latitude_deg: float = math.nan
    """Pad latitude (°) for gravity and the Earth rate before a GPS fix; NaN = from GPS (else 45°)."""

    # --- gravity ---
    gravity_mps2: float = math.nan
    """Gravity at the pad (m/s²); NaN = WGS-84 normal gravity at the pad latitude (9.80665 without GPS)."""

    # --- GNSS ---
    use_gps: float = 1.0
    gps_pos_sigma_h_m: float = 1.5
    gps_pos_sigma_v_m: float = 3.0
    gps_vel_sigma_mps: float = 0.3
    gps_delay_s: float = 0.1
    """How long before its time stamp a fix was valid (s) when the receiver keeps up: the nominal lag
    τ₀ of :mod:`estimator.eskf.gps_lag`, whose estimate the fix is fused with (the state of then)."""
    gps_lag_sigma_s: float = 0.5
    """1σ of the receiver's lag about gps_delay_s (s): a u-blox in a boost falls 0.2–0.8 s behind."""
    gps_lag_time_s: float = 3.0
    """Time constant of the lag's return to gps_delay_s between fixes (s)."""
    gps_lag_rise_s: float = 1.0
    """Boost time over which the lag's variance grows by gps_lag_sigma_s² (s)."""
    gps_lag_max_s: float = 1.5
    """The largest lag believed (s); a match beyond it is left to the gates."""
    gps_lag_min_speed_mps: float = 50.0
    """The lag is measured from fixes only above this inertial speed (m/s)."""
    gps_gate_sigma: float = 5.0
    gps_min_fix_type: float = 3.0
    gps_min_fix_type_2d: float = 2.0
    """Fixes of at least this type but below gps_min_fix_type (2-D, no altitude) are fused horizontally
    only; set it to gps_min_fix_type to drop them."""
    gps_min_satellites: float = 6.0
    """Fewer used satellites than this → the fix is not fused (255 = unknown passes)."""
    gps_reset_timeout_s: float = 4.0
    """After this long with every fix rejected, position and velocity are reset to GPS."""
    gps_yaw_align_speed_mps: float = 4.0
    """With the heading unknown: horizontal speed (GPS and inertial) at which heading is reset from GPS."""
    gps_derived_vel_min_dt_s: float = 1.0
    """A receiver without velocity: a velocity is derived from fixes at least this far apart (s) …"""
    gps_derived_vel_max_dt_s: float = 3.0
    """… and at most this far (a longer gap's mean velocity says little about the velocity of then)."""
    gps_max_speed_mps: float = 600.0
    """Fixes reporting more than this speed are not fused (receiver limits, fake fixes)."""

    # --- barometer ---
    use_baro: float = 1.0
    baro_sigma_m: float = 1.0
    baro_sigma_descent_m: float = 5.0
    """Barometric altitude 1σ from apogee on (m): the static port of a rocket tumbling and swinging under
    its parachute reads several metres off in swings of up to seconds (CATS Hedy: 4–12 m RMS about the
    onboard estimate, 1.5–2 m in coast); see fuse_baro.baro_sigma_m."""
    baro_scatter_time_s: float = 0.5
    """From apogee on the 1σ is also at least the barometer's own scatter: the RMS (over ~4× this) of
    the readings about an α-β track of them with this time constant (s); see fuse_baro.track_baro_scatter.
    TARS Intrepid III's descent: 20–23 m for 30 s, then 7–10 m."""
    baro_gate_sigma: float = 5.0
    baro_max_mach: float = 0.35
    """Above this Mach number going up (the estimated speed over the speed of sound of the estimated
    air at the estimated height, fuse_baro.mach_number) the static port reads wrong — towards Mach 1
    the transonic shocks, by hundreds of metres (the Kairos booster: 130–280 m high at Mach 0.4–0.9):
    no baro fuse. 0.35 is 120 m/s on a standard day at the pad, 110 m/s 3 km above a pad 25 K colder."""
    baro_hold_after_speed_s: float = 1.0
    """… and for this long after the Mach number came back below it."""
    baro_dynamic_pressure_error: float = 0.05
    """The static port's error 1σ as a fraction of the dynamic pressure q = ½ρv² (below the Mach
    gate): in altitude c·q/(ρg) = c·v²/(2g), added to the baro 1σ (fuse_baro.baro_sigma_m): 6 m at
    50 m/s, 25 m at 100 m/s. The Kairos booster's error was 6–11 % of q at Mach 0.4–0.9."""
    baro_delay_s: float = 0.05
    """The barometer's lag (s): a reading is compared with the altitude this long before its stamp."""
    baro_reset_timeout_s: float = 2.0
    """After this long with every baro reading rejected by its gate (PX4's height reset), the height
    is reset to the barometer and the vertical velocity to the barometric rate; counted n_baro_reset."""
    baro_speed_gate_max_s: float = 30.0
    """The speed gate (baro_max_mach) holds at most this long in one go (s): a filter whose speed
    ran away must not lock the barometer out for the rest of the flight."""

    # --- static (pad/landed) updates ---
    static_window_s: float = 0.1
    """Static updates fuse the mean accelerometer over windows of this length."""
    static_gyro_max_rps: float = math.radians(5.0)
    static_accel_tol_mps2: float = 1.0
    """|f| must be within this of g for a window to count as static."""
    zero_velocity_sigma_mps: float = 0.02
    zero_position_sigma_m: float = 0.05
    gravity_sigma_mps2: float = 0.05
    static_pad_bias_window_s: float = 30.0
    """The gyro bias on the pad is the mean rate over (at most) this last stretch of static samples."""

    # --- bad input ---
    imu_gap_s: float = 0.5
    """A step longer than this is a gap: counted, integrated with inflated noise."""
    accel_range_mps2: float = math.nan
    """The accelerometer's full scale (m/s²); NaN = detect saturation by flat tops only."""
    gyro_range_rps: float = math.nan
    clip_fraction: float = 0.98
    """A reading at or above this fraction of full scale counts as clipped."""
    clip_flat_samples: float = 4.0
    """Without a configured range, a "flat top" is this many equal readings in a row above 2 g
    (accelerometer) or 5 rad/s (gyro), at or above clip_fraction of the largest seen so far: one
    repeat is what a quantised sensor does (a TeleMetrum repeats hundreds of times in boost)."""
    clip_accel_sigma_mps2: float = 30.0
    """Extra velocity noise (m/s² for the step) injected when the accelerometer clipped."""
    clip_gyro_sigma_rps: float = 1.0
    """Extra attitude noise (rad/s for the step) injected when the gyro clipped."""

    # --- magnetometer (estimator/eskf/fuse_mag.py) ---
    use_magnetometer: float = 1.0
    """1 = fuse the magnetometer where the IMU has one, 0 = ignore it."""
    mag_noise_gauss: float = 0.05
    """1σ per axis of a reading about R̂ᵀ m_n + h (gauss): the noise and what the model leaves out —
    soft iron (a few % of the ~0.5 G field), the wiring's currents."""
    mag_hard_iron_sigma0_gauss: float = 0.25
    """1σ per axis of the hard iron before the flight has turned the board (gauss): a board's own
    magnetised parts reach tenths of a gauss, as large as the Earth's horizontal field."""
    mag_field_walk_gauss_rts: float = 1.0e-4
    """Random walk of the Earth's field state (gauss/√s): the field changes little over a flight."""
    mag_hard_iron_walk_gauss_rts: float = 1.0e-4
    """Random walk of the hard iron (gauss/√s)."""
    mag_interval_s: float = 0.2
    """Readings are fused at most this often (s); those between are skipped."""
    mag_gate_sigma: float = 5.0
    mag_field_n0_gauss: float = math.nan
    """The Earth's field in NED (gauss) and the hard iron (gauss, body) when known before the flight —
    the hindsight pass's from the first, or a calibration: the magnetometer then gives the heading on
    the pad (fuse_mag). NaN = unknown: learnt in flight."""
    mag_field_e0_gauss: float = math.nan
    mag_field_d0_gauss: float = math.nan
    mag_hard_iron_x0_gauss: float = 0.0
    mag_hard_iron_y0_gauss: float = 0.0
    mag_hard_iron_z0_gauss: float = 0.0
    mag_field_sigma0_gauss: float = 0.01
    """1σ per axis of that field (gauss)."""
    mag_hard_iron_sigma_x0_gauss: float = 0.01
    """1σ of that hard iron per body axis (gauss): along a rocket's axis it stays unknown in a flight
    that only rolls, harmless on the pad where that axis is vertical."""
    mag_hard_iron_sigma_y0_gauss: float = 0.01
    mag_hard_iron_sigma_z0_gauss: float = 0.01
    mag_min_field_gauss: float = 0.05
    """A reading whose magnitude is outside [this, mag_max_field_gauss] is no Earth field (gauss)."""
    mag_max_field_gauss: float = 4.0

    # --- phases ---
    liftoff_accel_mps2: float = 20.0
    """Axial specific force above this (m/s², ≈ 2 g) for ``liftoff_confirm_s`` confirms liftoff."""
    liftoff_start_mps2: float = 12.0
    """… and liftoff is dated to when the axial specific force first rose above this."""
    liftoff_confirm_s: float = 0.05
    burnout_accel_mps2: float = 0.0
    """Axial specific force below this (m/s²) after boost → burnout (drag only)."""
    burnout_confirm_s: float = 0.05
    stage_accel_mps2: float = 20.0
    """Axial specific force above this in coast → a further stage ignites."""
    stage_confirm_s: float = 0.05
    deploy_accel_mps2: float = 10.0
    """Under the drogue, |f| above g + this (m/s²) → the main opened."""
    main_min_delay_s: float = 2.0
    """A main deployment is looked for at least this long after the drogue."""
    main_slowdown_fraction: float = 0.6
    """A main candidate (the |f| spike) is confirmed when the descent rate falls below this fraction of
    the rate at the spike within main_confirm_window_s (a late ejection shock under the drogue does
    not slow the descent; a main does)."""
    main_min_descent_mps: float = 8.0
    """A main candidate needs a descent of at least this (m/s, smoothed) at its spike: a canopy's sign
    is the slowdown, and a rocket barely falling has none to show (the Kairos booster: a snatch 2 s
    after the drogue, falling at 3 m/s just past apogee, was taken for its main; onboard at 250 s)."""
    main_min_height_m: float = 30.0
    """… and to be this high (m above the pad, estimated) at its spike: below it the slowdown is the
    ground's (the Kairos booster, drogue only, hit the ground at 11 m/s and the impact's jolt and
    stop were taken for a main 4 s before the landing)."""
    main_confirm_window_s: float = 5.0
    main_confirm_hold_s: float = 1.0
    """… and the slower descent has held this long (s): the rebound after a drogue's snatch (CATS Hedy:
    35 → 9 → 25 m/s within 3 s) or a velocity glitch is a moment of slow descent, a main is not."""
    no_gyro_descent_accel_sigma_mps2: float = 10.0
    """Without a working gyro (axial-only IMU) the attitude after apogee is unknown, so the descent is
    predicted at constant velocity with this acceleration noise (m/s²) and carried by the barometer."""
    canopy_baro_bias_z: float = 3.0
    """Under a parachute, the barometer's innovation normalised by its nominal descent σ (y/√S) and
    averaged over step.CANOPY_Z_TIME_S beyond ± this: the accelerometer-propagated descent disagrees
    with the barometer persistently (a consistent filter's mean is 0: the 20 simulated flights of
    bench.estimator_accuracy reach 1.8, at touchdown; CATS Hedy stays below; TARS Intrepid III, its
    IMU at 38 Hz in a tumbling descent, crosses it soon after the drogue) — from then on, for the
    rest of the descent, the descent is predicted at constant velocity (step.imu_step)."""
    canopy_accel_sigma_mps2: float = 10.0
    """… with this acceleration noise (m/s²), carried by the barometer and GPS."""
    landing_speed_mps: float = 2.0
    landing_gyro_max_rps: float = math.radians(2.0)
    landing_confirm_s: float = 1.0

    def to_record(self) -> np.ndarray:
        """One-row numpy record with a float64 field per parameter, for the numba kernels."""
        values = asdict(self)
        dtype = np.dtype([(f.name, np.float64) for f in fields(self)])
        rec = np.zeros(1, dtype=dtype)
        for name, value in values.items():
            rec[0][name] = float(value)
        return rec

    def __post_init__(self) -> None:
        for f in fields(self):
            value = getattr(self, f.name)
            if not isinstance(value, int | float):
                raise ValueError(f"FilterParams.{f.name} = {value!r}: must be a number")
        if int(self.attitude_model) not in (ATTITUDE_FIRST_ORDER, ATTITUDE_MIDPOINT, ATTITUDE_CONING):
            raise ValueError(f"FilterParams.attitude_model = {self.attitude_model}: allowed 0, 1, 2")
        for name in ("gps_gate_sigma", "baro_gate_sigma", "imu_gap_s", "static_window_s"):
            if not getattr(self, name) > 0:
                raise ValueError(f"FilterParams.{name} = {getattr(self, name)}: must be > 0")
