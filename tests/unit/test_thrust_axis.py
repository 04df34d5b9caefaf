"""estimator.eskf.thrust_axis: the rocket axis refined from the boost's specific force (GIVEN / WHEN /
THEN), on boosts whose thrust line is known."""

from __future__ import annotations

import math

import numpy as np

from estimator.eskf.filter_state import filter_state_around
from estimator.eskf.params import FilterParams
from estimator.eskf.state_layout import NE, NX, Q
from estimator.eskf.thrust_axis import settle_rocket_axis, sum_thrust_direction
from estimator.math import quaternion as quat

G = 9.80665


def state_with_axis_x():
    x = np.zeros(NX)
    x[Q] = quat.IDENTITY
    state = filter_state_around(x, np.eye(NE) * 1e-4, FilterParams())  # named axis +x
    state.mem[0]["g0"] = G
    return state


def boost(state, thrust_axis_b: np.ndarray, n: int = 200, accel_g: float = 10.0, across=None) -> None:
    """``n`` boost samples along ``thrust_axis_b`` (+ a fixed ``across`` specific force, body)."""
    rng = np.random.default_rng(3)
    for _ in range(n):
        f = accel_g * G * thrust_axis_b + rng.normal(0.0, 0.5, 3)
        if across is not None:
            f = f + across
        sum_thrust_direction(state.mem, f, False)


def turned(deg: float) -> np.ndarray:
    """+x turned by ``deg`` about body z."""
    a = math.radians(deg)
    return np.array([math.cos(a), math.sin(a), 0.0])


def test_a_board_turned_by_a_degree_and_a_half_gets_the_thrust_axis() -> None:
    # GIVEN the named axis +x and a thrust line 1.5° from it (the board mounted off the airframe's axis)
    state = state_with_axis_x()
    boost(state, turned(1.5))
    # WHEN the motor burns out
    taken = settle_rocket_axis(state)
    # THEN the axis in use is the thrust's, to a small fraction of the mounting
    assert taken
    err = math.degrees(math.acos(min(1.0, float(state.axis_b @ turned(1.5)))))
    assert err < 0.05, err


def test_an_axis_within_its_own_error_is_left_as_named() -> None:
    # GIVEN a thrust line 0.2° from +x: within what the boost's aerodynamic force makes of â
    state = state_with_axis_x()
    boost(state, turned(0.2))
    # WHEN settled, THEN the named axis stays
    assert not settle_rocket_axis(state)
    assert np.array_equal(state.axis_b, [1.0, 0.0, 0.0])


def test_a_centripetal_reading_across_the_axis_is_no_mounting() -> None:
    # GIVEN an IMU off the roll axis of a spinning rocket: 25 m/s² across beside 95 m/s² along (Kairos)
    state = state_with_axis_x()
    boost(state, np.array([1.0, 0.0, 0.0]), accel_g=95.0 / G, across=np.array([0.0, -12.0, 22.0]))
    # WHEN settled, THEN the 15° "axis" is refused: the named axis stays
    assert not settle_rocket_axis(state)
    assert np.array_equal(state.axis_b, [1.0, 0.0, 0.0])


def test_a_coast_or_a_clipped_sample_is_not_summed() -> None:
    # GIVEN samples below 3 g (coast) and clipped ones
    state = state_with_axis_x()
    for _ in range(100):
        sum_thrust_direction(state.mem, turned(2.0) * 2.0 * G, False)
        sum_thrust_direction(state.mem, turned(2.0) * 12.0 * G, True)
    # THEN nothing was summed and nothing is settled
    assert state.mem[0]["thrust_f_n"] == 0
    assert not settle_rocket_axis(state)
