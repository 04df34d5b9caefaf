"""The rocket config: a readable TOML file → frozen dataclasses the simulator reads.

Keys carry their units (``dry_mass_kg``, ``inclination_deg``, ``noise_density_dps_per_rthz``);
every key has a default except the few a rocket cannot do without. Unknown keys are
rejected with the file, the section and the keys that are allowed::

    rocket.toml: [rocket] dyr_mass_kg is not a known key (known: cd, cd_mach, ...)

Sections (see ``replay/sim/presets/high-power.toml`` for a commented example):

- ``[rocket]``  airframe: mass, size, drag (``cd`` or a ``cd_mach`` table), CP/CG and the
  normal-force slope (weathercocking), pitch and roll damping, fin-cant roll, inertia.
- ``[[stages]]`` one table per motor, in firing order: a ``.eng`` file from ``replay/sim/motors/``
  (``motor = "AeroTech_K1000T.eng"``) or the seed's thrust model (``peak_thrust_n`` ...), the
  ignition delay after the previous stage's burnout, and what separates.
- ``[launch]``  rail, inclination and heading, pad position, pad time.
- ``[atmosphere]`` the day's air: temperature offset from ISA, lapse rate, pad pressure offset.
- ``[wind]``    steady wind with shear, and gusts.
- ``[recovery]`` drogue (at apogee + delay), main (at an altitude), landing.
- ``[sensors]`` IMU rate and mounting, and ``[sensors.gyro]``, ``[sensors.accel]`` (with a
  high-g accelerometer beside it), ``[sensors.baro]`` (with the static-port error),
  ``[sensors.gps]``, ``[sensors.mag]`` error models and ``[sensors.timing]`` (the rows' timing).

Degrees appear in keys named ``_deg``/``_dps`` only (the config is an edge); the simulator
converts to SI at once.
"""

from __future__ import annotations

import dataclasses
import math
import tomllib
import types
import typing
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from estimator.baseline.motor import EngMotor, parse_eng

PRESETS_DIR = Path(__file__).resolve().parent / "presets"
MOTORS_DIR = Path(__file__).resolve().parent / "motors"
AXES = ("+x", "-x", "+y", "-y", "+z", "-z")


def _check(cond: bool, message: str) -> None:
    if not cond:
        raise ValueError(message)


def _positive(name: str, value: float, *, allow_zero: bool = False) -> None:
    ok = math.isfinite(value) and (value >= 0 if allow_zero else value > 0)
    _check(ok, f"{name} = {value!r} must be {'>= 0' if allow_zero else '> 0'}")


@dataclass(frozen=True)
class RocketBody:
    """The airframe (without motors) and its aerodynamics.

    Aerodynamic forces use the reference area A = π d²/4 and dynamic pressure q̄ = ½ρV²
    of the air-relative velocity V; the moment models are those of a fin-stabilised rocket
    (Barrowman normal force at the CP, Niskanen's damping terms in their simplest form).
    """

    dry_mass_kg: float
    """Airframe mass without motors (kg); booster airframes of a multi-stage rocket included."""
    diameter_m: float
    """Body diameter d (m), sets the reference area."""
    length_m: float
    """Overall length (m)."""
    cg_from_nose_m: float
    """Centre of gravity behind the nose tip (m)."""
    cp_from_nose_m: float
    """Centre of pressure behind the nose tip (m); must lie behind the CG for stability."""
    roll_inertia_kgm2: float
    """Moment of inertia about the rocket axis at lift-off (kg·m²); scaled with mass in flight."""
    pitch_inertia_kgm2: float
    """Moment of inertia about a transverse axis at lift-off (kg·m²); scaled with mass in flight."""
    cd: float = 0.5
    """Drag coefficient, used when ``cd_mach`` is empty."""
    cd_mach: tuple[tuple[float, float], ...] = ()
    """(Mach, Cd) points, linear between them, held beyond the ends; overrides ``cd``."""
    cn_alpha_per_rad: float = 10.0
    """Normal-force slope CNα (1/rad): N = q̄·A·CNα·α acts at the CP (weathercocking)."""
    pitch_damping_coeff: float = 20.0
    """Pitch/yaw damping Cmq: M = −q̄·A·d·Cmq·(d/2V)·ω⊥."""
    fin_cant_roll_coeff: float = 0.0
    """Roll forcing of canted fins Cl0: M = q̄·A·d·Cl0 (0 = no roll)."""
    roll_damping_coeff: float = 10.0
    """Roll damping Clp: M = −q̄·A·d·Clp·(d/2V)·p. Steady roll p = 2·V·Cl0/(d·Clp)."""

    def __post_init__(self) -> None:
        for name in ("dry_mass_kg", "diameter_m", "length_m", "roll_inertia_kgm2", "pitch_inertia_kgm2"):
            _positive(f"[rocket] {name}", getattr(self, name))
        for name in ("cd", "cn_alpha_per_rad", "pitch_damping_coeff", "roll_damping_coeff"):
            _positive(f"[rocket] {name}", getattr(self, name), allow_zero=True)
        _check(math.isfinite(self.fin_cant_roll_coeff), "[rocket] fin_cant_roll_coeff must be finite")
        _check(
            0 <= self.cg_from_nose_m < self.cp_from_nose_m <= self.length_m,
            f"[rocket] need 0 <= cg_from_nose_m ({self.cg_from_nose_m}) < cp_from_nose_m "
            f"({self.cp_from_nose_m}) <= length_m ({self.length_m}): CP behind CG for a stable rocket",
        )
        machs = [m for m, _ in self.cd_mach]
        _check(
            all(b > a for a, b in zip(machs, machs[1:], strict=False)),
            "[rocket] cd_mach: Mach numbers must increase",
        )
        _check(all(cd >= 0 for _, cd in self.cd_mach), "[rocket] cd_mach: Cd values must be >= 0")

    @property
    def reference_area_m2(self) -> float:
        """A = π d² / 4 (m²)."""
        return math.pi * self.diameter_m**2 / 4

    @property
    def static_margin_m(self) -> float:
        """CP − CG (m), the lever arm of the normal force."""
        return self.cp_from_nose_m - self.cg_from_nose_m


