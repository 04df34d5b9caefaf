"""estimator.eskf.gps_lag: the receiver's lag measured from fixes against the inertial track
(GIVEN / WHEN / THEN), on a track whose every point is known."""

from __future__ import annotations

import math

import numpy as np

from estimator.eskf.filter_state import filter_state_around
from estimator.eskf.gps_fix import GpsFix
from estimator.eskf.gps_lag import predict_receiver_lag, update_receiver_lag
from estimator.eskf.history import history_push
from estimator.eskf.memory import BOOST, COAST
from estimator.eskf.params import FilterParams
from estimator.eskf.state_layout import DP, DV, NE, NX, POS, Q, V
from estimator.math import quaternion as quat

ACCEL = 80.0
"""Along-track acceleration of the boost (m/s²), up a 30° slant."""
UP_SLANT = np.array([0.5, 0.0, -math.sqrt(3.0) / 2.0])


def track(t: float) -> tuple[np.ndarray, np.ndarray]:
    """(p, v) NED of a rocket accelerating from rest at t = 0 along ``UP_SLANT``."""
    return 0.5 * ACCEL * t * t * UP_SLANT, ACCEL * t * UP_SLANT


def fix(pos: np.ndarray, vel: np.ndarray) -> GpsFix:
    """A 3-D fix at ``pos``, ``vel`` (NaN: none), σ 1.5 m / 3 m / 0.3 m/s."""
    return GpsFix(pos, vel, 1.5, 3.0, 0.3, False, np.full(2, np.nan), np.nan, 0.0)


def boost_state(t_end: float, params: FilterParams, rate_hz: float = 400.0):
    """A filter state that flew ``track`` from liftoff at 0 to ``t_end`` (history every IMU step)."""
    x = np.zeros(NX)
    x[Q] = quat.IDENTITY
    P = np.diag(np.full(NE, 1e-4))
    P[DP, DP] = np.eye(3) * 1.0
    P[DV, DV] = np.eye(3) * 0.1
    state = filter_state_around(x, P, params)
    for t in np.arange(0.0, t_end + 1e-9, 1.0 / rate_hz):
        state.x[POS], state.x[V] = track(t)
        history_push(state.hist, state.mem, t, state.x)
    m = state.mem[0]
    m["liftoff_s"] = 0.0
    m["phase"] = BOOST
    m["gyro_moved"] = 1  # an attitude, and a heading: the track is a reference (gps_lag.lag_observable)
    m["yaw_aligned"] = 1
    return state


def test_a_lagging_fix_is_measured_at_its_lag_from_position_and_velocity() -> None:
    # GIVEN 3 s of boost, and a fix stamped now that shows the rocket 0.6 s ago
    params = FilterParams(gps_delay_s=0.1)
    state = boost_state(3.0, params)
    p_then, v_then = track(3.0 - 0.6)
    # WHEN the lag is measured from it
    tau, var = update_receiver_lag(state, 3.0, fix(p_then, v_then))
    # THEN the estimate is the fix's lag, far from the nominal 0.1 s, and confident
    assert abs(tau - 0.6) < 0.01, tau
    assert math.sqrt(var) < 0.01, var


def test_without_velocity_the_position_alone_measures_the_lag() -> None:
    # GIVEN the same boost and a receiver that sends no velocity (AltOS: positions only)
    params = FilterParams(gps_delay_s=0.1)
    state = boost_state(3.0, params)
    p_then, _ = track(3.0 - 0.6)
    # WHEN measured from its position only
    tau, var = update_receiver_lag(state, 3.0, fix(p_then, np.full(3, np.nan)))
    # THEN still the lag, to the fix's noise over the speed (1.5–3 m at 192 m/s)
    assert abs(tau - 0.6) < 0.05, tau
    assert math.sqrt(var) < 0.05, var


def test_a_receiver_that_keeps_up_stays_at_the_nominal_delay() -> None:
    # GIVEN a fix exactly gps_delay_s old in the boost
    params = FilterParams(gps_delay_s=0.15)
    state = boost_state(2.0, params)
    p_then, v_then = track(2.0 - 0.15)
    # WHEN measured
    tau, _ = update_receiver_lag(state, 2.0, fix(p_then, v_then))
    # THEN the lag is the nominal delay
    assert abs(tau - 0.15) < 0.005, tau


def test_against_a_track_that_is_no_reference_the_lag_is_the_nominal_delay() -> None:
    # GIVEN the lagging fix of the first test, but an accelerometer that clipped in the boost
    params = FilterParams(gps_delay_s=0.1)
    state = boost_state(3.0, params)
    state.mem[0]["n_accel_clipped"] = 12
    p_then, v_then = track(3.0 - 0.6)
    # WHEN measured
    tau, var = update_receiver_lag(state, 3.0, fix(p_then, v_then))
    # THEN not at all: the inertial track's own error would be read as a lag
    assert tau == 0.1 and var == 0.0


def test_on_the_pad_the_lag_is_the_nominal_delay_without_uncertainty() -> None:
    # GIVEN no liftoff yet
    params = FilterParams(gps_delay_s=0.1)
    state = boost_state(1.0, params)
    state.mem[0]["liftoff_s"] = math.nan
    state.mem[0]["phase"] = 0
    # WHEN predicted
    tau, var = predict_receiver_lag(state, 1.0)
    # THEN τ₀, known exactly: fixes on the pad are fused as before
    assert tau == 0.1 and var == 0.0


def test_after_burnout_the_lag_returns_to_the_nominal_delay_with_its_time_constant() -> None:
    # GIVEN a lag measured at 0.6 s in the boost, then the motor out (coast)
    params = FilterParams(gps_delay_s=0.1, gps_lag_time_s=3.0)
    state = boost_state(3.0, params)
    p_then, v_then = track(3.0 - 0.6)
    tau, var = update_receiver_lag(state, 3.0, fix(p_then, v_then))
    m = state.mem[0]
    m["phase"] = COAST
    m["n_burnout"] = 1
    m["burnout_s"][0] = 2.9
    # WHEN predicted one time constant later
    tau_later, var_later = predict_receiver_lag(state, 6.0)
    # THEN (τ − τ₀) has fallen by 1/e, and no uncertainty was added in coast
    assert abs((tau_later - 0.1) - (tau - 0.1) / math.e) < 1e-9
    assert var_later <= var
