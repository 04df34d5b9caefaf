"""The accelerometer "flat top" (saturation without a configured range) against a quantised sensor.

A quantised accelerometer repeats values (AltOS: 0.49 m/s² steps; a TeleMetrum repeats hundreds of
times in boost); a saturated one sits at its extreme for many samples. Only the second is a clip.
"""

from __future__ import annotations

import numpy as np

from estimator.filter import Estimator
from estimator.samples import ImuSample

RATE_HZ = 100.0
G = 9.80665


def feed(axial_mps2: list[float]) -> Estimator:
    """0.5 s of still pad, then the given axial readings (x = up), no rotation."""
    est = Estimator()
    readings = [G] * 50 + list(axial_mps2)
    for i, a in enumerate(readings):
        est.step(ImuSample(time_s=i / RATE_HZ, accel_mps2=np.array([a, 0.0, 0.0]), gyro_rps=np.zeros(3)))
    return est


def test_a_quantised_boost_repeating_values_is_not_clipped() -> None:
    rng = np.random.default_rng(0)
    boost = np.round((80.0 + 1.5 * rng.standard_normal(300)) / 0.49) * 0.49
    repeats = int(np.sum(np.diff(boost) == 0))
    assert repeats > 10, f"the case needs repeated readings, got {repeats}"
    est = feed(boost.tolist())
    assert est.counters["n_accel_clipped"] == 0, est.counters


def test_a_reading_stuck_at_its_extreme_is_clipped() -> None:
    ramp = np.linspace(20.0, 150.0, 40).tolist()
    stuck = [156.9] * 30  # a ±16 g part at full scale
    est = feed(ramp + stuck + [120.0] * 10)
    # the first clipped reading is the 4th equal one: 27 of the 30
    assert est.counters["n_accel_clipped"] == 27, est.counters


def test_a_short_repeat_at_the_maximum_is_not_clipped() -> None:
    est = feed(np.linspace(20.0, 150.0, 40).tolist() + [150.0, 150.0, 140.0, 130.0])
    assert est.counters["n_accel_clipped"] == 0, est.counters