@dataclass(frozen=True)
class StageConfig:
    """One motor, fired ``ignition_delay_s`` after the previous stage's burnout.

    Either ``motor`` (a RASP ``.eng`` file name in ``replay/sim/motors/``, or a path relative to
    the config file) or the seed's thrust model (``peak_thrust_n``, ``ramp_end_s``,
    ``hold_end_s``, ``decay_n_per_s`` with ``propellant_mass_kg`` and ``motor_dry_mass_kg``).
    """

    motor: str = ""
    """``.eng`` file name; empty = use the seed's thrust model below."""
    peak_thrust_n: float = 0.0
    ramp_end_s: float = 0.0
    hold_end_s: float = 0.0
    decay_n_per_s: float = 0.0
    propellant_mass_kg: float = -1.0
    """Propellant (kg); for an ``.eng`` motor −1 = the file's value."""
    motor_dry_mass_kg: float = -1.0
    """Motor mass after burnout (kg); for an ``.eng`` motor −1 = the file's total − propellant."""
    mass_model: str = ""
    """How propellant burns: ``"impulse"`` (∝ impulse delivered, RASP practice) or ``"linear"``
    (the seed's linear m(t)); empty = impulse for ``.eng``, linear for the seed's model."""
    ignition_delay_s: float = 0.0
    """First stage: after the pad period; later stages: after the previous stage's burnout (s)."""
    separation_mass_kg: float = 0.0
    """Airframe mass (kg) that drops off with this stage's spent motor when the next stage
    ignites; 0 = nothing separates (the spent motor stays aboard)."""
    eng: EngMotor | None = field(default=None, compare=False, repr=False, metadata={"toml": False})
    """The parsed ``.eng`` motor (filled by the loader)."""

    def __post_init__(self) -> None:
        _positive("[[stages]] ignition_delay_s", self.ignition_delay_s, allow_zero=True)
        _positive("[[stages]] separation_mass_kg", self.separation_mass_kg, allow_zero=True)
        _check(
            self.mass_model in ("", "impulse", "linear"),
            f'[[stages]] mass_model = "{self.mass_model}" is not one of "impulse", "linear"',
        )
        if not self.motor:
            for name in ("peak_thrust_n", "decay_n_per_s", "propellant_mass_kg"):
                _positive(f"[[stages]] {name} (seed thrust model, no motor file)", getattr(self, name))
            _positive("[[stages]] motor_dry_mass_kg", self.motor_dry_mass_kg, allow_zero=True)
            _check(
                0 <= self.ramp_end_s <= self.hold_end_s,
                f"[[stages]] need 0 <= ramp_end_s ({self.ramp_end_s}) <= hold_end_s ({self.hold_end_s})",
            )


