"""RocketScene.set_rocket_axis on a real viser server: the mesh, cone and ghost turn onto the new axis."""

from __future__ import annotations

import numpy as np
import pytest
import viser

from estimator.math import quaternion as quat
from estimator.state import FlightState, Phase
from web.scene import RocketScene


@pytest.fixture
def server():
    s = viser.ViserServer(host="127.0.0.1", port=0, verbose=False)
    yield s
    s.stop()


def _mesh_axis_b(handle) -> np.ndarray:
    return quat.rotate(np.asarray(handle.wxyz, float), np.array([1.0, 0.0, 0.0]))


def test_set_rocket_axis_turns_every_part_and_moves_the_cone_to_the_nose(server):
    scene = RocketScene(server)  # created before the axis is known: +x
    try:
        assert scene.set_rocket_axis((0.0, -1.0, 0.0)) is True
        assert np.allclose(scene.rocket_axis_b, (0.0, -1.0, 0.0), atol=1e-12), scene.rocket_axis_b
        for handle in (*scene._rocket_parts, scene._tilt_cone, scene._ghost):
            got = _mesh_axis_b(handle)
            assert np.allclose(got, (0.0, -1.0, 0.0), atol=1e-9), f"{handle.name}: mesh +x at {got}"
        tip = np.asarray(scene._tilt_cone.position)
        assert tip[1] < 0 and abs(tip[0]) < 1e-9 and abs(tip[2]) < 1e-9, f"cone apex {tip} not at the -y nose"
        assert scene.set_rocket_axis((0.0, -2.0, 0.0)) is False, "same direction: no change"
        # the drawn nose follows the state's attitude along the new axis
        q = quat.exp(np.array([0.3, 0.1, -0.2]))
        scene.update(
            FlightState(
                time_s=1.0,
                q_nb=q,
                pos_ned_m=np.zeros(3),
                vel_ned_mps=np.zeros(3),
                phase=Phase.PAD,
                tilt_deg=0,
            )
        )
        scene.flush()
        nose_ned = quat.rotate(np.asarray(scene._rocket.wxyz), _mesh_axis_b(scene._rocket_parts[0]))
        assert np.allclose(nose_ned, quat.rotate(q, np.array([0.0, -1.0, 0.0])), atol=1e-9)
    finally:
        scene.close()


@pytest.mark.parametrize("bad", [(0.0, 0.0, 0.0), (np.nan, 1.0, 0.0), (1.0, 0.0)])
def test_set_rocket_axis_refuses_what_is_not_a_direction(server, bad):
    scene = RocketScene(server)
    try:
        with pytest.raises(ValueError, match="set_rocket_axis"):
            scene.set_rocket_axis(bad)
        assert np.allclose(scene.rocket_axis_b, (1.0, 0.0, 0.0))
    finally:
        scene.close()
