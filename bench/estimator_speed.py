"""Estimator speed: microseconds per IMU sample, and the ratio to ahrs.filters.EKF on the same data.

One simulated high-power flight at 400 Hz (+z mounting). Timed in the same process, best of
three after a warm-up run (numba compiled and cached):

- ``run()`` causal pass: the whole filter (the numba per-sample loop over IMU, GPS and baro,
  with static updates, phases and predictions) plus assembling the columns;
- ``run()`` headless with hindsight (two passes);
- the per-sample kernel loop alone;
- the live :class:`~estimator.filter.Estimator`, one ``step()`` per sample from Python;
- the peers on the same IMU samples: ahrs's EKF (a 4-state quaternion EKF: gyro + accelerometer
  only, far less than ours) and Madgwick.

Run: ``python -m bench estimator_speed``.
"""

from __future__ import annotations

import sys
import time
from dataclasses import replace

import estimator.run as run_module
from estimator.filter import Estimator
from estimator.run import run
from replay.estimate import estimator_config_from_rocket
from replay.sim.rocket_config import load_preset
from replay.sim.simulate import simulate

GOAL_US = 5.0
GOAL_RATIO = 50.0


def _best(fn, repeat: int = 3) -> float:
    best = float("inf")
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - t0)
    return best


def main(argv: list[str] | None = None) -> None:
    cfg = load_preset("high-power")
    cfg = replace(
        cfg, recovery=replace(cfg.recovery, drogue_cd_area_m2=0.02, main_cd_area_m2=0.0, landed_time_s=3.0)
    )
    sim = simulate(cfg, seed=7, imu_rate_hz=400.0, pad_time_s=2.0, axis="+z")
    log = sim.log
    n = len(log.imu_time_s)
    config = estimator_config_from_rocket(sim.config, axis="+z")
    run(log, config=config)  # warm-up: compile / load the numba cache
    t_causal = _best(lambda: run(log, config=config, hindsight=False))
    t_hind = _best(lambda: run(log, config=config, hindsight=True))

    kernel_time = []
    orig = run_module.run_kernel

    def timed_kernel(*args):
        t0 = time.perf_counter()
        out = orig(*args)
        kernel_time.append(time.perf_counter() - t0)
        return out

    run_module.run_kernel = timed_kernel
    try:
        best_kernel = float("inf")
        for _ in range(3):
            kernel_time.clear()
            run(log, config=config, hindsight=False)
            best_kernel = min(best_kernel, sum(kernel_time))
    finally:
        run_module.run_kernel = orig

    samples = log.samples()
    n_live = min(len(samples), 20_000)

    def live() -> None:
        est = Estimator(config)
        for s in samples[:n_live]:
            est.step(s)

    t_live = _best(live, repeat=1)
    n_live_imu = sum(1 for s in samples[:n_live] if hasattr(s, "gyro_rps"))

    import ahrs

    m = min(n, 4000)
    gyr = log.gyro_rps[:m]
    acc = -log.accel_mps2[:m]
    t_ekf = _best(lambda: ahrs.filters.EKF(gyr=gyr, acc=acc, frequency=400.0, frame="NED"), repeat=2)
    t_mad = _best(lambda: ahrs.filters.Madgwick(gyr=gyr, acc=acc, frequency=400.0), repeat=2)

    us = {
        "run(), causal pass (whole filter + columns)": t_causal / n * 1e6,
        "run(), headless with hindsight (2 passes)": t_hind / n * 1e6,
        "per-sample kernel loop only": best_kernel / n * 1e6,
        "live Estimator.step() from Python": t_live / n_live_imu * 1e6,
        "ahrs.filters.EKF (peer)": t_ekf / m * 1e6,
        "ahrs.filters.Madgwick (peer)": t_mad / m * 1e6,
    }
    ekf_us = us["ahrs.filters.EKF (peer)"]
    print(
        f"\nEstimator speed, {n} IMU samples at 400 Hz "
        f"(+ {len(log.gps_time_s)} GPS, {len(log.baro_time_s)} baro)"
    )
    print(f"{'what':48s} {'µs/IMU sample':>14s} {'× faster than ahrs EKF':>24s}")
    for name, value in us.items():
        print(f"{name:48s} {value:14.2f} {ekf_us / value:24.1f}")
    causal = us["run(), causal pass (whole filter + columns)"]
    print(
        f"\nGoal <= {GOAL_US} µs/sample: {'met' if causal <= GOAL_US else 'NOT met'} ({causal:.2f}); "
        f">= {GOAL_RATIO:.0f}× ahrs EKF: {'met' if ekf_us / causal >= GOAL_RATIO else 'NOT met'} "
        f"({ekf_us / causal:.0f}×)"
    )


if __name__ == "__main__":
    main(sys.argv[1:])