@dataclass(frozen=True)
class LaunchConfig:
    """The pad and the rail."""

    rail_length_m: float = 3.0
    """Distance the rocket travels guided before it flies free (m)."""
    inclination_deg: float = 5.0
    """Rail angle from vertical (°)."""
    heading_deg: float = 0.0
    """Azimuth the rail leans toward, clockwise from north (°)."""
    pad_lat_deg: float = 32.99
    pad_lon_deg: float = -106.97
    pad_alt_m: float = 1400.0
    """Pad altitude above mean sea level (m)."""
    pad_roll_deg: float = 0.0
    """Rotation of the rocket about its own axis on the pad (°)."""
    pad_time_s: float = 60.0
    """Stationary time on the pad before first ignition (s)."""

    def __post_init__(self) -> None:
        _positive("[launch] rail_length_m", self.rail_length_m, allow_zero=True)
        _check(0 <= self.inclination_deg < 45, "[launch] inclination_deg must be in [0, 45)")
        _check(-90 <= self.pad_lat_deg <= 90, "[launch] pad_lat_deg must be in [-90, 90]")
        _check(-180 <= self.pad_lon_deg <= 180, "[launch] pad_lon_deg must be in [-180, 180]")
        _check(-500 <= self.pad_alt_m <= 8000, "[launch] pad_alt_m must be in [-500, 8000]")
        _positive("[launch] pad_time_s", self.pad_time_s, allow_zero=True)


@dataclass(frozen=True)
class AtmosphereConfig:
    """The day's air, which the barometer senses (the estimator knows only the ISA).

    T(h) = 288.15 K + ``temperature_offset_k`` − L·h with L = ``lapse_rate_k_per_km``, and the
    pressure hydrostatic from the pad's, which is the ISA pressure at ``pad_alt_m`` plus
    ``pad_pressure_offset_pa`` (replay/sim/atmosphere.py ``Atmosphere``). All defaults = ISA.
    """

    temperature_offset_k: float = 0.0
    """Sea-level temperature minus ISA's 288.15 K (K): a desert summer +25, a winter field −20."""
    lapse_rate_k_per_km: float = 6.5
    """Temperature fall with altitude (K/km); ISA 6.5, a dry-adiabatic day up to 9.8."""
    pad_pressure_offset_pa: float = 0.0
    """The pad's pressure minus ISA's at the pad altitude (Pa): a high or a low (±3000)."""

    def __post_init__(self) -> None:
        _check(
            -40 <= self.temperature_offset_k <= 40, "[atmosphere] temperature_offset_k must be in [-40, 40]"
        )
        _check(0 <= self.lapse_rate_k_per_km <= 10, "[atmosphere] lapse_rate_k_per_km must be in [0, 10]")
        _check(
            -10000 <= self.pad_pressure_offset_pa <= 10000,
            "[atmosphere] pad_pressure_offset_pa must be in [-10000, 10000]",
        )


@dataclass(frozen=True)
class WindConfig:
    """Wind: a steady power-law profile plus gusts (a first-order Gauss-Markov process)."""

    speed_mps: float = 3.0
    """Steady wind speed at ``reference_alt_m`` above the pad (m/s)."""
    from_deg: float = 270.0
    """Direction the wind blows FROM, clockwise from north (°, meteorological)."""
    reference_alt_m: float = 10.0
    shear_exponent: float = 0.14
    """Speed(h) = speed · (max(h, 1 m)/reference)^exponent (0 = uniform)."""
    gust_sigma_mps: float = 1.0
    """1σ of each horizontal gust component (m/s)."""
    gust_time_s: float = 2.0
    """Correlation time of the gusts (s)."""

    def __post_init__(self) -> None:
        _positive("[wind] speed_mps", self.speed_mps, allow_zero=True)
        _positive("[wind] reference_alt_m", self.reference_alt_m)
        _positive("[wind] shear_exponent", self.shear_exponent, allow_zero=True)
        _positive("[wind] gust_sigma_mps", self.gust_sigma_mps, allow_zero=True)
        _positive("[wind] gust_time_s", self.gust_time_s)


@dataclass(frozen=True)
class RecoveryConfig:
    """Parachutes and landing."""

    drogue_cd_area_m2: float = 0.3
    """Drogue Cd·A (m²), opened ``drogue_delay_s`` after apogee; 0 = no drogue."""
    drogue_delay_s: float = 1.0
    main_cd_area_m2: float = 2.0
    """Main Cd·A (m²), opened descending through ``main_alt_m``; 0 = no main."""
    main_alt_m: float = 300.0
    """Main deployment altitude above the pad (m)."""
    inflation_s: float = 0.5
    """Time a canopy takes to open fully (Cd·A ramps linearly) (s)."""
    attach_from_cg_m: float = 0.3
    """Shock-cord attachment ahead of the CG (m): the chute's pull swings the nose up."""
    swing_damping_nms: float = 0.2
    """Angular damping under a canopy (N·m·s/rad), the shock cord's and canopy's friction."""
    landed_time_s: float = 20.0
    """Time recorded after touchdown (s)."""

    def __post_init__(self) -> None:
        for name in (
            "drogue_cd_area_m2",
            "drogue_delay_s",
            "main_cd_area_m2",
            "main_alt_m",
            "inflation_s",
            "swing_damping_nms",
            "landed_time_s",
        ):
            _positive(f"[recovery] {name}", getattr(self, name), allow_zero=True)


