"""estimator.phases: apogee prediction vs an integrated trajectory; the detector on a synthetic profile."""

from __future__ import annotations

import math

import numpy as np
import pytest

from estimator.filter_memory import APOGEE, BOOST, COAST, PAD, new_memory
from estimator.params import FilterParams
from estimator.phases import predict_apogee, predict_landing, update_phase
from estimator.state_layout import NX, P_I, Q_I, V_I

G = 9.80665


@pytest.mark.parametrize("k_per_m", [0.0, 2e-4, 1e-3])
def test_predicted_apogee_matches_a_numerical_integration(k_per_m: float) -> None:
    # GIVEN a vertical coast at 250 m/s with quadratic drag k v²
    v, h, t, dt = 250.0, 0.0, 0.0, 1e-4
    # WHEN integrating dv/dt = −g − k v² to the top (independent of the closed form)
    while v > 0:
        v -= (G + k_per_m * v * v) * dt
        h += v * dt
        t += dt
    gain, dt_apo = predict_apogee(0.0, 250.0, 250.0, k_per_m, G)
    # THEN the closed form agrees
    assert gain == pytest.approx(h, rel=1e-3)
    assert dt_apo == pytest.approx(t, abs=2e-3)


def test_predicted_landing_carries_the_drift_down() -> None:
    n, e = predict_landing(10.0, -5.0, 200.0, 2.0, 1.0, 20.0)
    assert (n, e) == pytest.approx((30.0, 5.0))
    assert math.isnan(predict_landing(0.0, 0.0, 200.0, 0.0, 0.0, -5.0)[0])


def test_detector_walks_pad_boost_coast_apogee() -> None:
    # GIVEN a synthetic axial profile: pad 1 g, thrust 8 g from t = 1 s to 3 s, then drag −1 m/s²
    mem = new_memory()
    prm = FilterParams().to_record()
    x = np.zeros(NX)
    x[Q_I] = 1.0
    vd, alt = 0.0, 0.0
    dt = 0.01
    seen = {}
    for i in range(int(40 / dt)):
        t = i * dt
        if t < 1.0:
            axial = G
        elif t < 3.0:
            axial = 8 * G
        else:
            axial = -1.0
        if t >= 1.0:
            vd += (-(axial) + G) * dt if t < 3.0 else (G + 1.0) * dt
            alt -= vd * dt
        x[V_I + 2] = vd
        x[P_I + 2] = -alt
        update_phase(mem, prm, t, x, axial, abs(axial), 0.0, G)
        seen.setdefault(int(mem[0]["phase"]), t)
    m = mem[0]
    # THEN liftoff is dated to the rise, burnout to the drop, apogee where v_d crosses zero
    assert seen[PAD] == 0.0 and BOOST in seen and COAST in seen and APOGEE in seen
    assert m["liftoff_s"] == pytest.approx(1.0, abs=0.011)
    assert m["burnout_s"][0] == pytest.approx(3.0, abs=0.011)
    v_burnout = (8 * G - G) * 2.0
    t_apogee = 3.0 + v_burnout / (G + 1.0)
    assert m["apogee_s"] == pytest.approx(t_apogee, abs=0.02)
