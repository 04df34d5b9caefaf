"""Attitude updates on the analytic spin (1000 °/s roll + 10 °/s pitch, 20 s): error and speed per method.

Prints, for IMU rates 100/200/400 Hz, the max attitude and tilt error of the seed's
A = I + Δt/2·Ω, the mid-point exponential, the mid-point + coning term and the causal cubic
(Bortz) update, and the run time of each batch integration relative to the seed's.

    .venv/bin/python -m bench attitude_methods
"""

from __future__ import annotations

import time

import numpy as np

from estimator.math import quaternion as quat
from estimator.math.attitude import integrate_gyro
from estimator.math.euler import tilt_deg

ROLL_RPS = np.radians(1000.0)
PITCH_RPS = np.radians(10.0)
PITCH0_RAD = np.radians(80.0)
DURATION_S = 20.0
METHODS = ("seed", "midpoint", "coning", "exact")


def spin(t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """q_nb(t) = Exp(θ(t) e_y) ⊗ Exp(p t e_x) and its body rate (p, ω_y cos pt, −ω_y sin pt)."""
    zeros = np.zeros_like(t)
    q = quat.multiply(
        quat.exp(np.column_stack([zeros, PITCH0_RAD + PITCH_RPS * t, zeros])),
        quat.exp(np.column_stack([ROLL_RPS * t, zeros, zeros])),
    )
    gyro = np.column_stack(
        [np.full_like(t, ROLL_RPS), PITCH_RPS * np.cos(ROLL_RPS * t), -PITCH_RPS * np.sin(ROLL_RPS * t)]
    )
    return q, gyro


def main() -> None:
    axis = np.array([1.0, 0.0, 0.0])
    print(f"{'rate':>6} {'method':>9} {'att err °':>10} {'tilt err °':>10} {'time ms':>9} {'× seed':>7}")
    for rate_hz in (100.0, 200.0, 400.0):
        t = np.arange(0.0, DURATION_S + 1e-9, 1.0 / rate_hz)
        q_true, gyro = spin(t)
        seed_time = None
        for method in METHODS:
            t0 = time.perf_counter()
            q = integrate_gyro(q_true[0], t, gyro, method)  # type: ignore[arg-type]
            elapsed = time.perf_counter() - t0
            seed_time = seed_time or elapsed
            att = float(np.degrees(quat.angle_between(q, q_true)).max())
            tilt = float(np.abs(tilt_deg(q, axis) - tilt_deg(q_true, axis)).max())
            print(
                f"{rate_hz:6.0f} {method:>9} {att:10.4f} {tilt:10.4f} {elapsed * 1e3:9.1f} "
                f"{elapsed / seed_time:7.1f}"
            )


if __name__ == "__main__":
    main()
