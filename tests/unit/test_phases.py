"""estimator.eskf.phases: apogee prediction vs an integrated trajectory; the detector on a profile."""

from __future__ import annotations

import math

import numpy as np
import pytest

from estimator.eskf.memory import APOGEE, BOOST, COAST, DROGUE, MAIN, PAD, new_memory
from estimator.eskf.params import FilterParams
from estimator.eskf.phases import predict_apogee, predict_landing, update_phase
from estimator.eskf.state_layout import NX, P_I, Q_I, V_I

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


def _descent(profile, params: FilterParams | None = None) -> np.ndarray:
    """Run the detector from DROGUE over ``profile(t) -> (v_d, |f|)``, 100 Hz from t = 0 (the drogue)."""
    mem = new_memory()
    mem[0]["phase"] = DROGUE
    mem[0]["drogue_s"] = 0.0
    prm = (params or FilterParams()).to_record()
    x = np.zeros(NX)
    x[Q_I] = 1.0
    x[P_I + 2] = -2000.0
    for i in range(int(20.0 / 0.01)):
        t = i * 0.01
        vd, f = profile(t)
        x[V_I + 2] = vd
        update_phase(mem, prm, t, x, f, f, 1.0, G)
    return mem


def test_a_shock_and_a_velocity_glitch_under_the_drogue_is_not_a_main() -> None:
    # GIVEN a drogue descent at 30 m/s, a 5 g shock at t = 2.4 s (a snatch, a late ejection) and the
    # velocity estimate glitching to 20 m/s upwards for 0.4 s after it (a height reset's kick)
    def profile(t: float) -> tuple[float, float]:
        f = 5 * G if 2.4 <= t < 2.9 else G
        return (-20.0 if 3.0 <= t < 3.4 else 30.0), f

    # THEN no main: the smoothed rate dips below the slowdown for ~0.5 s, shorter than the hold;
    # without the hold the glitch confirms one, dated to the shock
    assert math.isnan(_descent(profile)[0]["main_s"])
    glitched = _descent(profile, FilterParams(main_confirm_hold_s=0.0))[0]
    assert glitched["main_s"] == pytest.approx(2.4, abs=0.02)


def test_a_main_slows_the_descent_for_good() -> None:
    # GIVEN the drogue's 25 m/s, a main opening at t = 6 s (a 4 g spike), then 6 m/s to the ground
    def profile(t: float) -> tuple[float, float]:
        f = 4 * G if 6.0 <= t < 6.5 else G
        return (25.0 if t < 6.0 else max(6.0, 25.0 - 30.0 * (t - 6.0))), f

    mem = _descent(profile)
    # THEN the main is dated to the spike and the phase is MAIN
    assert mem[0]["main_s"] == pytest.approx(6.0, abs=0.02)
    assert mem[0]["phase"] == MAIN


def test_a_shock_just_past_apogee_is_not_a_main() -> None:
    # GIVEN a drogue that has not yet slowed anything: 3 m/s down, a 3 g snatch 2.5 s after the
    # drogue (the Kairos booster's: onboard main at 250 s), then the drogue descent building to 25 m/s
    def profile(t: float) -> tuple[float, float]:
        f = 3 * G if 2.5 <= t < 2.8 else G
        return min(25.0, 3.0 + 4.0 * max(t - 3.0, 0.0)), f

    mem = _descent(profile)
    # THEN no main: there was no descent for a canopy to slow
    assert math.isnan(mem[0]["main_s"]) and mem[0]["phase"] == DROGUE
