"""Flight simulator: a 6-DoF fin-stabilised rocket, its sensors, and the truth beside them.

The flight (:func:`simulate`) is integrated with a fixed-step RK4 at >= 1 kHz whose step
divides the IMU period exactly, so the truth is sampled at exactly the IMU times:

- rail: the rocket slides along the rail (no rotation) until it has run ``rail_length_m``;
- free flight: thrust along the rocket axis, drag along the air-relative velocity,
  normal force at the CP (weathercocking), pitch/yaw and roll damping, fin-cant roll,
  gravity (flat Earth, g0), wind with shear and gusts, ISA air;
- apogee (vd crosses zero after the last burnout), drogue ``drogue_delay_s`` later, main
  descending through ``main_alt_m``, landing (ground contact → landed, the rocket stays put).

Frames: NED from the pad; the *rocket frame* has x along the nose; the *body frame* is the
IMU's own frame, which holds the rocket axis at ``axis`` (``+x`` = a nose-forward autopilot).
``Truth.q_nb`` rotates body (IMU) vectors into NED.

Sensor models (after the flight, vectorised):

- IMU at ``imu_rate_hz``: specific force f = a − g and angular rate in the body frame, with
  the error terms of :class:`~replay.sim.rocket_config.GyroConfig`/``AccelConfig``; the gyro
  also senses the Earth's rotation (15 °/h).
- barometer: the day's pressure at the rocket's altitude (``[atmosphere]``: ISA by default), the
  static-port error (a fraction of the dynamic pressure, a transonic bump, an α² term; none by
  default), first-order lag, bias, noise.
- GPS: WGS-84 lat/lon/alt (local-tangent-plane conversion with the meridian and prime-vertical
  radii at the pad), NED velocity, noise and drift, outages. **Latency:** a fix is stamped when
  it reaches the flight computer, as ArduPilot and PX4 stamp theirs — ``log.gps_time_s`` is the
  fix's valid time + ``config.sensors.gps.latency_s``, and the tlog carries it in that order.
  An estimator compensates with a GPS delay parameter (PX4 ``EKF2_GPS_DELAY``). Lock lost above
  an acceleration or a speed, rare outliers.
- magnetometer (``[sensors.mag]``, none by default): the Earth's field through hard and soft iron.
- rows (``[sensors.timing]``, off by default): the IMU rows thinned to 20–100 Hz with jitter and
  gaps as telemetry delivers them; the truth is kept at exactly those rows.

Everything random comes from one ``numpy.random.Generator`` per stream (wind, IMU, baro,
GPS, then magnetometer, rows, high-g accelerometer, GPS outliers) spawned from ``seed``, so a
seed gives the same flight bit for bit, and a preset the same flight as before those existed.
"""

from __future__ import annotations

import bisect
import csv
import json
import math
import sys
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from estimator.baseline.motor import LinearMass, PiecewiseThrustCurve
from estimator.math import quaternion as quat
from estimator.math.constants import EARTH_RATE_RPS
from estimator.math.euler import euler_from_quat, tilt_deg
from estimator.rocket_axis import AXIS_NAMES
from estimator.samples import SensorLog
from estimator.state import EST_CSV_COLUMNS, EVENT_KEYS, Phase
from replay.sim import atmosphere
from replay.sim.rocket_config import GpsConfig, RocketConfig, StageConfig, check_axis, load_preset

FloatArray = NDArray[np.float64]

G0 = atmosphere.G0_MPS2
WGS84_A_M = 6378137.0
WGS84_E2 = 6.69437999014e-3

TRUTH_COLUMNS = EST_CSV_COLUMNS
MAX_FLIGHT_S = 3600.0
GUST_DT_S = 0.05

# C_br: rocket frame (x = nose) → IMU body frame; first column = the rocket axis in the body frame.
_MOUNTINGS = {
    "+x": ((1, 0, 0), (0, 1, 0), (0, 0, 1)),
    "-x": ((-1, 0, 0), (0, -1, 0), (0, 0, 1)),
    "+y": ((0, -1, 0), (1, 0, 0), (0, 0, 1)),
    "-y": ((0, 1, 0), (-1, 0, 0), (0, 0, 1)),
    "+z": ((0, 0, -1), (0, 1, 0), (1, 0, 0)),
    "-z": ((0, 0, 1), (0, 1, 0), (-1, 0, 0)),
}


# --- results ------------------------------------------------------------------------------------


@dataclass(frozen=True)
class Truth:
    """What really happened, sampled at exactly ``log.imu_time_s``. SI, NED from the pad."""

    time_s: FloatArray
    """Vehicle time (s), identical to ``log.imu_time_s``, shape (N,)."""
    q_nb: FloatArray
    """Attitude, IMU body → NED, Hamilton scalar first, shape (N, 4)."""
    pos_ned_m: FloatArray
    """Position from the pad (m), shape (N, 3)."""
    vel_ned_mps: FloatArray
    """Velocity (m/s), shape (N, 3)."""
    phase: NDArray[np.str_]
    """Flight phase per sample, :class:`~estimator.state.Phase` values, shape (N,)."""
    rocket_axis_b: FloatArray
    """The nose direction in the IMU body frame (unit vector, shape (3,))."""
    events: dict[str, Any]
    """The est.events.json keys: liftoff_s, burnout_s (list), apogee_s, apogee_m (above the pad),
    drogue_s, main_s, landing_s, landing_north_m, landing_east_m; None when it did not happen."""
    pad_lat_deg: float
    pad_lon_deg: float
    pad_alt_m: float
    """Pad altitude above mean sea level (m)."""
    omega_b_rps: FloatArray = field(default_factory=lambda: np.zeros((0, 3)))
    """True angular rate in the body frame (rad/s), shape (N, 3) (no Earth rate)."""
    specific_force_b_mps2: FloatArray = field(default_factory=lambda: np.zeros((0, 3)))
    """True specific force a − g in the body frame (m/s²), shape (N, 3)."""
    gps_latency_s: float = 0.0
    """The GPS fixes' delivery delay: a fix stamped t describes the rocket at t − latency."""

    def tilt_deg(self) -> FloatArray:
        """Tilt (°) per sample: the rocket axis from NED up."""
        return np.asarray(tilt_deg(self.q_nb, self.rocket_axis_b), dtype=np.float64)

    def headline(self) -> dict[str, float]:
        """Headline figures: max altitude (m), max speed (m/s), peak axial g, max |roll rate| (°/s)."""
        axial = self.specific_force_b_mps2 @ self.rocket_axis_b
        roll = self.omega_b_rps @ self.rocket_axis_b
        return {
            "max_altitude_m": float(np.max(-self.pos_ned_m[:, 2])),
            "max_speed_mps": float(np.max(np.linalg.norm(self.vel_ned_mps, axis=1))),
            "peak_axial_g": float(np.max(axial) / G0),
            "max_roll_rate_dps": float(np.degrees(np.max(np.abs(roll)))),
        }


@dataclass(frozen=True)
class ImuErrors:
    """The IMU errors one seed drew: a_m = G_a·f + b_a (+ walk, noise); w_m = G_g·w + b_g (+ ...)."""

    accel_g: FloatArray
    """G_a = diag(1 + scale) · (I + misalignment), shape (3, 3)."""
    accel_bias_mps2: FloatArray
    gyro_g: FloatArray
    gyro_bias_rps: FloatArray
    """Turn-on gyro bias (rad/s); the random walk starts from it."""
    gyro_g_sensitivity_rps_per_mps2: float


@dataclass(frozen=True)
class SimulatedFlight:
    """A simulated flight: what the flight computer logged, and the truth."""

    log: SensorLog
    truth: Truth
    config: RocketConfig
    imu_errors: ImuErrors | None = None


# --- motors -------------------------------------------------------------------------------------


@dataclass(frozen=True)
class StageBurn:
    """One motor stage of a flight: when it burns, and its thrust and propellant curves."""

    ignition_s: float
    burnout_s: float
    thrust: Any  # callable: time from ignition (array) -> N
    propellant: Any  # callable: time from ignition (array) -> kg left
    motor_dry_kg: float
    separation_kg: float