@dataclass(frozen=True)
class GyroConfig:
    """Gyro errors: w_m = clip(S·M·w + b + b_rw(t) + k_g·f/g0 + n).

    Noise per sample has σ = noise density · sqrt(IMU rate); the bias random walk
    advances by N(0, σ_rw²·Δt) per sample.
    """

    bias_dps: tuple[float, ...] = (0.0, 0.0, 0.0)
    """Turn-on bias b per axis (°/s)."""
    bias_random_walk_dps_per_rts: float = 0.0
    """Rate random walk σ_rw ((°/s)/√s)."""
    noise_density_dps_per_rthz: float = 0.005
    """White noise density ((°/s)/√Hz)."""
    scale_error: tuple[float, ...] = (0.0, 0.0, 0.0)
    """Scale-factor error per axis (fraction: 0.01 = 1 %): S = diag(1 + s)."""
    misalignment_deg: float = 0.0
    """1σ of each off-diagonal term of M (axis non-orthogonality), drawn per seed (°)."""
    g_sensitivity_dps_per_g: float = 0.0
    """Linear-acceleration sensitivity k_g, axis by axis (°/s per g)."""
    range_dps: float = 2000.0
    """Full scale: readings clip at ± this (°/s)."""

    def __post_init__(self) -> None:
        _check(len(self.bias_dps) == 3, "[sensors.gyro] bias_dps needs 3 values")
        _check(len(self.scale_error) == 3, "[sensors.gyro] scale_error needs 3 values")
        _positive("[sensors.gyro] range_dps", self.range_dps)
        for name in ("bias_random_walk_dps_per_rts", "noise_density_dps_per_rthz", "misalignment_deg"):
            _positive(f"[sensors.gyro] {name}", getattr(self, name), allow_zero=True)


@dataclass(frozen=True)
class AccelConfig:
    """Accelerometer errors: a_m = clip(S·M·f + b + b_rw(t) + n (+ vibration while thrusting))."""

    bias_mps2: tuple[float, ...] = (0.0, 0.0, 0.0)
    """Turn-on bias b per axis (m/s²)."""
    bias_random_walk_mps2_per_rts: float = 0.0
    """Bias random walk σ_rw ((m/s²)/√s)."""
    noise_density_mps2_per_rthz: float = 0.002
    """White noise density ((m/s²)/√Hz)."""
    scale_error: tuple[float, ...] = (0.0, 0.0, 0.0)
    misalignment_deg: float = 0.0
    range_g: float = 16.0
    """Full scale: readings clip at ± this many g0."""
    vibration_mps2: float = 0.0
    """1σ of extra white noise per sample while a motor burns (m/s²)."""
    highg_range_g: float = 0.0
    """A high-g accelerometer beside the low-g one (0 = none): where a low-g axis clips, the
    sample is the high-g one's on all three axes (as TARS logs are merged), clipping at ± this."""
    highg_noise_density_mps2_per_rthz: float = 0.03
    """The high-g accelerometer's white noise density ((m/s²)/√Hz)."""
    highg_bias_mps2: tuple[float, ...] = (0.0, 0.0, 0.0)
    """The high-g accelerometer's bias per axis (m/s²)."""

    def __post_init__(self) -> None:
        _check(len(self.bias_mps2) == 3, "[sensors.accel] bias_mps2 needs 3 values")
        _check(len(self.highg_bias_mps2) == 3, "[sensors.accel] highg_bias_mps2 needs 3 values")
        _check(len(self.scale_error) == 3, "[sensors.accel] scale_error needs 3 values")
        _positive("[sensors.accel] range_g", self.range_g)
        _check(
            self.highg_range_g == 0 or self.highg_range_g > self.range_g,
            "[sensors.accel] highg_range_g must be 0 (none) or above range_g",
        )
        for name in (
            "bias_random_walk_mps2_per_rts",
            "noise_density_mps2_per_rthz",
            "misalignment_deg",
            "vibration_mps2",
            "highg_noise_density_mps2_per_rthz",
        ):
            _positive(f"[sensors.accel] {name}", getattr(self, name), allow_zero=True)


