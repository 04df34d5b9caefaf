"""estimator.eskf.alignment: axis detection, initial attitude from gravity and azimuth, still detection."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from estimator.eskf.alignment import detect_axis, initial_attitude, pad_window
from estimator.math import quaternion as quat
from estimator.rocket_axis import axis_name, parse_axis

G = 9.80665


def pad_specific_force(q_nb: np.ndarray) -> np.ndarray:
    """What a still accelerometer reads: Rᵀ (0, 0, −g)."""
    return quat.rotate(quat.conjugate(q_nb), np.array([0.0, 0.0, -G]))


@pytest.mark.parametrize("name", ["+x", "-x", "+y", "-y", "+z", "-z"])
def test_axis_is_detected_through_a_leaning_rail(name: str) -> None:
    # GIVEN the rocket axis `name` on a rail leaning 12° (so the raw up vector is not the axis)
    axis = parse_axis(name)
    lean = quat.exp(np.cross(axis, [0.3, 0.5, 0.7]) / np.linalg.norm(np.cross(axis, [0.3, 0.5, 0.7])) * 0.21)
    up_b = quat.rotate(lean, axis)
    # WHEN detecting from the pad specific force (which points "up")
    got = detect_axis(up_b * G)
    # THEN the nearest body axis is found
    assert axis_name(got) == name


@settings(max_examples=40, deadline=None)
@given(
    tilt_deg=st.floats(2.0, 20.0),
    azimuth_deg=st.floats(0.0, 359.0),
    roll_deg=st.floats(-180.0, 180.0),
)
def test_initial_attitude_recovers_tilt_and_heading(
    tilt_deg: float, azimuth_deg: float, roll_deg: float
) -> None:
    # GIVEN a rocket (axis +x) on a rail tilted toward an azimuth, rolled arbitrarily about its axis
    az, tilt, roll = map(math.radians, (azimuth_deg, tilt_deg, roll_deg))
    nose = np.array([math.sin(tilt) * math.cos(az), math.sin(tilt) * math.sin(az), -math.cos(tilt)])
    # q_nb maps +x to the nose: pitch the x axis up, then roll about it
    q_up = quat.from_matrix(_frame_with_x(nose))
    q_nb = quat.multiply(q_up, quat.exp([roll, 0.0, 0.0]))
    f = pad_specific_force(q_nb)
    # WHEN aligning with the azimuth known
    q, known = initial_attitude(f, np.array([1.0, 0.0, 0.0]), launch_azimuth_deg=azimuth_deg)
    # THEN the full attitude is recovered
    assert known
    assert math.degrees(quat.angle_between(q, q_nb)) < 1e-6


def _frame_with_x(nose: np.ndarray) -> np.ndarray:
    x = nose / np.linalg.norm(nose)
    helper = np.array([0.0, 0.0, 1.0]) if abs(x[2]) < 0.9 else np.array([1.0, 0.0, 0.0])
    y = np.cross(helper, x)
    y /= np.linalg.norm(y)
    z = np.cross(x, y)
    return np.column_stack([x, y, z])


def test_without_azimuth_the_tilt_is_right_and_the_heading_unknown() -> None:
    q_nb = quat.from_matrix(_frame_with_x(np.array([0.1, 0.05, -1.0])))
    q, known = initial_attitude(pad_specific_force(q_nb), np.array([1.0, 0.0, 0.0]))
    assert not known
    up_true = quat.rotate(q_nb, [1.0, 0, 0])
    up_est = quat.rotate(q, [1.0, 0, 0])
    assert math.degrees(math.acos(-up_true[2])) == pytest.approx(
        math.degrees(math.acos(-up_est[2])), abs=1e-6
    )


def test_pad_window_finds_the_still_stretch() -> None:
    # GIVEN 2 s handling, 3 s still, then motion
    t = np.arange(0, 8, 0.01)
    f = np.tile([0.0, 0.0, -G], (len(t), 1))
    w = np.zeros((len(t), 3))
    w[t < 2.0] = [0.5, 0.0, 0.0]
    f[t > 5.0] = [0.0, 0.0, -3 * G]
    window = pad_window(t, f, w, min_duration_s=1.0)
    assert window is not None
    assert t[window[0]] == pytest.approx(2.0, abs=0.011) and t[window[1] - 1] == pytest.approx(5.0, abs=0.011)


def test_bad_axis_names_are_refused_with_the_allowed_ones() -> None:
    with pytest.raises(ValueError, match=r"\+x -x \+y -y \+z -z"):
        parse_axis("+w")
    with pytest.raises(ValueError, match="3 finite"):
        parse_axis([0.0, 0.0, 0.0])