def _impulse_fraction(time_s: FloatArray, thrust_n: FloatArray, tau: FloatArray) -> FloatArray:
    """Fraction of the total impulse delivered by τ for a piecewise-linear curve (exact)."""
    cum = np.concatenate([[0.0], np.cumsum(np.diff(time_s) * (thrust_n[1:] + thrust_n[:-1]) / 2)])
    tau = np.clip(tau, time_s[0], time_s[-1])
    i = np.clip(np.searchsorted(time_s, tau, side="right") - 1, 0, len(time_s) - 2)
    f_tau = np.interp(tau, time_s, thrust_n)
    return (cum[i] + (tau - time_s[i]) * (thrust_n[i] + f_tau) / 2) / cum[-1]


def _stage_models(stage: StageConfig) -> tuple[Any, Any, float, float]:
    """(thrust(τ), propellant(τ), dry motor mass, burn time) of one stage, τ from its ignition."""
    if stage.eng is not None:
        eng = stage.eng
        prop0 = eng.propellant_mass_kg if stage.propellant_mass_kg < 0 else stage.propellant_mass_kg
        dry = eng.dry_mass_kg if stage.motor_dry_mass_kg < 0 else stage.motor_dry_mass_kg
        burn = eng.burnout_s
        thrust = eng.thrust_n
        times, points = eng.time_s, eng.thrust_n_points
        model = stage.mass_model or "impulse"
        if model == "impulse":

            def propellant(tau: FloatArray) -> FloatArray:
                return prop0 * (1.0 - _impulse_fraction(times, points, tau))

            return thrust, propellant, dry, burn
    else:
        curve = PiecewiseThrustCurve(
            stage.peak_thrust_n, stage.ramp_end_s, stage.hold_end_s, stage.decay_n_per_s
        )
        prop0, dry, burn = stage.propellant_mass_kg, max(stage.motor_dry_mass_kg, 0.0), curve.burnout_s
        thrust = curve.thrust_n
        model = stage.mass_model or "linear"
        if model == "impulse":
            tt = np.linspace(0.0, burn, 2001)
            points = np.asarray(curve.thrust_n(tt))

            def propellant(tau: FloatArray) -> FloatArray:
                return prop0 * (1.0 - _impulse_fraction(tt, points, tau))

            return thrust, propellant, dry, burn
    linear = LinearMass(initial_kg=prop0 + dry + 1e-300, final_kg=dry + 1e-300, burnout_s=burn)

    def propellant_linear(tau: FloatArray) -> FloatArray:
        return np.asarray(linear.mass_kg(tau)) - dry

    return thrust, propellant_linear, dry, burn


def stage_schedule(config: RocketConfig, first_ignition_s: float) -> list[StageBurn]:
    """Each stage's ignition and burnout times (s, absolute) and its thrust and propellant curves."""
    stages: list[StageBurn] = []
    t = first_ignition_s
    for i, stage in enumerate(config.stages):
        thrust, propellant, dry, burn = _stage_models(stage)
        t = t + stage.ignition_delay_s if i else first_ignition_s + stage.ignition_delay_s
        stages.append(StageBurn(t, t + burn, thrust, propellant, dry, stage.separation_mass_kg))
        t = t + burn
    return stages


def thrust_and_mass(
    config: RocketConfig, stages: list[StageBurn], t_abs: FloatArray
) -> tuple[FloatArray, FloatArray]:
    """Total thrust (N) and mass (kg) at absolute times: airframe + motors − what has separated."""
    thrust = np.zeros_like(t_abs)
    mass = np.full_like(t_abs, config.rocket.dry_mass_kg)
    for i, s in enumerate(stages):
        tau = t_abs - s.ignition_s
        thrust += np.where(tau >= 0, np.asarray(s.thrust(tau), dtype=np.float64), 0.0)
        mass += s.motor_dry_kg + np.asarray(s.propellant(tau), dtype=np.float64)
        if s.separation_kg > 0 and i + 1 < len(stages):
            dropped = t_abs >= stages[i + 1].ignition_s
            mass -= np.where(dropped, s.separation_kg + s.motor_dry_kg, 0.0)
    return thrust, mass


# --- the rigid-body flight ----------------------------------------------------------------------


def _pad_attitude(config: RocketConfig) -> FloatArray:
    """q_nr on the rail: yaw = heading, pitch = 90° − inclination, roll = pad roll (ZYX)."""
    launch = config.launch
    yaw = math.radians(launch.heading_deg)
    pitch = math.radians(90.0 - launch.inclination_deg)
    roll = math.radians(launch.pad_roll_deg)
    qz = np.array([math.cos(yaw / 2), 0.0, 0.0, math.sin(yaw / 2)])
    qy = np.array([math.cos(pitch / 2), 0.0, math.sin(pitch / 2), 0.0])
    qx = np.array([math.cos(roll / 2), math.sin(roll / 2), 0.0, 0.0])
    return quat.normalize(quat.multiply(quat.multiply(qz, qy), qx))


def _gust_series(
    config: RocketConfig, rng: np.random.Generator, duration_s: float, dt_s: float
) -> FloatArray:
    """Horizontal gusts (north, east) (m/s) on a grid of ``dt_s``: first-order Gauss-Markov.

    Implements: x[k+1] = φ·x[k] + σ·sqrt(1 − φ²)·w[k], φ = exp(−Δt/τ), x[0] ~ N(0, σ²).
    """
    n = int(math.ceil(duration_s / dt_s)) + 2
    sigma, tau = config.wind.gust_sigma_mps, config.wind.gust_time_s
    w = rng.standard_normal((n, 2))
    out = np.empty((n, 2))
    if sigma == 0:
        return np.zeros((n, 2))
    phi = math.exp(-dt_s / tau)
    drive = sigma * math.sqrt(1 - phi * phi)
    out[0] = sigma * w[0]
    for k in range(1, n):
        out[k] = phi * out[k - 1] + drive * w[k]
    return out


@dataclass
class _Flight:
    """The integrator's output: samples from the first flight IMU index to landing."""

    first_index: int
    states: FloatArray  # (M, 13): pn pe pd vn ve vd qw qx qy qz p q r (rocket frame rates)
    specific_force_r: FloatArray  # (M, 3) rocket frame
    air: FloatArray  # (M, 4): density kg/m³, speed of sound m/s, wind north, wind east m/s
    events: dict[str, Any]
    landed_state: FloatArray | None  # (13,) the resting state, None if it never landed


@dataclass
class FlightModel:
    """The rocket's equations of motion, as pure-python scalar functions (fast per call).

    ``free(y, thrust, mass, rho, wn, we, cd, cda)`` and ``rail(...)`` return ``(ẏ, f_r)``: the
    13-state derivative (pn pe pd, vn ve vd, q_nr, ω_r) and the specific force in the rocket
    frame; ``environment(t, y)`` gives (ρ, a, wind north, wind east, Cd) and
    ``canopy_cda(t, drogue_s, main_s)`` the parachutes' Cd·A. The integrator of
    :func:`simulate` and the benchmark's scipy peer both call these.
    """

    free: Callable[..., tuple[tuple[float, ...], tuple[float, float, float]]]
    rail: Callable[..., tuple[tuple[float, ...], tuple[float, float, float]]]
    environment: Callable[[float, list[float]], tuple[float, float, float, float, float]]
    canopy_cda: Callable[[float, float | None, float | None], float]
    q_pad: FloatArray
    rail_dir_ned: tuple[float, float, float]


def day_atmosphere(config: RocketConfig) -> atmosphere.Atmosphere:
    """The flight's air from ``[atmosphere]`` (the ISA when every offset is zero)."""
    atm = config.atmosphere
    return atmosphere.Atmosphere(
        temperature_offset_k=atm.temperature_offset_k,
        lapse_k_per_m=atm.lapse_rate_k_per_km / 1000.0,
        pad_alt_m=config.launch.pad_alt_m,
        pad_pressure_offset_pa=atm.pad_pressure_offset_pa,
    )


