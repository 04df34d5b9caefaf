"""web.geometry: the rocket mesh, its turn onto the rocket axis, and the NED scene edge."""

from __future__ import annotations

import numpy as np
import pytest

from estimator.math import quaternion as quat
from web.geometry import (
    cone_mesh,
    cone_scale,
    lathe,
    rocket_mesh,
    rotation_between,
    signed_volume_m3,
    world_from_ned,
)

AXES = [(1, 0, 0), (-1, 0, 0), (0, 1, 0), (0, -1, 0), (0, 0, 1), (0, 0, -1), (0.3, -0.5, 0.81)]


@pytest.mark.parametrize("axis", AXES)
def test_rotation_between_takes_mesh_x_onto_the_rocket_axis(axis):
    q = rotation_between((1.0, 0.0, 0.0), axis)
    expected = np.asarray(axis, float) / np.linalg.norm(axis)
    got = quat.rotate(q, np.array([1.0, 0.0, 0.0]))
    assert np.allclose(got, expected, atol=1e-12), f"expected {expected}, got {got}"
    assert abs(np.linalg.norm(q) - 1.0) < 1e-12


def test_rotation_between_rejects_zero_vector():
    with pytest.raises(ValueError, match="non-zero"):
        rotation_between((1, 0, 0), (0, 0, 0))


def test_lathe_of_a_cylinder_is_closed_and_wound_outwards():
    radius, length, segments = 0.05, 1.6, 32
    v, f = lathe([(0, 0), (0, radius), (length, radius), (length, 0)], segments=segments)
    polygon_area = 0.5 * segments * radius**2 * np.sin(2 * np.pi / segments)
    expected = polygon_area * length
    got = signed_volume_m3(v, f)
    assert got == pytest.approx(expected, rel=1e-9), f"volume expected {expected}, got {got}"


def test_rocket_mesh_parts_have_the_right_size_and_nose_forward():
    m = rocket_mesh(length_m=2.0, diameter_m=0.1, nose_length_m=0.4)
    body_v, nose_v = m.body[0], m.nose[0]
    assert body_v[:, 0].min() == pytest.approx(0.0) and body_v[:, 0].max() == pytest.approx(1.6)
    assert nose_v[:, 0].max() == pytest.approx(2.0), "tail at 0, nose tip at +x = L"
    tip = nose_v[np.argmax(nose_v[:, 0])]
    assert np.hypot(tip[1], tip[2]) < 1e-12, f"nose tip on the axis, got {tip}"
    # An ogive holds more than a cone of the same length and less than a cylinder.
    vol_nose = signed_volume_m3(*m.nose)
    cone, cyl = np.pi * 0.05**2 * 0.4 / 3, np.pi * 0.05**2 * 0.4
    assert cone < vol_nose < cyl, f"nose volume {vol_nose} not between cone {cone} and cylinder {cyl}"
    assert signed_volume_m3(*m.body) > 0
    fin_v = m.fins[0]
    assert len(fin_v) == 16 and np.hypot(fin_v[:, 1], fin_v[:, 2]).max() == pytest.approx(0.05 + 0.12)
    v, f = m.merged()
    assert f.max() == len(v) - 1 and f.dtype == np.uint32


def test_rocket_mesh_rejects_nose_longer_than_rocket():
    with pytest.raises(ValueError, match="nose_length_m"):
        rocket_mesh(length_m=1.0, nose_length_m=1.5)


def test_cone_scale_gives_the_half_angle():
    v, _ = cone_mesh(length_m=1.0)
    sx, sy, sz = cone_scale(10.0)
    rim = v[np.argmax(v[:, 0])] * (sx, sy, sz)
    half_angle = np.degrees(np.arctan2(np.hypot(rim[1], rim[2]), rim[0]))
    assert half_angle == pytest.approx(10.0, abs=1e-9)


def test_world_from_ned_is_ned_and_checks_shape():
    p = world_from_ned([[1.0, 2.0, -3.0]])
    assert p.dtype == np.float32 and np.array_equal(p, [[1.0, 2.0, -3.0]])
    with pytest.raises(ValueError, match="shape"):
        world_from_ned([1.0, 2.0])
