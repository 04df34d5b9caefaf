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


def _descent(profile, params: FilterParams | None = None, height_m: float = 2000.0) -> np.ndarray:
    """Run the detector from DROGUE over ``profile(t) -> (v_d, |f|)``, 100 Hz from t = 0 (the drogue),
    ``height_m`` up at its start (the height follows v_d)."""
    mem = new_memory()
    mem[0]["phase"] = DROGUE
    mem[0]["drogue_s"] = 0.0
    prm = (params or FilterParams()).to_record()
    x = np.zeros(NX)
    x[Q_I] = 1.0
    x[P_I + 2] = -height_m
    for i in range(int(20.0 / 0.01)):
        t = i * 0.01
        vd, f = profile(t)
        x[V_I + 2] = vd
        x[P_I + 2] += vd * 0.01
        update_phase(mem, prm, t, x, f, f, 1.0, G)
    return mem


def test_a_shock_and_a_velocity_glitch_under_the_drogue_is_not_a_main() -> None:
    # GIVEN a drogue descent at 30 m/s, a 5 g shock at t = 2.4 s (a snatch, a late ejection) and the
    # velocity estimate glitching to 20 m/s upwards for 0.4 s after it, pulled there and back over
    # 0.2 s each way (fusion kicking v_d by 2.5 m/s a sample: within what the step takes for motion)
    def profile(t: float) -> tuple[float, float]:
        f = 5 * G if 2.4 <= t < 2.9 else G
        glitch = min(1.0, max(0.0, (t - 3.0) / 0.2)) - min(1.0, max(0.0, (t - 3.6) / 0.2))
        return 30.0 - 50.0 * glitch, f

    # THEN no main: the smoothed rate dips below the slowdown for ~0.5 s, shorter than the hold;
    # without the hold the glitch confirms one, dated to the shock
    assert math.isnan(_descent(profile)[0]["main_s"])
    glitched = _descent(profile, FilterParams(main_confirm_hold_s=0.0))[0]
    assert glitched["main_s"] == pytest.approx(2.4, abs=0.02)
    # and the same glitch as a step (a height reset's kick) is a correction, not a slowdown, even
    # without the hold
    stepped = lambda t: ((-20.0 if 3.0 <= t < 3.6 else 30.0), profile(t)[1])  # noqa: E731
    assert math.isnan(_descent(stepped, FilterParams(main_confirm_hold_s=0.0))[0]["main_s"])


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


def _coast(vd_of_t, duration_s: float) -> tuple[np.ndarray, dict[int, float]]:
    """Run the detector from COAST at 100 Hz over ``v_d(t)``, 2900 m up, with a drag of 1 m/s², a 24 g
    charge at 0.9 s for 20 ms and 8 m/s² after it (a tumbling body, a canopy); returns the memory and
    when each phase was first seen."""
    mem = new_memory()
    mem[0]["phase"] = COAST
    prm = FilterParams().to_record()
    x = np.zeros(NX)
    x[Q_I] = 1.0
    alt, dt, seen = 2900.0, 0.01, {}
    for i in range(int(duration_s / dt)):
        t = i * dt
        vd = vd_of_t(t)
        f = 1.0 if t < 0.9 else (24 * G if t < 0.92 else 8.0)
        alt -= vd * dt
        x[V_I + 2], x[P_I + 2] = vd, -alt
        update_phase(mem, prm, t, x, -f, f, 1.0, G)
        seen.setdefault(int(mem[0]["phase"]), t)
    return mem, seen


def test_a_drogue_fired_just_before_our_apogee_dates_the_drogue() -> None:
    # GIVEN a coast 1.5 s from apogee (v_d = −15 m/s, drag 1 m/s²) and a flight computer firing its
    # drogue on its own apogee 0.6 s before ours: a 24 g charge for 20 ms, then a tumbling body
    # and a canopy's drag of 8 m/s² (the Kairos booster: the charge at 23.19 s, v_d = 0 at 23.84 s)
    mem, seen = _coast(lambda t: -15.0 + G * t, 6.0)
    m = mem[0]
    # THEN the drogue is dated to the charge, the apogee still to v_d's zero, and the phase is drogue
    assert m["drogue_s"] == pytest.approx(0.9, abs=0.011)
    assert m["apogee_s"] == pytest.approx(15.0 / G, abs=0.02)
    assert seen[DROGUE] == pytest.approx(seen[APOGEE] + 0.01, abs=1e-9)  # the next sample
    assert m["phase"] == DROGUE


def test_a_deploy_shock_far_from_apogee_is_not_a_drogue() -> None:
    # GIVEN a coast at 100 m/s up with a 24 g jolt for 20 ms and 8 m/s² after it (not near apogee)
    mem, _ = _coast(lambda t: -100.0, 2.0)
    # THEN no drogue: the watch starts within DEPLOY_EARLY_S of apogee
    assert math.isnan(mem[0]["drogue_s"]) and mem[0]["phase"] == COAST


def test_a_corrected_velocity_drift_under_the_drogue_is_not_a_main() -> None:
    # GIVEN a drogue descent the estimate lets drift from 12 to 45 m/s over 10 s (inertial drift,
    # the truth stays at 11 m/s), a 2.2 g jolt at 8 s, and at 10 s the filter's reset to the
    # barometer putting v_d back at 11 m/s (the Kairos booster: 45 → 11 m/s at 34.84 s, its jolt
    # at 32.74 s; onboard main at 250 s)
    def profile(t: float) -> tuple[float, float]:
        f = 2.2 * G if 8.0 <= t < 8.2 else G
        return (12.0 + 3.3 * t if t < 10.0 else 11.0), f

    mem = _descent(profile)
    # THEN no main: the step to 11 m/s is a correction of the estimate, not a canopy slowing it
    assert math.isnan(mem[0]["main_s"]) and mem[0]["phase"] == DROGUE


def test_the_ground_stopping_a_drogue_descent_is_not_a_main() -> None:
    # GIVEN a booster on its drogue alone, 11 m/s down, hitting the ground at t = 5 s (55 m below
    # the start): a 4.8 g jolt stopping it within 0.3 s, then no descent at all (the Kairos
    # booster: taken for a main at 307.5 s, 4 s before its landing; onboard main at 250 s, where
    # its descent shows no canopy's slowdown)
    def profile(t: float) -> tuple[float, float]:
        f = 4.8 * G if 5.0 <= t < 5.3 else G
        return (11.0 if t < 5.0 else max(0.0, 11.0 - 3.8 * G * (t - 5.0))), f

    # THEN no main at the ground; the same jolt and stop 300 m up would be one
    assert math.isnan(_descent(profile, height_m=55.0)[0]["main_s"])
    assert _descent(profile, height_m=355.0)[0]["main_s"] == pytest.approx(5.0, abs=0.02)