def flight_model(config: RocketConfig, rng_wind: np.random.Generator) -> FlightModel:
    """Build the equations of motion of ``config``; gusts are drawn from ``rng_wind``.

    Implements: ẏ = (v, R(q)·F/m + g, ½ q ⊗ (0, ω), I⁻¹(M − ω × Iω)) with, in the rocket frame,
    F = thrust·x̂ − ½ρV·Cd·A·v_air − ½ρV·CNα·A·v_air⊥ (− ½ρV·CdA_chute·v_air) and
    M = l·x̂ × N (restoring, l = CP − CG) − ¼ρV·A·d²·Cmq·ω⊥ + (½ρV²·A·d·Cl0 − ¼ρV·A·d²·Clp·p)·x̂
    (+ attach·x̂ × F_chute − c·ω under a canopy); I = diag(Ixx, Iyy, Iyy)·m/m₀.
    On the rail: 1-D along the rail, s̈ = (thrust − ½ρṡ²·Cd·A)/m + g·u_d, held while s̈ < 0 at rest.
    """
    rocket, launch, wind, rec = config.rocket, config.launch, config.wind, config.recovery
    m_ref = float(thrust_and_mass(config, stage_schedule(config, 0.0), np.array([0.0]))[1][0])
    gust_dt = GUST_DT_S
    gusts = _gust_series(config, rng_wind, MAX_FLIGHT_S + 10, gust_dt)
    gust_n = gusts[:, 0].tolist()
    gust_e = gusts[:, 1].tolist()
    wind_to = math.radians(wind.from_deg + 180.0)
    wind_n0, wind_e0 = wind.speed_mps * math.cos(wind_to), wind.speed_mps * math.sin(wind_to)

    area = rocket.reference_area_m2
    diam = rocket.diameter_m
    arm = rocket.static_margin_m
    cna_a = rocket.cn_alpha_per_rad * area
    cmq_k = 0.25 * area * diam * diam * rocket.pitch_damping_coeff
    clp_k = 0.25 * area * diam * diam * rocket.roll_damping_coeff
    cl0_k = area * diam * rocket.fin_cant_roll_coeff
    ixx0, iyy0 = rocket.roll_inertia_kgm2, rocket.pitch_inertia_kgm2
    attach = rec.attach_from_cg_m
    swing = rec.swing_damping_nms
    cd_machs = [m for m, _ in rocket.cd_mach]
    cd_values = [c for _, c in rocket.cd_mach]
    g = G0

    def free(
        y: list[float], thrust: float, mass: float, rho: float, wn: float, we: float, cd: float, cda: float
    ):
        _, _, _, vn, ve, vd, qw, qx, qy, qz, p, q, r = y
        xx, yy, zz = qx * qx, qy * qy, qz * qz
        xy, xz, yz = qx * qy, qx * qz, qy * qz
        wx, wy, wz = qw * qx, qw * qy, qw * qz
        r00, r01, r02 = 1 - 2 * (yy + zz), 2 * (xy - wz), 2 * (xz + wy)
        r10, r11, r12 = 2 * (xy + wz), 1 - 2 * (xx + zz), 2 * (yz - wx)
        r20, r21, r22 = 2 * (xz - wy), 2 * (yz + wx), 1 - 2 * (xx + yy)
        an, ae = vn - wn, ve - we
        ub = r00 * an + r10 * ae + r20 * vd
        vb = r01 * an + r11 * ae + r21 * vd
        wb = r02 * an + r12 * ae + r22 * vd
        speed = math.sqrt(ub * ub + vb * vb + wb * wb)
        fx, fy, fz = thrust, 0.0, 0.0
        mx = my = mz = 0.0
        if speed > 1e-6:
            hrv = 0.5 * rho * speed
            kd = hrv * area * cd  # drag: −½ρV·Cd·A·v_air
            kn = hrv * cna_a  # normal force: −½ρV·CNα·A·v_air⊥, at the CP
            fx -= kd * ub
            fy -= (kd + kn) * vb
            fz -= (kd + kn) * wb
            my = -arm * kn * wb - rho * speed * cmq_k * q
            mz = arm * kn * vb - rho * speed * cmq_k * r
            mx = hrv * speed * cl0_k - rho * speed * clp_k * p
            if cda > 0:
                kc = hrv * cda
                fx -= kc * ub
                fy -= kc * vb
                fz -= kc * wb
                my += attach * kc * wb
                mz -= attach * kc * vb
        if cda > 0:
            mx -= swing * p
            my -= swing * q
            mz -= swing * r
        sx, sy, sz = fx / mass, fy / mass, fz / mass
        scale = mass / m_ref
        ixx, iyy = ixx0 * scale, iyy0 * scale
        return (
            vn,
            ve,
            vd,
            r00 * sx + r01 * sy + r02 * sz,
            r10 * sx + r11 * sy + r12 * sz,
            r20 * sx + r21 * sy + r22 * sz + g,
            0.5 * (-qx * p - qy * q - qz * r),
            0.5 * (qw * p + qy * r - qz * q),
            0.5 * (qw * q - qx * r + qz * p),
            0.5 * (qw * r + qx * q - qy * p),
            mx / ixx,
            (my - (ixx - iyy) * r * p) / iyy,
            (mz - (iyy - ixx) * p * q) / iyy,
        ), (sx, sy, sz)

    q_pad = _pad_attitude(config)
    rail_r = quat.to_matrix(q_pad)
    un, ue, ud = (float(v) for v in rail_r[:, 0])
    # Gravity in the rocket frame (for the specific force on the rail): R^T (0, 0, -g).
    gr = (-g * float(rail_r[2, 0]), -g * float(rail_r[2, 1]), -g * float(rail_r[2, 2]))

    def rail(
        y: list[float], thrust: float, mass: float, rho: float, wn: float, we: float, cd: float, cda: float
    ):
        vn, ve, vd = y[3], y[4], y[5]
        s_dot = vn * un + ve * ue + vd * ud
        a = (thrust - 0.5 * rho * s_dot * abs(s_dot) * area * cd) / mass + g * ud
        if s_dot <= 0 and a < 0:
            a = 0.0
        # specific force = a·u − g, in the rocket frame: a along x, minus gravity.
        return (vn, ve, vd, a * un, a * ue, a * ud, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0), (
            a + gr[0],
            gr[1],
            gr[2],
        )

    pad_alt = launch.pad_alt_m
    air_at = day_atmosphere(config).density_and_sound_speed
    ref_alt, shear_exp = wind.reference_alt_m, wind.shear_exponent
    n_gust = len(gust_n) - 1
    cd_const = rocket.cd
    n_cd = len(cd_machs)

    def environment(t: float, y: list[float]) -> tuple[float, float, float, float, float]:
        alt_agl = -y[2]
        rho, sound = air_at(pad_alt + alt_agl)
        shear = (max(alt_agl, 1.0) / ref_alt) ** shear_exp if shear_exp else 1.0
        gi = min(max(t, 0.0) / gust_dt, n_gust - 1e-9)
        gk = int(gi)
        gf = gi - gk
        wn = wind_n0 * shear + gust_n[gk] + gf * (gust_n[gk + 1] - gust_n[gk])
        we = wind_e0 * shear + gust_e[gk] + gf * (gust_e[gk + 1] - gust_e[gk])
        if not n_cd:
            return rho, sound, wn, we, cd_const
        mach = math.sqrt((y[3] - wn) ** 2 + (y[4] - we) ** 2 + y[5] ** 2) / sound
        i = bisect.bisect_right(cd_machs, mach)
        if i == 0:
            return rho, sound, wn, we, cd_values[0]
        if i == n_cd:
            return rho, sound, wn, we, cd_values[-1]
        f0 = (mach - cd_machs[i - 1]) / (cd_machs[i] - cd_machs[i - 1])
        return rho, sound, wn, we, cd_values[i - 1] + f0 * (cd_values[i] - cd_values[i - 1])

    drogue_cda, main_cda, inflation = rec.drogue_cd_area_m2, rec.main_cd_area_m2, rec.inflation_s

    def canopy_cda(t: float, drogue_s: float | None, main_s: float | None) -> float:
        cda = 0.0
        if drogue_s is not None and t >= drogue_s:
            cda += drogue_cda * (min(1.0, (t - drogue_s) / inflation) if inflation else 1.0)
        if main_s is not None and t >= main_s:
            cda += main_cda * (min(1.0, (t - main_s) / inflation) if inflation else 1.0)
        return cda

    return FlightModel(free, rail, environment, canopy_cda, q_pad, (un, ue, ud))


