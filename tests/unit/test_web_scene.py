"""web.scene.RocketScene on a real viser server (loopback, no browser)."""

from __future__ import annotations

import math
import time

import numpy as np
import pytest
import viser
from viser import _messages as viser_messages

from estimator.math import quaternion as quat
from estimator.state import FlightState, Phase
from web.scene import PHASE_COLORS, TRAIL_CHUNK, RocketScene


@pytest.fixture
def server():
    s = viser.ViserServer(host="127.0.0.1", port=0, verbose=False)
    yield s
    s.stop()


def _state(t_s, pos, *, q=(1.0, 0.0, 0.0, 0.0), phase=Phase.BOOST, sigma=2.0, apogee=math.nan, landing=None):
    return FlightState(
        time_s=t_s,
        q_nb=np.asarray(q, float),
        pos_ned_m=np.asarray(pos, float),
        vel_ned_mps=np.zeros(3),
        phase=phase,
        tilt_deg=0.0,
        tilt_sigma_deg=sigma,
        predicted_apogee_m=apogee,
        predicted_landing_ne_m=landing,
    )


def test_rocket_follows_state_and_mesh_points_along_rocket_axis(server):
    scene = RocketScene(server, rocket_axis_b=(0.0, 0.0, -1.0))
    q = quat.exp(np.array([0.2, -0.4, 1.0]))
    scene.update(_state(1.0, (10.0, -5.0, -300.0), q=q))
    scene.flush()
    assert np.allclose(scene._rocket.position, (10.0, -5.0, -300.0)), scene._rocket.position
    assert np.allclose(scene._rocket.wxyz, q) or np.allclose(scene._rocket.wxyz, -q)
    body = scene._rocket_parts[0]
    nose_b = quat.rotate(body.wxyz, np.array([1.0, 0.0, 0.0]))
    assert np.allclose(nose_b, (0.0, 0.0, -1.0), atol=1e-9), f"mesh +x in body frame: {nose_b}"
    nose_ned = quat.rotate(q, nose_b)
    expected = quat.rotate(q, np.array([0.0, 0.0, -1.0]))
    assert np.allclose(nose_ned, expected), f"nose in NED expected {expected}, got {nose_ned}"
    scene.close()


def test_share_tunnel_handler_is_removed(server):
    RocketScene(server).close()
    assert viser_messages.ShareUrlRequest not in server._websock_server._incoming_handlers


def test_trail_is_chunked_coloured_by_phase_and_capped(server):
    scene = RocketScene(server, trail_spacing_m=2.0, max_trail_chunks=3, max_draw_hz=1e9)
    n = 1000
    for i in range(n):
        phase = Phase.BOOST if i < 500 else Phase.COAST
        scene.update(_state(i * 0.01, (0.0, 0.0, -1.0 * i), phase=phase))
        scene.flush()
    trail = scene._trail
    assert scene.updates == n, f"every state flushed is drawn: {scene.updates}/{n}"
    assert trail.points_total == pytest.approx(n / 2, abs=2), trail.points_total
    assert len(trail.chunks) == 3, f"cap of 3 closed chunks, got {len(trail.chunks)}"
    assert all(c.points.shape == (TRAIL_CHUNK, 2, 3) for c in trail.chunks)
    assert scene.trail_points <= 4 * TRAIL_CHUNK
    newest = trail.open_handle if trail.open_handle is not None else trail.chunks[-1]
    assert tuple(newest.colors[-1, 0]) == PHASE_COLORS[Phase.COAST]
    scene.reset()
    assert scene.trail_points == 0 and not server.scene.get_handle_by_name(trail.chunks[0].name)
    scene.close()


def test_predictions_and_tilt_cone_show_and_hide(server):
    scene = RocketScene(server, max_draw_hz=1e9)
    scene.update(_state(0.0, (0, 0, -100), apogee=2500.0, landing=(120.0, -40.0), sigma=3.0))
    scene.flush()
    assert scene._apogee_marker.visible and np.allclose(scene._apogee_marker.position, (0, 0, -2500))
    assert scene._landing_marker.visible and np.allclose(scene._landing_marker.position[:2], (120, -40))
    assert scene._tilt_cone.visible
    sy = scene._tilt_cone.scale[1] / scene._tilt_cone.scale[0]
    assert sy == pytest.approx(math.tan(math.radians(6.0)), rel=1e-6), "cone half-angle = 2σ"
    scene.update(_state(0.1, (0, 0, -101), sigma=math.nan))
    scene.flush()
    assert not scene._apogee_marker.visible and not scene._landing_marker.visible
    assert not scene._tilt_cone.visible
    scene.close()


def test_vehicle_ghost_only_when_the_vehicle_sends_attitude(server):
    scene = RocketScene(server, max_draw_hz=1e9)
    scene.update(_state(0.0, (0, 0, -1)))
    scene.flush()
    assert not scene._vehicle.visible
    q = quat.exp(np.array([0.0, 0.3, 0.0]))
    scene.update(_state(0.1, (0, 0, -2)), vehicle_q_nb=q)
    scene.flush()
    assert scene._vehicle.visible and np.allclose(scene._vehicle.wxyz, q)
    scene.close()