@dataclass(frozen=True)
class BaroConfig:
    """Barometer: ISA static pressure, a first-order lag, bias and white noise."""

    rate_hz: float = 50.0
    noise_pa: float = 2.0
    """1σ white noise per sample (Pa)."""
    bias_pa: float = 0.0
    lag_s: float = 0.05
    """Time constant of the first-order lag (s), 0 = none."""
    temperature_c: float = 25.0
    """Reported sensor temperature (°C)."""
    static_port_q_fraction: float = 0.0
    """Static-port error at every speed, as a fraction of the dynamic pressure q̄ = ½ρV²: the port
    reads p − fraction·q̄ (> 0 reads low pressure, i.e. high)."""
    transonic_q_fraction: float = 0.0
    """Extra static-port error at Mach 1 (fraction of q̄), a Gaussian bump in Mach: the shock
    passing the port (the Kairos TeleMega read 130–280 m high around Mach 1)."""
    transonic_width_mach: float = 0.15
    """1σ width of that bump (Mach)."""
    aoa_q_fraction_per_rad2: float = 0.0
    """Angle-of-attack term: the port reads low by this·α²·q̄ (α in rad)."""

    def __post_init__(self) -> None:
        _positive("[sensors.baro] rate_hz", self.rate_hz)
        _positive("[sensors.baro] noise_pa", self.noise_pa, allow_zero=True)
        _positive("[sensors.baro] lag_s", self.lag_s, allow_zero=True)
        _positive("[sensors.baro] transonic_width_mach", self.transonic_width_mach)
        for name in ("static_port_q_fraction", "transonic_q_fraction", "aoa_q_fraction_per_rad2"):
            _check(-1 <= getattr(self, name) <= 1, f"[sensors.baro] {name} must be in [-1, 1]")


@dataclass(frozen=True)
class GpsConfig:
    """GNSS receiver: fixes at ``rate_hz``, delivered ``latency_s`` late, with dropouts.

    A fix describes the rocket ``latency_s`` before its timestamp: the flight computer
    stamps the fix when it arrives (as ArduPilot/PX4 do, who compensate with a GPS
    delay parameter), so ``SensorLog.gps_time_s`` = fix valid time + latency.
    """

    rate_hz: float = 10.0
    latency_s: float = 0.1
    horizontal_sigma_m: float = 1.0
    """1σ white position noise per fix, north and east (m)."""
    vertical_sigma_m: float = 2.0
    drift_sigma_m: float = 1.5
    """1σ of a slowly wandering position error (Gauss-Markov), each axis (vertical × 1.5) (m)."""
    drift_time_s: float = 60.0
    velocity_sigma_mps: float = 0.1
    """1σ white velocity noise per axis (m/s)."""
    dropout_rate_per_min: float = 0.5
    """Mean number of outages per minute (Poisson)."""
    dropout_duration_s: float = 2.0
    """Length of each outage (s): fix_type drops to 1, position held at the last fix."""
    satellites: int = 12
    fix_type: int = 3
    lock_loss_g: float = 0.0
    """The receiver loses lock while the specific force exceeds this many g0 (0 = never; a
    u-blox in its "airborne < 4 g" model: about 4)."""
    reacquire_s: float = 3.0
    """Time to regain the fix after the acceleration falls below ``lock_loss_g`` (s)."""
    lock_loss_speed_mps: float = 0.0
    """The receiver loses lock above this speed (0 = never; COCOM: 515 m/s; some modules far lower)
    and regains it ``reacquire_s`` after falling below it."""
    dynamic_limit_g: float = 0.0
    """The receiver's navigation filter assumes at most this specific force (g0; 0 = no limit, an
    ideal receiver; a u-blox in its "airborne < 4 g" model: 4). Above it the reported position and
    velocity fall behind the rocket's: those of τ seconds before, τ rising towards
    ``dynamic_lag_max_s`` with time constant ``dynamic_lag_time_s`` and falling back to 0 with the
    same time constant once the acceleration is below the limit (what the Kairos booster's TeleMega
    showed: 0.2 s after 1 s of a 9 g boost, 0.7 s after 4 s; docs/pitfalls.md)."""
    dynamic_lag_max_s: float = 1.0
    dynamic_lag_time_s: float = 3.0
    outlier_probability: float = 0.0
    """Chance that a fix is an outlier (a multipath or bad-geometry jump)."""
    outlier_sigma_m: float = 50.0
    """1σ of an outlier's position jump, each axis (m)."""

    def __post_init__(self) -> None:
        _positive("[sensors.gps] rate_hz", self.rate_hz)
        _positive("[sensors.gps] lock_loss_speed_mps", self.lock_loss_speed_mps, allow_zero=True)
        _check(0 <= self.outlier_probability <= 0.5, "[sensors.gps] outlier_probability must be in [0, 0.5]")
        _positive("[sensors.gps] outlier_sigma_m", self.outlier_sigma_m, allow_zero=True)
        _positive("[sensors.gps] lock_loss_g", self.lock_loss_g, allow_zero=True)
        _positive("[sensors.gps] reacquire_s", self.reacquire_s, allow_zero=True)
        _positive("[sensors.gps] dynamic_limit_g", self.dynamic_limit_g, allow_zero=True)
        _positive("[sensors.gps] dynamic_lag_max_s", self.dynamic_lag_max_s, allow_zero=True)
        _positive("[sensors.gps] dynamic_lag_time_s", self.dynamic_lag_time_s)
        for name in (
            "latency_s",
            "horizontal_sigma_m",
            "vertical_sigma_m",
            "drift_sigma_m",
            "velocity_sigma_mps",
            "dropout_rate_per_min",
            "dropout_duration_s",
        ):
            _positive(f"[sensors.gps] {name}", getattr(self, name), allow_zero=True)
        _positive("[sensors.gps] drift_time_s", self.drift_time_s)
        _check(0 <= self.satellites <= 64, "[sensors.gps] satellites must be in [0, 64]")
        _check(2 <= self.fix_type <= 6, "[sensors.gps] fix_type must be in [2, 6] (2 = 2D, 3 = 3D)")