def _axpy(y: Sequence[float], c: float, k: Sequence[float]) -> tuple[float, ...]:
    """y + c·k for the 13-state vector, written out (3x faster than a comprehension)."""
    y0, y1, y2, y3, y4, y5, y6, y7, y8, y9, y10, y11, y12 = y
    k0, k1, k2, k3, k4, k5, k6, k7, k8, k9, k10, k11, k12 = k
    return (
        y0 + c * k0,
        y1 + c * k1,
        y2 + c * k2,
        y3 + c * k3,
        y4 + c * k4,
        y5 + c * k5,
        y6 + c * k6,
        y7 + c * k7,
        y8 + c * k8,
        y9 + c * k9,
        y10 + c * k10,
        y11 + c * k11,
        y12 + c * k12,
    )


def _rk4_update(y: Sequence[float], h6: float, a, b, c, d) -> tuple[float, ...]:
    """y + h/6·(k1 + 2k2 + 2k3 + k4), then the quaternion (elements 6–9) renormalised."""
    s0 = y[0] + h6 * (a[0] + 2.0 * (b[0] + c[0]) + d[0])
    s1 = y[1] + h6 * (a[1] + 2.0 * (b[1] + c[1]) + d[1])
    s2 = y[2] + h6 * (a[2] + 2.0 * (b[2] + c[2]) + d[2])
    s3 = y[3] + h6 * (a[3] + 2.0 * (b[3] + c[3]) + d[3])
    s4 = y[4] + h6 * (a[4] + 2.0 * (b[4] + c[4]) + d[4])
    s5 = y[5] + h6 * (a[5] + 2.0 * (b[5] + c[5]) + d[5])
    s6 = y[6] + h6 * (a[6] + 2.0 * (b[6] + c[6]) + d[6])
    s7 = y[7] + h6 * (a[7] + 2.0 * (b[7] + c[7]) + d[7])
    s8 = y[8] + h6 * (a[8] + 2.0 * (b[8] + c[8]) + d[8])
    s9 = y[9] + h6 * (a[9] + 2.0 * (b[9] + c[9]) + d[9])
    inv = 1.0 / math.sqrt(s6 * s6 + s7 * s7 + s8 * s8 + s9 * s9)
    s10 = y[10] + h6 * (a[10] + 2.0 * (b[10] + c[10]) + d[10])
    s11 = y[11] + h6 * (a[11] + 2.0 * (b[11] + c[11]) + d[11])
    s12 = y[12] + h6 * (a[12] + 2.0 * (b[12] + c[12]) + d[12])
    return (s0, s1, s2, s3, s4, s5, s6 * inv, s7 * inv, s8 * inv, s9 * inv, s10, s11, s12)


def _integrate(
    config: RocketConfig,
    stages: list[StageBurn],
    *,
    imu_rate_hz: float,
    substeps: int,
    first_index: int,
    rng_wind: np.random.Generator,
    progress: bool | Callable[[float], None],
) -> _Flight:
    """RK4 from the IMU sample at or before first ignition to touchdown.

    Implements: y[n+1] = y[n] + h/6·(k1 + 2k2 + 2k3 + k4) on :func:`flight_model`'s equations;
    air density, wind and Cd are evaluated once per step at its start (they change by < 1e-4
    over 1 ms); thrust and mass at the step's start, middle and end.
    """
    launch, rec = config.launch, config.recovery
    h = 1.0 / (imu_rate_hz * substeps)
    n0 = first_index * substeps
    t_ign = stages[0].ignition_s
    t_motor_end = max(s.burnout_s for s in stages)
    last_burnout = stages[-1].burnout_s

    # Thrust and mass per step at its start (right limit), middle and end (left limit): RK4 then
    # integrates each step's smooth piece, and a burnout on a step boundary costs no error.
    n_motor = int(math.ceil((t_motor_end - n0 * h) / h)) + 4
    t_steps = (n0 + np.arange(n_motor)) * h
    edge = 1e-6 * h
    tables = [thrust_and_mass(config, stages, t_steps + dt) for dt in (edge, 0.5 * h, h - edge)]
    thrust_start, thrust_mid, thrust_end = (tab[0].tolist() for tab in tables)
    mass_start, mass_mid, mass_end = (tab[1].tolist() for tab in tables)
    n_tab = n_motor
    final_mass = float(tables[2][1][-1])
    peak_thrust = float(np.max(tables[1][0]))
    g = G0

    model = flight_model(config, rng_wind)
    free, rail, environment, canopy_cda = model.free, model.rail, model.environment, model.canopy_cda
    q_pad = model.q_pad
    un, ue, ud = model.rail_dir_ned
    y = [0.0, 0.0, 0.0, 0.0, 0.0, 0.0, *(float(v) for v in q_pad), 0.0, 0.0, 0.0]
    events: dict[str, Any] = {key: None for key in EVENT_KEYS}
    events["burnout_s"] = [s.burnout_s for s in stages]
    on_rail = True
    liftoff = None
    apogee_s = None
    drogue_s = None
    main_s = None
    max_alt = 0.0
    rail_len = launch.rail_length_m
    states: list[tuple[float, ...]] = []
    forces: list[tuple[float, float, float]] = []
    air: list[tuple[float, float, float, float]] = []
    landed = None
    h2, h6 = h / 2, h / 6
    n = n0
    n_end = n0 + int(MAX_FLIGHT_S / h)
    report = _progress_reporter(progress)
    last_report = n
    main_armed = rec.main_cd_area_m2 > 0
    main_alt = rec.main_alt_m
    while n < n_end:
        t = n * h
        j = n - n0
        if j < n_tab:
            th0, th1, th2 = thrust_start[j], thrust_mid[j], thrust_end[j]
            m0, m1, m2 = mass_start[j], mass_mid[j], mass_end[j]
        else:
            th0 = th1 = th2 = 0.0
            m0 = m1 = m2 = final_mass
        rho, sound, wn, we, cd = environment(t, y)
        cda = canopy_cda(t, drogue_s, main_s)

        deriv = rail if on_rail else free
        k1, sf = deriv(y, th0, m0, rho, wn, we, cd, cda)
        if (n - n0) % substeps == 0:
            states.append(tuple(y))
            forces.append(sf)
            air.append((rho, sound, wn, we))
        y2 = _axpy(y, h2, k1)
        k2, _ = deriv(y2, th1, m1, rho, wn, we, cd, cda)
        y3 = _axpy(y, h2, k2)
        k3, _ = deriv(y3, th1, m1, rho, wn, we, cd, cda)
        y4 = _axpy(y, h, k3)
        k4, _ = deriv(y4, th2, m2, rho, wn, we, cd, cda)
        y_new = _rk4_update(y, h6, k1, k2, k3, k4)
        t_new = t + h
        n += 1

        if on_rail:
            if liftoff is None and (y_new[3] * un + y_new[4] * ue + y_new[5] * ud) > 0:
                liftoff = max(t, t_ign)
            if liftoff is None and t_new > t_motor_end:
                raise ValueError(
                    f"{config.name}: the rocket never left the pad: peak thrust {peak_thrust:.0f} N "
                    f"vs weight {mass_start[0] * g:.0f} N"
                )
            if y_new[0] * un + y_new[1] * ue + y_new[2] * ud >= rail_len and liftoff is not None:
                on_rail = False
        else:
            if -y_new[2] > max_alt:
                max_alt = -y_new[2]
            if apogee_s is None and t_new > last_burnout and y[5] < 0 <= y_new[5]:
                frac = -y[5] / (y_new[5] - y[5])
                apogee_s = t + frac * h
                events["apogee_s"] = apogee_s
                events["apogee_m"] = max(-y[2], -y_new[2])
                if rec.drogue_cd_area_m2 > 0:
                    drogue_s = apogee_s + rec.drogue_delay_s
                    events["drogue_s"] = drogue_s
            if (
                main_armed
                and apogee_s is not None
                and y_new[5] > 0
                and -y_new[2] <= main_alt
                and t_new >= (drogue_s or 0.0)
            ):
                main_s = t_new
                main_armed = False
                events["main_s"] = main_s
            if y_new[2] >= 0 and y_new[5] > 0:
                frac = -y[2] / (y_new[2] - y[2]) if y_new[2] != y[2] else 1.0
                t_land = t + frac * h
                north = y[0] + frac * (y_new[0] - y[0])
                east = y[1] + frac * (y_new[1] - y[1])
                events["landing_s"] = t_land
                events["landing_north_m"] = north
                events["landing_east_m"] = east
                landed = np.array([north, east, 0.0, 0.0, 0.0, 0.0, *y_new[6:10], 0.0, 0.0, 0.0])
                break  # every later IMU sample (steps >= n) is at rest
        y = y_new
        if report is not None and n - last_report >= 20000:
            report(t_new - t_ign)
            last_report = n
    else:
        raise ValueError(f"{config.name}: the flight did not land within {MAX_FLIGHT_S:.0f} s")
    if report is not None:
        report(n * h - t_ign)
        if hasattr(report, "close"):
            report.close()
    events["liftoff_s"] = liftoff
    if events["apogee_m"] is None:
        events["apogee_m"] = max_alt if liftoff is not None else None
    return _Flight(
        first_index=first_index,
        states=np.array(states),
        specific_force_r=np.array(forces),
        air=np.array(air),
        events=events,
        landed_state=landed,
    )