def test_burst_of_states_is_coalesced_and_the_newest_is_drawn(server):
    scene = RocketScene(server, max_draw_hz=50.0)
    for i in range(400):
        scene.update(_state(i / 400, (0.0, 0.0, -float(i))))
    assert scene.received == 400
    assert scene.updates < 20, f"a 400-state burst should be coalesced, drew {scene.updates}"
    deadline = time.monotonic() + 2.0
    while time.monotonic() < deadline and not np.allclose(scene._rocket.position, (0, 0, -399)):
        time.sleep(0.01)
    assert np.allclose(scene._rocket.position, (0, 0, -399)), f"newest not drawn: {scene._rocket.position}"
    scene.close()


def test_bad_state_is_refused_with_a_message(server):
    scene = RocketScene(server)
    with pytest.raises(ValueError, match="pos_ned_m"):
        scene.update(_state(0.0, (0.0, math.nan, 0.0)))
    with pytest.raises(ValueError, match="camera mode"):
        scene.set_camera_mode(0, "orbit")
    scene.close()


def test_follow_camera_offset_is_the_gui_distance_and_azimuth(server):
    scene = RocketScene(server)
    off = scene._follow_offset()
    assert np.linalg.norm(off) == pytest.approx(30.0), off
    assert off[0] < 0 and off[1] < 0 and off[2] < 0, f"225° from north and above (NED z < 0): {off}"
    elevation = math.degrees(math.asin(-off[2] / np.linalg.norm(off)))
    assert elevation == pytest.approx(20.0)
    scene._follow_azimuth.value = 90.0
    scene._follow_distance.value = 100.0
    off = scene._follow_offset()
    assert np.allclose(
        off / np.linalg.norm(off), [0.0, math.cos(math.radians(20)), -math.sin(math.radians(20))]
    )
    assert np.linalg.norm(off) == pytest.approx(100.0)
    scene.close()


def test_cameras_move_after_the_last_state_of_a_burst(server):
    """A camera move skipped by the camera_hz limit is made later: the last drawn state is looked at.

    (A paused replay after a seek sends one state; without this the cameras stayed where the
    previous state left them.)
    """
    scene = RocketScene(server, max_draw_hz=200.0, camera_hz=5.0)
    for i in range(20):
        scene.update(_state(i / 100, (0.0, 0.0, -10.0 * i)))
        time.sleep(0.01)
    deadline = time.monotonic() + 2.0
    while time.monotonic() < deadline and (scene._camera_owed or scene._last_camera_s < scene._last_draw_s):
        time.sleep(0.02)
    assert np.allclose(scene._rocket.position, (0, 0, -190)), scene._rocket.position
    assert not scene._camera_owed, "a skipped camera move was never made"
    assert scene._last_camera_s >= scene._last_draw_s, (
        f"last camera move at {scene._last_camera_s:.3f}, last draw at {scene._last_draw_s:.3f}"
    )
    scene.close()


def test_update_never_waits_for_a_draw_in_progress(server):
    """The caller is the estimator's receiver thread: a draw (which holds the scene's lock) must not
    hold it up (the station's own scene thread, which used to absorb that wait, is gone)."""
    import threading

    scene = RocketScene(server)
    with scene._lock:  # a draw in progress
        caller = threading.Thread(target=scene.update, args=(_state(0.0, (0.0, 0.0, -5.0)),))
        caller.start()
        caller.join(2.0)
        assert not caller.is_alive(), "update() waited for the draw"
    deadline = time.monotonic() + 2.0
    while time.monotonic() < deadline and scene.updates == 0:
        time.sleep(0.01)
    assert scene.updates == 1 and np.allclose(scene._rocket.position, (0, 0, -5))
    scene.close()


def test_another_vehicle_is_a_rocket_of_its_own_drawn_from_its_pad(server):
    """A companion: its own colour, name, trail, position = its state + its pad's offset."""
    from web.scene import COMPANION_COLORS, ROCKET_COLOR, label_position

    scene = RocketScene(server, max_draw_hz=1e9)
    other = scene.companion((2, 1), "2/1")
    assert scene.companion((2, 1), "2/1") is other, "one rocket per vehicle"
    assert tuple(other._parts[0].color) == COMPANION_COLORS[0] != ROCKET_COLOR
    q = quat.exp(np.array([0.0, 0.3, 0.0]))
    scene.update(_state(1.0, (0.0, 0.0, -50.0)))
    for i in range(20):
        other.update(_state(1.0 + i * 0.1, (0.0, 3.0 * i, -20.0), q=q), offset_ned_m=(5.0, 12.0, 0.0))
        time.sleep(0.02)  # the scene's draw thread takes each (no cap at 1e9 Hz)
    deadline = time.monotonic() + 5
    while other.draws == 0 or not np.allclose(other.position_ned_m, (5.0, 69.0, -20.0)):
        assert time.monotonic() < deadline, f"drawn {other.draws}, at {other.position_ned_m}"
        time.sleep(0.02)
    assert np.allclose(other._frame.position, (5.0, 69.0, -20.0)) and other._frame.visible
    assert np.allclose(other._frame.wxyz, q) or np.allclose(other._frame.wxyz, -q)
    expected = label_position(
        np.array([5.0, 69.0, -20.0]), q, other._axis_b, scene._mesh.length_m * scene._size
    )
    assert np.allclose(other._label.position, expected) and other._label.text == "2/1"
    assert other.trail.points_total >= 10, "its own trail, every 2 m"
    assert scene._trail.points_total == 0, "not the primary's"
    scene.set_label("1/1")
    assert scene._rocket_label.visible and scene._rocket_label.text == "1/1"
    scene.remove_companion((2, 1))
    assert scene.companions == {} and not server.scene.get_handle_by_name(other._prefix)
    scene.close()