@dataclass(frozen=True)
class MagConfig:
    """Magnetometer on the IMU's axes: m = S·(C_bn·B) + h + n, in gauss (0 field = none).

    B is the Earth's field in NED from its intensity, inclination (dip, down positive) and
    declination; h the hard iron (the board's own magnetised parts, fixed in the body); S the soft
    iron, diag(1 + scale)·(I + E) with E symmetric off-diagonal ~ N(0, skew²), drawn per seed.
    """

    field_gauss: float = 0.0
    """Earth's field intensity (gauss; 0.25–0.65 on Earth); 0 = no magnetometer."""
    inclination_deg: float = 60.0
    """Dip of the field below the horizontal (°; ~60 at mid northern latitudes)."""
    declination_deg: float = 8.0
    """Field azimuth east of true north (°)."""
    hard_iron_gauss: tuple[float, ...] = (0.0, 0.0, 0.0)
    scale_error: tuple[float, ...] = (0.0, 0.0, 0.0)
    """Soft-iron scale per axis (fraction)."""
    soft_iron_skew: float = 0.0
    """1σ of each symmetric off-diagonal soft-iron term (fraction), drawn per seed."""
    noise_gauss: float = 0.002
    """1σ white noise per sample (gauss)."""

    def __post_init__(self) -> None:
        _check(0 <= self.field_gauss <= 2, "[sensors.mag] field_gauss must be in [0, 2]")
        _check(-90 <= self.inclination_deg <= 90, "[sensors.mag] inclination_deg must be in [-90, 90]")
        _check(len(self.hard_iron_gauss) == 3, "[sensors.mag] hard_iron_gauss needs 3 values")
        _check(len(self.scale_error) == 3, "[sensors.mag] scale_error needs 3 values")
        _positive("[sensors.mag] soft_iron_skew", self.soft_iron_skew, allow_zero=True)
        _positive("[sensors.mag] noise_gauss", self.noise_gauss, allow_zero=True)


@dataclass(frozen=True)
class TimingConfig:
    """The IMU rows as real telemetry and AltOS exports deliver them (``rate_hz`` 0 = every
    simulated IMU sample, evenly spaced): rows at about ``rate_hz`` picked from the simulated
    samples, each interval jittered, and now and then a gap — the Kairos export has intervals of
    10–130 ms. The truth is sampled at the same rows."""

    rate_hz: float = 0.0
    """Mean row rate (Hz), below the simulated IMU rate; 0 = no resampling."""
    jitter_fraction: float = 0.0
    """1σ of each interval as a fraction of the mean interval."""
    gap_rate_per_s: float = 0.0
    """Mean number of gaps per second (Poisson)."""
    gap_min_s: float = 0.01
    gap_max_s: float = 0.13
    """A gap's length is uniform in [gap_min_s, gap_max_s] (s)."""

    def __post_init__(self) -> None:
        _positive("[sensors.timing] rate_hz", self.rate_hz, allow_zero=True)
        _check(0 <= self.jitter_fraction <= 0.45, "[sensors.timing] jitter_fraction must be in [0, 0.45]")
        _positive("[sensors.timing] gap_rate_per_s", self.gap_rate_per_s, allow_zero=True)
        _check(
            0 <= self.gap_min_s <= self.gap_max_s <= 2,
            "[sensors.timing] need 0 <= gap_min_s <= gap_max_s <= 2",
        )