def _progress_reporter(progress: bool | Callable[[float], None]) -> Callable[[float], None] | None:
    """A callback taking the flight time simulated so far (s): the caller's, a tqdm bar on stderr, or none."""
    if callable(progress):
        return progress
    if not progress:
        return None
    from tqdm import tqdm

    bar = tqdm(
        desc="simulating", file=sys.stderr, leave=False, bar_format="{desc}: {n:.0f} s of flight [{elapsed}]"
    )
    done = [0.0]

    def report(flight_s: float) -> None:
        bar.update(flight_s - done[0])
        done[0] = flight_s

    report.close = bar.close  # type: ignore[attr-defined]
    return report


# --- sensors ------------------------------------------------------------------------------------


def _error_matrix(
    scale_error: tuple[float, ...], misalignment_rad: float, rng: np.random.Generator
) -> FloatArray:
    """G = diag(1 + s) · (I + E), E off-diagonal ~ N(0, misalignment²) (non-orthogonal axes)."""
    e = rng.standard_normal((3, 3)) * misalignment_rad
    np.fill_diagonal(e, 0.0)
    return np.diag(1.0 + np.asarray(scale_error)) @ (np.eye(3) + e)


def _random_walk(rng: np.random.Generator, n: int, sigma_per_rts: float, dt_s: float) -> FloatArray:
    """b[k] = Σ_{i<=k} N(0, σ²·Δt) per axis, starting at 0, shape (n, 3)."""
    if sigma_per_rts == 0 or n == 0:
        return np.zeros((n, 3))
    steps = rng.standard_normal((n, 3)) * (sigma_per_rts * math.sqrt(dt_s))
    steps[0] = 0.0
    return np.cumsum(steps, axis=0)


def _imu_model(
    config: RocketConfig,
    truth: Truth,
    thrusting: NDArray[np.bool_],
    imu_rate_hz: float,
    rng: np.random.Generator,
    rng_highg: np.random.Generator,
) -> tuple[FloatArray, FloatArray, ImuErrors]:
    """Measured (accel, gyro) from the true body specific force and rate.

    Implements:
        a_m = clip(G_a·f + b_a + b_a,rw(t) + n_a (+ vibration while thrusting), ±range_g·g0)
        w_m = clip(G_g·(w + w_ie) + b_g + b_g,rw(t) + k_g·f/g0 + n_g, ±range)
    with per-sample noise σ = density·sqrt(rate) and w_ie the Earth rate in the body frame; with
    a high-g accelerometer, a sample where a low-g axis clips is clip(f + b_h + n_h, ±highg_range).
    """
    gyro_cfg, accel_cfg = config.sensors.gyro, config.sensors.accel
    n = len(truth.time_s)
    dt = 1.0 / imu_rate_hz
    accel_g = _error_matrix(accel_cfg.scale_error, math.radians(accel_cfg.misalignment_deg), rng)
    gyro_g = _error_matrix(gyro_cfg.scale_error, math.radians(gyro_cfg.misalignment_deg), rng)
    accel_bias = np.asarray(accel_cfg.bias_mps2, dtype=np.float64)
    gyro_bias = np.radians(np.asarray(gyro_cfg.bias_dps, dtype=np.float64))
    f = truth.specific_force_b_mps2
    lat = math.radians(truth.pad_lat_deg)
    earth_n = EARTH_RATE_RPS * np.array([math.cos(lat), 0.0, -math.sin(lat)])
    earth_b = quat.rotate(quat.conjugate(truth.q_nb), np.broadcast_to(earth_n, (n, 3)))

    accel = f @ accel_g.T + accel_bias
    accel += _random_walk(rng, n, accel_cfg.bias_random_walk_mps2_per_rts, dt)
    accel += rng.standard_normal((n, 3)) * (accel_cfg.noise_density_mps2_per_rthz * math.sqrt(imu_rate_hz))
    if accel_cfg.vibration_mps2 > 0:
        accel += rng.standard_normal((n, 3)) * accel_cfg.vibration_mps2 * thrusting[:, None]
    accel_range = accel_cfg.range_g * G0
    np.clip(accel, -accel_range, accel_range, out=accel)
    if accel_cfg.highg_range_g > 0:
        clipped = np.any(np.abs(accel) >= accel_range, axis=1)
        sigma_h = accel_cfg.highg_noise_density_mps2_per_rthz * math.sqrt(imu_rate_hz)
        highg = f[clipped] + np.asarray(accel_cfg.highg_bias_mps2)
        highg += rng_highg.standard_normal(highg.shape) * sigma_h
        limit = accel_cfg.highg_range_g * G0
        accel[clipped] = np.clip(highg, -limit, limit)

    k_g = math.radians(gyro_cfg.g_sensitivity_dps_per_g) / G0
    gyro = (truth.omega_b_rps + earth_b) @ gyro_g.T + gyro_bias + k_g * f
    gyro += _random_walk(rng, n, math.radians(gyro_cfg.bias_random_walk_dps_per_rts), dt)
    gyro += rng.standard_normal((n, 3)) * (
        math.radians(gyro_cfg.noise_density_dps_per_rthz) * math.sqrt(imu_rate_hz)
    )
    gyro_range = math.radians(gyro_cfg.range_dps)
    np.clip(gyro, -gyro_range, gyro_range, out=gyro)
    errors = ImuErrors(accel_g, accel_bias, gyro_g, gyro_bias, k_g)
    return accel, gyro, errors


@dataclass(frozen=True)
class AirData:
    """The air the rocket flies through, at every IMU sample (zero speed on the pad and landed)."""

    q_pa: FloatArray
    """Dynamic pressure ½ρV² of the air-relative velocity (Pa)."""
    mach: FloatArray
    alpha_rad: FloatArray
    """Angle of attack: between the air-relative velocity and the rocket axis (rad)."""


