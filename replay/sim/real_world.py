"""A rocket config as the world is: the day, the static port, the GPS, the IMU and the telemetry
drawn at random within what real flights show (issue 13).

The presets fly in the estimator's own model (an ISA day, a perfect static port, GPS that never
drops, an IMU exactly on the rocket's axes, evenly spaced samples). :func:`real_world` returns the
same rocket with every one of those drawn from the spread of real flights; the truth stays exact,
and the same ``rng`` state gives the same draw. The ranges, and what they stand for:

- the day: sea-level temperature ISA ± 30 K, lapse rate 4–9 K/km, pad pressure ISA + N(0, 12 hPa);
- the static port: 0–3 % of the dynamic pressure at every speed, 2–12 % more around Mach 1 (the
  Kairos TeleMega read 130–280 m high at Mach 0.7–1.0: 4–5 % of q̄), and an α² term;
- GPS: latency 0.10–0.20 s, altitude noise 2–3× the horizontal, lock lost above 3.5–6 g or
  above 250–515 m/s (each on half the draws), a fix in 100–500 an outlier of 20–100 m, and on half
  the draws a receiver whose solution falls behind above 4 g (``GpsConfig.dynamic_limit_g``: up to
  1 s, as the Kairos TeleMega's u-blox did in its 9 g boost);
- IMU: a low-g accelerometer of ±8, ±16 or ±24 g with a ±200 g one beside it, the board turned
  by N(0, 1°) per axis, a magnetometer with hard iron N(0, 0.15 G) and 5 % soft iron in the
  pad's field (the World Magnetic Model's, ±5 % in intensity, ±1° in dip, ±2° in declination:
  a site's crustal anomaly and the model's own error);
- the rows: 20–100 Hz, each interval jittered 5–30 %, gaps of 10–130 ms at 0.1–1 per second.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from replay.sim.geomag import earth_field
from replay.sim.rocket_config import (
    AtmosphereConfig,
    MagConfig,
    RocketConfig,
    TimingConfig,
)

SIM_IMU_RATE_HZ = 200.0
"""The simulated IMU rate the telemetry rows are drawn from (above every drawn row rate)."""


def real_world(config: RocketConfig, rng: np.random.Generator) -> RocketConfig:
    """``config`` with the day, the sensors and the telemetry drawn from real-world spreads.

    Args:
        config: the rocket (a preset or any config); its airframe, motors and recovery are kept.
        rng: the draw's generator (seeded by the caller: same state, same draw).

    Returns:
        The config to simulate at :data:`SIM_IMU_RATE_HZ` (its ``sensors.imu_rate_hz``).
    """
    u = rng.uniform
    sensors = config.sensors
    atmosphere = AtmosphereConfig(
        temperature_offset_k=float(u(-30.0, 30.0)),
        lapse_rate_k_per_km=float(u(4.0, 9.0)),
        pad_pressure_offset_pa=float(np.clip(rng.normal(0.0, 1200.0), -3000.0, 3000.0)),
    )
    baro = replace(
        sensors.baro,
        static_port_q_fraction=float(u(0.0, 0.03)),
        transonic_q_fraction=float(u(0.02, 0.12)),
        transonic_width_mach=float(u(0.08, 0.2)),
        aoa_q_fraction_per_rad2=float(u(0.0, 0.5)),
    )
    gps = replace(
        sensors.gps,
        latency_s=float(u(0.10, 0.20)),
        vertical_sigma_m=sensors.gps.horizontal_sigma_m * float(u(2.0, 3.0)),
        lock_loss_g=float(u(3.5, 6.0)) if rng.random() < 0.5 else 0.0,
        lock_loss_speed_mps=float(u(250.0, 515.0)) if rng.random() < 0.5 else 0.0,
        reacquire_s=float(u(1.0, 5.0)),
        outlier_probability=float(u(0.002, 0.01)),
        outlier_sigma_m=float(u(20.0, 100.0)),
    )
    accel = replace(
        sensors.accel,
        range_g=float(rng.choice([8.0, 16.0, 24.0])),
        highg_range_g=200.0,
        highg_noise_density_mps2_per_rthz=0.05,
        highg_bias_mps2=tuple(float(v) for v in rng.normal(0.0, 0.3, 3)),
    )
    pad = config.launch
    wmm = earth_field(pad.pad_lat_deg, pad.pad_lon_deg, pad.pad_alt_m)
    mag = MagConfig(  # the pad's WMM field and a site's crustal anomaly (the draws keep their order)
        field_gauss=wmm.intensity_gauss * float(u(0.95, 1.05)),
        inclination_deg=wmm.inclination_deg + float(u(-1.0, 1.0)),
        declination_deg=wmm.declination_deg + float(u(-2.0, 2.0)),
        hard_iron_gauss=tuple(float(v) for v in rng.normal(0.0, 0.15, 3)),
        scale_error=tuple(float(v) for v in rng.normal(0.0, 0.05, 3)),
        soft_iron_skew=0.03,
        noise_gauss=0.003,
    )
    timing = TimingConfig(
        rate_hz=float(u(20.0, 100.0)),
        jitter_fraction=float(u(0.05, 0.3)),
        gap_rate_per_s=float(u(0.1, 1.0)),
        gap_min_s=0.01,
        gap_max_s=0.13,
    )
    # (drawn last: the draws above stay those of the flights before this one was added)
    gps = replace(gps, dynamic_limit_g=4.0 if rng.random() < 0.5 else 0.0)
    sensors = replace(
        sensors,
        imu_rate_hz=SIM_IMU_RATE_HZ,
        mounting_error_deg=tuple(float(v) for v in rng.normal(0.0, 1.0, 3)),
        accel=accel,
        baro=baro,
        gps=gps,
        mag=mag,
        timing=timing,
    )
    return replace(config, atmosphere=atmosphere, sensors=sensors)
