"""estimator.warmup: its synthetic flight is a real flight to the estimator, every phase reached."""

from __future__ import annotations

import pytest

from estimator.config import EstimatorConfig
from estimator.math.constants import STANDARD_GRAVITY_MPS2
from estimator.run import run
from estimator.warmup import synthetic_flight


def test_the_warm_up_flight_reaches_every_phase_at_its_analytic_times() -> None:
    pad_s, burn_s, a = 3.0, 2.0, 30.0
    est = run(
        synthetic_flight(pad_s=pad_s, burn_s=burn_s, thrust_accel_mps2=a), config=EstimatorConfig(axis="+x")
    )
    v_burnout = a * burn_s
    apogee_s = pad_s + burn_s + v_burnout / STANDARD_GRAVITY_MPS2
    apogee_m = 0.5 * a * burn_s**2 + v_burnout**2 / (2 * STANDARD_GRAVITY_MPS2)
    ev = est.events
    assert ev.liftoff_s == pytest.approx(pad_s, abs=0.05)
    assert ev.burnout_s == [pytest.approx(pad_s + burn_s, abs=0.1)]
    assert ev.apogee_s == pytest.approx(apogee_s, abs=0.1)
    assert ev.apogee_m == pytest.approx(apogee_m, rel=0.01)
    assert ev.drogue_s is not None and apogee_s < ev.drogue_s < apogee_s + 1.0, "the drogue opens 0.5 s after"
    assert ev.main_s is None