def _air_data(flight: _Flight, vel_ned: FloatArray, nose_ned: FloatArray, n_pad: int, n: int) -> AirData:
    """Air data at every sample from the integrator's density, speed of sound and wind."""
    q_pa, mach, alpha = np.zeros(n), np.zeros(n), np.zeros(n)
    m = len(flight.air)
    sl = slice(n_pad, n_pad + m)
    rho, sound, wn, we = flight.air.T
    v_air = vel_ned[sl] - np.column_stack([wn, we, np.zeros(m)])
    speed = np.linalg.norm(v_air, axis=1)
    q_pa[sl] = 0.5 * rho * speed**2
    mach[sl] = speed / sound
    cos_a = np.einsum("ij,ij->i", v_air, nose_ned[sl]) / np.maximum(speed, 1e-9)
    alpha[sl] = np.where(speed > 1e-6, np.arccos(np.clip(cos_a, -1.0, 1.0)), 0.0)
    return AirData(q_pa, mach, alpha)


def _mag_model(config: RocketConfig, q_nb: FloatArray, rng: np.random.Generator) -> FloatArray | None:
    """Magnetometer readings (gauss, body frame), None without one.

    Implements: m = S·(C_bn·B_ned) + h + n, B_ned = F·(cos I cos D, cos I sin D, sin I),
    S = diag(1 + s)·(I + E), E symmetric off-diagonal ~ N(0, skew²).
    """
    mag = config.sensors.mag
    if mag.field_gauss <= 0:
        return None
    inc, dec = math.radians(mag.inclination_deg), math.radians(mag.declination_deg)
    b_ned = mag.field_gauss * np.array(
        [math.cos(inc) * math.cos(dec), math.cos(inc) * math.sin(dec), math.sin(inc)]
    )
    e = np.triu(rng.standard_normal((3, 3)) * mag.soft_iron_skew, 1)
    soft = np.diag(1.0 + np.asarray(mag.scale_error)) @ (np.eye(3) + e + e.T)
    b_body = quat.rotate(quat.conjugate(q_nb), np.broadcast_to(b_ned, (len(q_nb), 3)))
    out = b_body @ soft.T + np.asarray(mag.hard_iron_gauss)
    return out + rng.standard_normal(out.shape) * mag.noise_gauss


def telemetry_rows(time_s: FloatArray, timing, rng: np.random.Generator) -> NDArray[np.int64]:
    """Indices of the simulated IMU samples that become rows: a mean interval 1/rate_hz, each
    jittered by N(0, jitter²), gaps of U(gap_min, gap_max) at gap_rate_per_s; the nearest sample
    to each target time, strictly increasing."""
    period = 1.0 / timing.rate_hz
    t0, t1 = float(time_s[0]), float(time_s[-1])
    n_max = (
        int((t1 - t0) / (period * (1 - 2 * timing.jitter_fraction) if timing.jitter_fraction else period)) + 2
    )
    steps = period * (1.0 + timing.jitter_fraction * rng.standard_normal(n_max))
    steps = np.maximum(steps, 0.1 * period)
    gaps = rng.random(n_max) < timing.gap_rate_per_s * period
    steps[gaps] += rng.uniform(timing.gap_min_s, timing.gap_max_s, int(gaps.sum()))
    target = t0 + np.concatenate([[0.0], np.cumsum(steps)])
    target = target[target <= t1]
    idx = np.clip(np.searchsorted(time_s, target), 0, len(time_s) - 1)
    prev = np.clip(idx - 1, 0, len(time_s) - 1)
    idx = np.where(np.abs(time_s[prev] - target) < np.abs(time_s[idx] - target), prev, idx)
    return np.unique(idx)


def static_port_error_pa(baro, air: AirData) -> FloatArray:
    """The static port's pressure error (Pa) at each IMU sample (negative: the port reads low).

    Implements: Δp = −q̄·(c₀ + c_t·exp(−½((M − 1)/w)²) + c_α·α²), q̄ = ½ρV² of the air-relative
    velocity, M its Mach number, α the angle between it and the rocket axis.
    """
    bump = np.exp(-0.5 * ((air.mach - 1.0) / baro.transonic_width_mach) ** 2)
    coeff = baro.static_port_q_fraction + baro.transonic_q_fraction * bump
    coeff = coeff + baro.aoa_q_fraction_per_rad2 * air.alpha_rad**2
    return -air.q_pa * coeff