@dataclass(frozen=True)
class SensorsConfig:
    """The flight computer's sensors and how its IMU is mounted."""

    imu_rate_hz: float = 400.0
    axis: str = "+x"
    """The rocket axis (nose) in the IMU frame: one of +x -x +y -y +z -z."""
    mounting_error_deg: tuple[float, ...] = (0.0, 0.0, 0.0)
    """The IMU board turned off its nominal mounting by this rotation vector (°, rocket frame):
    the nose is then not exactly along ``axis`` in the IMU frame."""
    integration_rate_hz: float = 1000.0
    """Minimum rate of the RK4 dynamics; the step divides the IMU period exactly."""
    gyro: GyroConfig = field(default_factory=GyroConfig)
    accel: AccelConfig = field(default_factory=AccelConfig)
    baro: BaroConfig = field(default_factory=BaroConfig)
    gps: GpsConfig = field(default_factory=GpsConfig)
    mag: MagConfig = field(default_factory=MagConfig)
    timing: TimingConfig = field(default_factory=TimingConfig)

    def __post_init__(self) -> None:
        check_axis(self.axis, where="[sensors] ")
        _check(len(self.mounting_error_deg) == 3, "[sensors] mounting_error_deg needs 3 values")
        _check(
            all(abs(v) <= 30 for v in self.mounting_error_deg),
            "[sensors] mounting_error_deg: each within ±30°",
        )
        _check(5 <= self.imu_rate_hz <= 5000, f"[sensors] imu_rate_hz = {self.imu_rate_hz} not in [5, 5000]")
        _check(
            self.integration_rate_hz >= 1000, "[sensors] integration_rate_hz must be >= 1000 (RK4 ≥ 1 kHz)"
        )


@dataclass(frozen=True)
class RocketConfig:
    """A whole simulated flight: rocket, motors, launch, wind, recovery, sensors."""

    rocket: RocketBody
    stages: tuple[StageConfig, ...]
    name: str = "rocket"
    description: str = ""
    launch: LaunchConfig = field(default_factory=LaunchConfig)
    atmosphere: AtmosphereConfig = field(default_factory=AtmosphereConfig)
    wind: WindConfig = field(default_factory=WindConfig)
    recovery: RecoveryConfig = field(default_factory=RecoveryConfig)
    sensors: SensorsConfig = field(default_factory=SensorsConfig)

    def __post_init__(self) -> None:
        _check(len(self.stages) >= 1, "[[stages]]: at least one motor stage is needed")
        for stage in self.stages:
            _check(
                bool(stage.motor) == (stage.eng is not None),
                f"[[stages]] motor = {stage.motor!r}: load configs with load_rocket_config() "
                "or attach the parsed motor (StageConfig.eng)",
            )


def check_axis(axis: str, *, where: str = "") -> str:
    """Return ``axis`` if it is one of ``+x -x +y -y +z -z``; else ValueError naming the choices."""
    if axis not in AXES:
        raise ValueError(f'{where}axis = "{axis}" is not one of {" ".join(AXES)}')
    return axis


# --- loading -------------------------------------------------------------------------------------


def _toml_fields(cls: type) -> dict[str, tuple[dataclasses.Field, Any]]:
    hints = typing.get_type_hints(cls)
    return {f.name: (f, hints[f.name]) for f in dataclasses.fields(cls) if f.metadata.get("toml", True)}


def _convert(value: Any, hint: Any, section: str, key: str) -> Any:
    """``value`` as ``hint``; errors read ``[section] key = value must be ...``."""
    where = f"{_section_label(section)} {key}"
    origin = typing.get_origin(hint)
    if hint is float:
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise ValueError(f"{where} = {value!r} must be a number")
        if not math.isfinite(value):
            raise ValueError(f"{where} = {value!r} must be finite")
        return float(value)
    if hint is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise ValueError(f"{where} = {value!r} must be an integer")
        return value
    if hint is str:
        if not isinstance(value, str):
            raise ValueError(f"{where} = {value!r} must be a string")
        return value
    if dataclasses.is_dataclass(hint):
        if not isinstance(value, dict):
            raise ValueError(f"{where} must be a table ([{section + '.' if section else ''}{key}])")
        return _build(hint, value, f"{section}.{key}" if section else key)
    if origin is tuple:
        args = typing.get_args(hint)
        if not isinstance(value, list):
            raise ValueError(f"{where} = {value!r} must be an array")
        if len(args) == 2 and args[1] is Ellipsis:
            return tuple(_convert(v, args[0], section, f"{key}[{i}]") for i, v in enumerate(value))
        if len(value) != len(args):
            raise ValueError(f"{where} = {value!r} must have {len(args)} elements")
        return tuple(
            _convert(v, a, section, f"{key}[{i}]") for i, (v, a) in enumerate(zip(value, args, strict=True))
        )
    if origin in (typing.Union, types.UnionType):
        raise TypeError(f"{where}: union types are not loadable from TOML")  # pragma: no cover
    raise TypeError(f"{where}: unsupported field type {hint!r}")  # pragma: no cover