def _baro_model(
    config: RocketConfig, truth: Truth, air: AirData, rng: np.random.Generator
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """(time_s, pressure_pa, temperature_c) of the barometer.

    Implements: p_m[k] = y[k] + bias + n, y[k] = y[k−1] + α·(p(h(t_k)) + Δp(t_k) − y[k−1]),
    α = 1 − exp(−Δt/τ) (a first-order lag), p(h) the day's static pressure (``[atmosphere]``),
    Δp the static-port error (:func:`static_port_error_pa`, zero by default).
    """
    baro = config.sensors.baro
    t0, t1 = float(truth.time_s[0]), float(truth.time_s[-1])
    times = t0 + np.arange(int(math.floor((t1 - t0) * baro.rate_hz)) + 1) / baro.rate_hz
    alt = truth.pad_alt_m - np.interp(times, truth.time_s, truth.pos_ned_m[:, 2])
    p_true = day_atmosphere(config).pressure_pa(alt)
    if baro.static_port_q_fraction or baro.transonic_q_fraction or baro.aoa_q_fraction_per_rad2:
        p_true = p_true + np.interp(times, truth.time_s, static_port_error_pa(baro, air))
    if baro.lag_s > 0:
        alpha = 1.0 - math.exp(-1.0 / (baro.rate_hz * baro.lag_s))
        lagged = np.empty_like(p_true)
        acc = float(p_true[0])
        for k, p in enumerate(p_true.tolist()):
            acc += alpha * (p - acc)
            lagged[k] = acc
        p_true = lagged
    pressure = p_true + baro.bias_pa + rng.standard_normal(len(times)) * baro.noise_pa
    return times, pressure, np.full(len(times), baro.temperature_c)


def ned_to_geodetic(
    pos_ned_m: FloatArray, lat0_deg: float, lon0_deg: float, alt0_m: float
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """(lat°, lon°, alt m MSL) of NED positions from a pad, local tangent plane on WGS-84.

    Implements: lat = lat0 + n/(M + h0), lon = lon0 + e/((N + h0)·cos lat0), alt = h0 − d, with
    M = a(1 − e²)/(1 − e² sin² lat0)^1.5 and N = a/sqrt(1 − e² sin² lat0) (good to < 1 mm
    per km over a rocket's range).
    """
    lat0 = math.radians(lat0_deg)
    s2 = math.sin(lat0) ** 2
    m_radius = WGS84_A_M * (1 - WGS84_E2) / (1 - WGS84_E2 * s2) ** 1.5
    n_radius = WGS84_A_M / math.sqrt(1 - WGS84_E2 * s2)
    pos = np.asarray(pos_ned_m, dtype=np.float64)
    lat = lat0_deg + np.degrees(pos[..., 0] / (m_radius + alt0_m))
    lon = lon0_deg + np.degrees(pos[..., 1] / ((n_radius + alt0_m) * math.cos(lat0)))
    return lat, lon, alt0_m - pos[..., 2]


def _gauss_markov(rng: np.random.Generator, n: int, sigma: FloatArray, phi: float) -> FloatArray:
    out = np.empty((n, len(sigma)))
    w = rng.standard_normal((n, len(sigma)))
    drive = np.sqrt(1 - phi * phi) * sigma
    out[0] = sigma * w[0]
    for k in range(1, n):
        out[k] = phi * out[k - 1] + drive * w[k]
    return out


def receiver_lag_s(time_s: FloatArray, specific_force_b_mps2: FloatArray, gps: GpsConfig) -> FloatArray:
    """How far behind the rocket a receiver's solution is (s), per truth sample (GpsConfig.dynamic_limit_g).

    Implements: dτ/dt = (τ_max − τ)/T while |f| > limit, −τ/T below it (τ(0) = 0), integrated
    exactly per step (τ relaxes towards its target by 1 − exp(−Δt/T)).
    """
    lag = np.zeros(len(time_s))
    if gps.dynamic_limit_g <= 0 or gps.dynamic_lag_max_s <= 0:
        return lag
    above = np.linalg.norm(specific_force_b_mps2, axis=1) > gps.dynamic_limit_g * G0
    decay = np.exp(-np.diff(time_s, prepend=time_s[0]) / gps.dynamic_lag_time_s)
    tau = 0.0
    for i in range(len(time_s)):  # (~100k truth samples in a 4-min flight: 40 ms, cheap beside it)
        target = gps.dynamic_lag_max_s if above[i] else 0.0
        tau = target + (tau - target) * decay[i]
        lag[i] = tau
    return lag


def _gps_model(
    config: RocketConfig, truth: Truth, rng: np.random.Generator, rng_outlier: np.random.Generator
) -> dict[str, Any]:
    """GPS columns of the SensorLog: fixes at rate_hz, stamped at valid time + latency."""
    gps = config.sensors.gps
    t0, t1 = float(truth.time_s[0]), float(truth.time_s[-1])
    valid = t0 + np.arange(int(math.floor((t1 - t0 - gps.latency_s) * gps.rate_hz)) + 1) / gps.rate_hz
    m = len(valid)
    seen = valid - np.interp(
        valid, truth.time_s, receiver_lag_s(truth.time_s, truth.specific_force_b_mps2, gps)
    )
    pos = np.column_stack([np.interp(seen, truth.time_s, truth.pos_ned_m[:, i]) for i in range(3)])
    vel = np.column_stack([np.interp(seen, truth.time_s, truth.vel_ned_mps[:, i]) for i in range(3)])
    white = rng.standard_normal((m, 3)) * np.array(
        [gps.horizontal_sigma_m, gps.horizontal_sigma_m, gps.vertical_sigma_m]
    )
    phi = math.exp(-1.0 / (gps.rate_hz * gps.drift_time_s))
    drift = _gauss_markov(rng, m, gps.drift_sigma_m * np.array([1.0, 1.0, 1.5]), phi)
    pos_m = pos + white + drift
    vel_m = vel + rng.standard_normal((m, 3)) * gps.velocity_sigma_mps
    if gps.outlier_probability > 0:
        jump = rng_outlier.random(m) < gps.outlier_probability
        pos_m[jump] += rng_outlier.standard_normal((int(jump.sum()), 3)) * gps.outlier_sigma_m
    lat, lon, alt = ned_to_geodetic(pos_m, truth.pad_lat_deg, truth.pad_lon_deg, truth.pad_alt_m)

    sats = np.clip(
        gps.satellites + np.round(np.cumsum(rng.normal(0.0, 0.05, m))).astype(np.int64),
        max(4, gps.satellites - 3),
        gps.satellites + 3,
    )
    fix = np.full(m, gps.fix_type, dtype=np.int64)
    outage = np.zeros(m, dtype=bool)
    n_out = rng.poisson(gps.dropout_rate_per_min * (t1 - t0) / 60.0) if gps.dropout_duration_s > 0 else 0
    for start in rng.uniform(t0, t1, n_out):
        outage |= (valid >= start) & (valid < start + gps.dropout_duration_s)
    # lock lost while |f| > lock_loss_g or the speed > lock_loss_speed_mps, regained reacquire_s
    # after it falls back
    for limit, value in (
        (gps.lock_loss_g * G0, np.linalg.norm(truth.specific_force_b_mps2, axis=1)),
        (gps.lock_loss_speed_mps, np.linalg.norm(truth.vel_ned_mps, axis=1)),
    ):
        bad = np.flatnonzero(value > limit) if limit > 0 else np.zeros(0, dtype=np.int64)
        if len(bad):
            t_bad = truth.time_s[bad]
            last = np.searchsorted(t_bad, valid, side="right") - 1
            seen = last >= 0
            outage[seen] |= valid[seen] - t_bad[last[seen]] < gps.reacquire_s
    # During an outage the receiver reports no fix and holds its last position and velocity.
    good = np.flatnonzero(~outage)
    if len(good):
        hold = good[np.clip(np.searchsorted(good, np.arange(m), side="right") - 1, 0, len(good) - 1)]
        lat, lon, alt, vel_m = lat[hold], lon[hold], alt[hold], vel_m[hold]
    fix[outage] = 1
    sats[outage] = rng.integers(0, 4, int(outage.sum()))
    h_acc = np.full(m, math.hypot(gps.horizontal_sigma_m, gps.drift_sigma_m))
    v_acc = np.full(m, math.hypot(gps.vertical_sigma_m, 1.5 * gps.drift_sigma_m))
    vel_acc = np.full(m, gps.velocity_sigma_mps)
    for arr in (h_acc, v_acc, vel_acc):
        arr[outage] = 99.0
    return {
        "gps_time_s": valid + gps.latency_s,
        "gps_lat_deg": lat,
        "gps_lon_deg": lon,
        "gps_alt_m": alt,
        "gps_vel_ned_mps": vel_m,
        "gps_fix_type": fix,
        "gps_satellites": sats.astype(np.int64),
        "gps_h_acc_m": h_acc,
        "gps_v_acc_m": v_acc,
        "gps_vel_acc_mps": vel_acc,
    }


# --- the whole flight ---------------------------------------------------------------------------


def _phases(time_s: FloatArray, events: dict[str, Any], stages: list[StageBurn]) -> NDArray[np.str_]:
    """Phase per sample from the events: pad, boost (a motor burning after lift-off), coast,
    apogee (apogee → drogue), drogue, main, landed."""
    phase = np.full(len(time_s), Phase.PAD.value, dtype="<U6")
    liftoff = events["liftoff_s"]
    if liftoff is None:
        return phase
    phase[time_s >= liftoff] = Phase.COAST.value
    for s in stages:
        phase[(time_s >= max(s.ignition_s, liftoff)) & (time_s < s.burnout_s)] = Phase.BOOST.value
    for key, value in (
        ("apogee_s", Phase.APOGEE),
        ("drogue_s", Phase.DROGUE),
        ("main_s", Phase.MAIN),
        ("landing_s", Phase.LANDED),
    ):
        if events[key] is not None:
            phase[time_s >= events[key]] = value.value
    return phase


def simulate(
    preset_or_config: str | RocketConfig,
    *,
    seed: int = 0,
    imu_rate_hz: float | None = None,
    axis: str | None = None,
    pad_time_s: float | None = None,
    progress: bool | Callable[[float], None] = False,
) -> SimulatedFlight:
    """Simulate one flight: the flight computer's sensor log and the truth beside it.

    Args:
        preset_or_config: a preset name (``replay.sim.rocket_config.preset_names()``) or a config.
        seed: seeds every random stream (wind gusts, IMU, baro, GPS); same seed, same flight.
        imu_rate_hz: IMU sample rate (Hz); None = the config's (400 in every preset).
        axis: the rocket axis in the IMU frame (``+x -x +y -y +z -z``); None = the config's (+x).
        pad_time_s: stationary time before ignition (s); None = the config's (60 s).
        progress: True prints the flight time simulated to stderr; a callable gets it (s).

    Returns:
        The log (IMU from t = 0 s, baro, GPS stamped at arrival), the truth at the IMU times,
        the config and the IMU errors drawn.

    Raises:
        ValueError: unknown preset, bad axis or rate, a rocket that never leaves the pad.
    """
    config = load_preset(preset_or_config) if isinstance(preset_or_config, str) else preset_or_config
    rate = float(config.sensors.imu_rate_hz if imu_rate_hz is None else imu_rate_hz)
    if not (5.0 <= rate <= 5000.0) or not math.isfinite(rate):
        raise ValueError(f"imu_rate_hz = {rate!r} must be in [5, 5000] Hz")
    axis = check_axis(config.sensors.axis if axis is None else axis)
    pad = float(config.launch.pad_time_s if pad_time_s is None else pad_time_s)
    if not (0.0 <= pad <= 3600.0):
        raise ValueError(f"pad_time_s = {pad!r} must be in [0, 3600] s")

    # the first four streams are those of every earlier version (a seed gives the same flight);
    # the real-world models draw from streams of their own
    rng_wind, rng_imu, rng_baro, rng_gps, rng_mag, rng_timing, rng_highg, rng_outlier = (
        np.random.default_rng(s) for s in np.random.SeedSequence(seed).spawn(8)
    )
    if config.sensors.timing.rate_hz and config.sensors.timing.rate_hz >= rate:
        raise ValueError(
            f"[sensors.timing] rate_hz = {config.sensors.timing.rate_hz} must be below the IMU rate {rate} Hz"
        )
    substeps = max(1, math.ceil(config.sensors.integration_rate_hz / rate))
    stages = stage_schedule(config, pad)
    first_index = int(math.floor(pad * rate))
    flight = _integrate(
        config,
        stages,
        imu_rate_hz=rate,
        substeps=substeps,
        first_index=first_index,
        rng_wind=rng_wind,
        progress=progress,
    )
    events = flight.events
    q_pad = _pad_attitude(config)
    rail_r = quat.to_matrix(q_pad)
    pad_force_r = -G0 * rail_r[2]  # R^T (0, 0, −g): the rail holds the rocket up
    pad_state = np.array([0, 0, 0, 0, 0, 0, *q_pad, 0, 0, 0], dtype=np.float64)
    landed = flight.landed_state if flight.landed_state is not None else flight.states[-1]
    n_landed = int(math.ceil(config.recovery.landed_time_s * rate))
    states = np.vstack([np.tile(pad_state, (first_index, 1)), flight.states, np.tile(landed, (n_landed, 1))])
    landed_force_r = -G0 * quat.to_matrix(landed[6:10])[2]
    forces_r = np.vstack(
        [
            np.tile(pad_force_r, (first_index, 1)),
            flight.specific_force_r,
            np.tile(landed_force_r, (n_landed, 1)),
        ]
    )
    n = len(states)
    time_s = np.arange(n) / rate
    c_br = np.array(_MOUNTINGS[axis], dtype=np.float64)
    if any(config.sensors.mounting_error_deg):
        turn = quat.to_matrix(quat.exp(np.radians(np.asarray(config.sensors.mounting_error_deg))))
        c_br = c_br @ turn.T  # the IMU's axes turned by `turn` in the rocket frame
    q_rb = quat.from_matrix(c_br.T)
    q_nb = quat.normalize(quat.multiply(states[:, 6:10], q_rb))
    # keep the quaternion sign continuous (w >= 0 is not required, jumps are confusing)
    flips = np.einsum("ij,ij->i", q_nb[1:], q_nb[:-1]) < 0
    sign = np.concatenate([[1.0], np.where(np.cumsum(flips) % 2 == 1, -1.0, 1.0)])
    q_nb = q_nb * sign[:, None]
    truth = Truth(
        time_s=time_s,
        q_nb=q_nb,
        pos_ned_m=states[:, 0:3].copy(),
        vel_ned_mps=states[:, 3:6].copy(),
        phase=_phases(time_s, events, stages),
        rocket_axis_b=np.array(AXIS_NAMES[axis])
        if not any(config.sensors.mounting_error_deg)
        else c_br[:, 0],
        events=events,
        pad_lat_deg=config.launch.pad_lat_deg,
        pad_lon_deg=config.launch.pad_lon_deg,
        pad_alt_m=config.launch.pad_alt_m,
        omega_b_rps=states[:, 10:13] @ c_br.T,
        specific_force_b_mps2=forces_r @ c_br.T,
        gps_latency_s=config.sensors.gps.latency_s,
    )
    thrusting = np.zeros(n, dtype=bool)
    for s in stages:
        thrusting |= (time_s >= s.ignition_s) & (time_s < s.burnout_s)
    accel, gyro, imu_errors = _imu_model(config, truth, thrusting, rate, rng_imu, rng_highg)
    nose_ned = quat.rotate(q_nb, np.broadcast_to(truth.rocket_axis_b, (n, 3)))
    air = _air_data(flight, truth.vel_ned_mps, nose_ned, first_index, n)
    baro_t, baro_p, baro_temp = _baro_model(config, truth, air, rng_baro)
    mag = _mag_model(config, q_nb, rng_mag)
    gps = _gps_model(config, truth, rng_gps, rng_outlier)
    if config.sensors.timing.rate_hz:
        rows = telemetry_rows(time_s, config.sensors.timing, rng_timing)
        truth = _truth_rows(truth, rows)
        time_s, accel, gyro = time_s[rows], accel[rows], gyro[rows]
        mag = None if mag is None else mag[rows]
    log = SensorLog(
        imu_time_s=time_s,
        accel_mps2=accel,
        gyro_rps=gyro,
        baro_time_s=baro_t,
        baro_pressure_pa=baro_p,
        baro_temperature_c=baro_temp,
        mag_gauss=mag,
        **gps,
    )
    return SimulatedFlight(log=log, truth=truth, config=config, imu_errors=imu_errors)


def _truth_rows(truth: Truth, rows: NDArray[np.int64]) -> Truth:
    """The truth at the chosen rows only (it stays sampled at exactly the log's IMU times)."""
    import dataclasses

    per_row = ("time_s", "q_nb", "pos_ned_m", "vel_ned_mps", "phase", "omega_b_rps", "specific_force_b_mps2")
    return dataclasses.replace(truth, **{name: getattr(truth, name)[rows] for name in per_row})


# --- output -------------------------------------------------------------------------------------


def write_truth_csv(truth: Truth, path: str | Path) -> None:
    """Write the truth in the est.csv columns of docs/contracts.md (one row per IMU sample).

    roll/pitch/yaw are the ZYX Euler angles of q_nb (estimator.math.euler's gimbal-lock
    convention), tilt the rocket axis from NED up.
    """
    euler = np.degrees(euler_from_quat(truth.q_nb))
    tilt = truth.tilt_deg()
    cols = [
        truth.time_s,
        truth.q_nb[:, 0],
        truth.q_nb[:, 1],
        truth.q_nb[:, 2],
        truth.q_nb[:, 3],
        tilt,
        euler[:, 0],
        euler[:, 1],
        euler[:, 2],
        truth.pos_ned_m[:, 0],
        truth.pos_ned_m[:, 1],
        truth.pos_ned_m[:, 2],
        truth.vel_ned_mps[:, 0],
        truth.vel_ned_mps[:, 1],
        truth.vel_ned_mps[:, 2],
    ]
    formats = ["%.6f"] + ["%.9f"] * 4 + ["%.5f"] * 4 + ["%.4f"] * 6
    numeric = np.column_stack(cols)
    with open(path, "w", newline="", encoding="utf-8") as fh:
        fh.write(",".join(TRUTH_COLUMNS) + "\n")
        fmt = ",".join(formats)
        lines = [fmt % tuple(row) for row in numeric.tolist()]
        fh.write(
            "\n".join(f"{line},{phase}" for line, phase in zip(lines, truth.phase.tolist(), strict=True))
        )
        fh.write("\n")


def write_events_json(events: dict[str, Any], path: str | Path) -> None:
    """Write the events in est.events.json form: every contract key present, absent events null."""
    out = {key: events.get(key) for key in EVENT_KEYS}
    if out["burnout_s"] is None:
        out["burnout_s"] = []
    Path(path).write_text(json.dumps(out, indent=2) + "\n", encoding="utf-8")


def read_truth_csv(path: str | Path) -> dict[str, NDArray[Any]]:
    """Read a truth (or est.csv) file back as columns: floats (empty cells NaN), text columns as strings."""
    with open(path, newline="", encoding="utf-8") as fh:
        reader = csv.reader(fh)
        header = next(reader)
        rows = list(reader)
    out: dict[str, NDArray[Any]] = {}
    for i, name in enumerate(header):
        column = [row[i] if i < len(row) else "" for row in rows]
        try:
            out[name] = np.array([float(v) if v else math.nan for v in column])  # empty = NaN
        except ValueError:
            out[name] = np.array(column)  # phase, or any other text column
    return out