def _section_label(where: str) -> str:
    if where == "stages":
        return "[[stages]]"
    return f"[{where}]" if where else "top level"


def _build(cls: type, table: dict[str, Any], where: str) -> Any:
    known = _toml_fields(cls)
    for key in table:
        if key not in known:
            raise ValueError(
                f"{_section_label(where)} {key} is not a known key (known: {', '.join(sorted(known))})"
            )
    kwargs: dict[str, Any] = {}
    for name, (f, hint) in known.items():
        if name in table:
            kwargs[name] = _convert(table[name], hint, where, name)
        elif f.default is dataclasses.MISSING and f.default_factory is dataclasses.MISSING:
            raise ValueError(f"{_section_label(where)} {name} is required")
    return cls(**kwargs)


def _find_motor(name: str, base_dir: Path | None) -> Path:
    candidates = [MOTORS_DIR / name]
    if base_dir is not None:
        candidates.insert(0, base_dir / name)
    for path in candidates:
        if path.is_file():
            return path
    available = " ".join(sorted(p.name for p in MOTORS_DIR.glob("*.eng")))
    raise ValueError(f'[[stages]] motor = "{name}" not found (bundled motors: {available})')


def parse_rocket_config(data: dict[str, Any], *, base_dir: Path | None = None) -> RocketConfig:
    """Build a :class:`RocketConfig` from a parsed TOML table; ``.eng`` motors are read and parsed.

    Args:
        data: the TOML document as ``tomllib.loads`` returns it.
        base_dir: directory relative ``motor`` paths are looked up in first.

    Raises:
        ValueError: naming the section and key that is wrong and what is allowed.
    """
    stages_raw = data.get("stages")
    if not isinstance(stages_raw, list) or not stages_raw:
        raise ValueError('[[stages]] is required: at least one motor, e.g. [[stages]] motor = "X.eng"')
    stages = []
    for i, raw in enumerate(stages_raw):
        if not isinstance(raw, dict):
            raise ValueError(f"[[stages]] entry {i + 1} must be a table")
        stage = _build(StageConfig, raw, "stages")
        if stage.motor:
            path = _find_motor(stage.motor, base_dir)
            stage = dataclasses.replace(stage, eng=parse_eng(path.read_text(), source=str(path)))
        stages.append(stage)
    rest = {k: v for k, v in data.items() if k != "stages"}
    return _build_top(rest, tuple(stages))


def _build_top(rest: dict[str, Any], stages: tuple[StageConfig, ...]) -> RocketConfig:
    known = {name for name in _toml_fields(RocketConfig) if name != "stages"}
    for key in rest:
        if key not in known:
            raise ValueError(
                f"top level {key} is not a known key (known: {', '.join(sorted(known | {'stages'}))})"
            )
    if "rocket" not in rest:
        raise ValueError("[rocket] is required")
    kwargs: dict[str, Any] = {"stages": stages}
    for name, (_, hint) in _toml_fields(RocketConfig).items():
        if name in rest:
            kwargs[name] = _convert(rest[name], hint, "", name)
    return RocketConfig(**kwargs)


def load_rocket_config(path: str | Path) -> RocketConfig:
    """Read a rocket config TOML file.

    Raises:
        ValueError: ``"{path}: [section] key ..."`` for unknown keys, wrong types, bad values;
            ``"{path}: not valid TOML: ..."`` for syntax errors.
        OSError: when the file cannot be read.
    """
    path = Path(path)
    text = path.read_text(encoding="utf-8")
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ValueError(f"{path}: not valid TOML: {exc}") from None
    try:
        return parse_rocket_config(data, base_dir=path.parent)
    except ValueError as exc:
        raise ValueError(f"{path}: {exc}") from None


def preset_names() -> list[str]:
    """Names of the bundled presets (``replay/sim/presets/*.toml``), sorted."""
    return sorted(p.stem for p in PRESETS_DIR.glob("*.toml"))


def load_preset(name: str) -> RocketConfig:
    """Load a bundled preset by name.

    Raises:
        ValueError: ``unknown preset "x" (presets: gentle high-power model two-stage)``.
    """
    path = PRESETS_DIR / f"{name}.toml"
    if name not in preset_names():
        raise ValueError(f'unknown preset "{name}" (presets: {" ".join(preset_names())})')
    return load_rocket_config(path)
