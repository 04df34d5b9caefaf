"""The viser 3D scene of a flight: rocket, trail, pad, predictions, cameras.

:class:`RocketScene` owns every node under ``/apogee`` of one :class:`viser.ViserServer`.
The station calls :meth:`RocketScene.update` with each :class:`FlightState` the estimator
returns, from any thread (viser's setters are thread-safe). The call only stores the state; the
scene's draw thread draws the newest one at most ``max_draw_hz`` (60) times a second, each draw
one ``server.atomic()`` group — the scene's one throttle (:class:`web.latest.RateCap`), so a
400 Hz stream costs ~60 draws/s and a few µs per call. viser sends what changed at about 60
frames/s.

World frame: NED from the pad, up = ``-z`` (see :mod:`web.geometry`). The drawn rocket stands
on its tail at the estimated position and is enlarged (GUI "Rocket size ×", default 8) so that
it can be seen from tens of metres; the cameras look at its drawn middle. Node tree::

    /apogee/rocket            frame  position = pos_ned_m, wxyz = q_nb
    /apogee/rocket/body|nose|fins  meshes in the body frame (mesh +x turned onto rocket_axis_b)
    /apogee/rocket/tilt_cone  translucent cone of half-angle 2·tilt_sigma about the axis, from the nose tip
    /apogee/vehicle           frame  wxyz = the vehicle's own ATTITUDE (faint wireframe ghost), if sent
    /apogee/trail/NNNN        line segments, one chunk of ≤ TRAIL_CHUNK segments each
    /apogee/rocket_label      the primary's name, once other vehicles are drawn
    /apogee/ground, pad, north, predicted_apogee, predicted_landing
    /apogee/vehicles/S-C      another vehicle (:class:`CompanionRocket`): its rocket in its own
                              colours, its label and its trail (``/apogee/vehicles/S-C_trail/NNNN``)

The trail is chunked: a full chunk is never resent, so each trail update sends at most
``TRAIL_CHUNK`` segments however long the flight (viser resends a node's points whole).
Points are taken every ``trail_spacing_m`` of travel (or on a phase change) and the number
of chunks is capped; the oldest chunk is dropped past the cap.
"""

from __future__ import annotations

import math
import threading
import time
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np
import viser
from viser import _messages as viser_messages

from estimator.math import quaternion as quat
from estimator.state import FlightState, Phase
from web.geometry import (
    WORLD_UP,
    cone_mesh,
    cone_scale,
    rocket_mesh,
    rotation_between,
    world_from_ned,
)
from web.latest import RateCap

ROCKET_COLOR = (235, 80, 20)
"""Body tube colour (orange); the browser tests look for it in the canvas."""
NOSE_COLOR = (125, 60, 210)
"""Nose cone colour (violet, unique in the view): the browser tests find "up" with it."""
FIN_COLOR = (40, 40, 48)
GHOST_COLOR = (80, 150, 255)
CONE_COLOR = (255, 210, 60)
COMPANION_COLORS = ((0, 160, 150), (40, 170, 40), (200, 170, 0))
"""Body colours of the other vehicles' rockets (teal, green, ochre), in the order they appear;
the browser tests look for the teal."""
COMPANION_NOSE_COLOR = (20, 60, 140)

PHASE_COLORS: dict[Phase, tuple[int, int, int]] = {
    Phase.PAD: (150, 150, 150),
    Phase.BOOST: (255, 60, 30),
    Phase.COAST: (255, 190, 40),
    Phase.APOGEE: (255, 255, 255),
    Phase.DROGUE: (40, 200, 255),
    Phase.MAIN: (60, 110, 255),
    Phase.LANDED: (60, 200, 90),
}
"""Trail colour per flight phase."""

CAMERA_MODES = ("follow", "pad", "all vehicles", "free")
"""The camera dropdown: follow the (primary) rocket, watch from the pad, frame every vehicle, or free."""
TRAIL_CHUNK = 64
"""Segments per trail chunk (the most the trail resends at once)."""
FOLLOW_OFFSET_NED_M = np.array([-18.0, -18.0, -7.0])
"""Initial camera offset from the pad (before any state)."""
PAD_EYE_NED_M = np.array([-25.0, 15.0, -1.7])
"""Where the "pad" camera stands: 25 m south, 15 m east of the pad, eye height."""
CAMERA_FAR_M = 50_000.0
TILT_CONE_SIGMAS = 2.0
"""The tilt cone's half-angle in units of ``tilt_sigma_deg``."""


@dataclass
class _Trail:
    """Trail points already sent (closed chunks) and the open chunk being grown."""

    chunks: list[viser.LineSegmentsHandle] = field(default_factory=list)
    open_points: list[np.ndarray] = field(default_factory=list)
    open_colors: list[tuple[int, int, int]] = field(default_factory=list)
    open_handle: viser.LineSegmentsHandle | None = None
    last_point: np.ndarray | None = None
    last_phase: Phase | None = None
    counter: int = 0
    points_total: int = 0


class RocketScene:
    """The flight in viser: call :meth:`update` per state, :meth:`reset` after a seek.

    Args:
        server: the process's one viser server (created by the ground-station service).
        rocket_axis_b: unit vector of the nose in the IMU body frame.
        trail_spacing_m: distance travelled between two trail points (m).
        max_trail_chunks: cap on trail chunks kept (each ``TRAIL_CHUNK`` segments).
        camera_hz: how often the follow/pad cameras are moved (wall clock).
        max_draw_hz: how often states are drawn at most (viser sends ~60 frames/s anyway).
    """

    def __init__(
        self,
        server: viser.ViserServer,
        *,
        rocket_axis_b: Sequence[float] | np.ndarray = (1.0, 0.0, 0.0),
        trail_spacing_m: float = 2.0,
        max_trail_chunks: int = 64,
        camera_hz: float = 30.0,
        max_draw_hz: float = 60.0,
    ) -> None:
        if trail_spacing_m <= 0 or max_trail_chunks < 1 or camera_hz <= 0 or max_draw_hz <= 0:
            raise ValueError(
                f"RocketScene: trail_spacing_m ({trail_spacing_m}), camera_hz ({camera_hz}) and "
                f"max_draw_hz ({max_draw_hz}) must be > 0 and max_trail_chunks ({max_trail_chunks}) >= 1"
            )
        self.server = server
        self.trail_spacing_m = float(trail_spacing_m)
        self.max_trail_chunks = int(max_trail_chunks)
        self._camera_period_s = 1.0 / camera_hz
        self._lock = threading.RLock()
        self._trail = _Trail()
        self._camera_modes: dict[int, str] = {}
        self._last_camera_s = 0.0
        self._camera_owed = False
        """A camera move was skipped by the ``camera_hz`` limit: the draw thread makes it later."""
        self._last_label_s = 0.0
        self._rocket_pos = np.zeros(3)
        self._rocket_q = np.array([1.0, 0.0, 0.0, 0.0])
        self._updates = 0
        self._received = 0
        self._latest: RateCap[tuple[FlightState, Sequence[float] | np.ndarray | None]] = RateCap(
            1.0 / max_draw_hz
        )
        """The state to draw next (with the vehicle's attitude), and when the last was drawn."""
        self._latest_lock = threading.Lock()
        """Guards ``_latest`` only: :meth:`update` never waits for a draw (which holds ``_lock``)."""
        self._cone_scale: tuple[float, float, float] | None = None
        self._wake = threading.Event()
        self._closed = threading.Event()
        self._flusher: threading.Thread | None = None
        self._apogee_text = ""
        self._landing_text = ""
        self._companions: dict[tuple[int, int], CompanionRocket] = {}
        self._label_text = ""

        self._mesh = rocket_mesh()
        self._q_bm = rotation_between((1.0, 0.0, 0.0), rocket_axis_b)
        self._rocket_axis_b = quat.rotate(self._q_bm, np.array([1.0, 0.0, 0.0]))

        self._disable_share_tunnel()
        # The 3D view is small inside the dashboard (and on a phone): start with viser's panel folded.
        server.gui.main_panel.minimize()
        server.scene.set_up_direction(WORLD_UP)
        server.initial_camera.up = (0.0, 0.0, -1.0)
        server.initial_camera.far = CAMERA_FAR_M
        server.initial_camera.near = 0.05
        server.initial_camera.position = tuple(FOLLOW_OFFSET_NED_M)
        server.initial_camera.look_at = (0.0, 0.0, 0.0)
        self._build_static_scene()
        self._build_gui()
        server.on_client_connect(self._on_client_connect)
        server.on_client_disconnect(self._on_client_disconnect)

    # ---------------------------------------------------------------- set-up

    def _disable_share_tunnel(self) -> None:
        """Hide viser's share button and drop its handler: it opens an outside tunnel."""
        self.server.gui.configure_theme(show_share_button=False, dark_mode=False)
        handlers = self.server._websock_server._incoming_handlers  # pinned viser 1.1.1
        handlers.pop(viser_messages.ShareUrlRequest, None)

    def _build_static_scene(self) -> None:
        scene = self.server.scene
        scene.world_axes.visible = False
        # Shadows cost software-rendered clients dearly; an ambient light keeps the shaded side orange.
        scene.configure_default_lights(enabled=True, cast_shadow=False)
        scene.add_light_ambient("/apogee/ambient", intensity=1.2)
        scene.add_grid(
            "/apogee/ground",
            plane="xy",
            cell_size=50.0,
            section_size=500.0,
            infinite_grid=True,
            fade_distance=6000.0,
            cell_color=(190, 200, 190),
            section_color=(120, 140, 120),
        )
        scene.add_box("/apogee/pad", color=(110, 110, 120), dimensions=(3.0, 3.0, 0.4), position=(0, 0, -0.2))
        scene.add_label("/apogee/pad/label", "pad", position=(0.0, 0.0, -2.0))
        scene.add_arrows(
            "/apogee/north",
            points=np.array([[[5.0, 0.0, -0.3], [60.0, 0.0, -0.3]]]),
            colors=(200, 30, 30),
            shaft_radius=0.8,
            head_radius=2.5,
            head_length=8.0,
        )
        scene.add_label("/apogee/north/label", "N", position=(66.0, 0.0, -0.3))

        q_bm = tuple(self._q_bm)
        self._rocket = scene.add_frame("/apogee/rocket", show_axes=False)
        parts = (("body", self._mesh.body, ROCKET_COLOR), ("nose", self._mesh.nose, NOSE_COLOR))
        self._rocket_parts = [
            scene.add_mesh_simple(f"/apogee/rocket/{name}", v, f, color=c, wxyz=q_bm)
            for name, (v, f), c in parts
        ]
        self._rocket_parts.append(
            scene.add_mesh_simple(
                "/apogee/rocket/fins", *self._mesh.fins, color=FIN_COLOR, side="double", wxyz=q_bm
            )
        )
        cone_v, cone_f = cone_mesh(length_m=1.0)
        self._tilt_cone = scene.add_mesh_simple(
            "/apogee/rocket/tilt_cone",
            cone_v,
            cone_f,
            color=CONE_COLOR,
            opacity=0.25,
            side="double",
            cast_shadow=False,
            receive_shadow=False,
            wxyz=q_bm,
            visible=False,
        )
        self._vehicle = scene.add_frame("/apogee/vehicle", show_axes=False, visible=False)
        # A coarse, slightly fatter wireframe: visible beside the rocket, never hiding it.
        ghost_v, ghost_f = rocket_mesh(
            diameter_m=1.6 * self._mesh.diameter_m, fin_count=0, segments=6
        ).merged()
        self._ghost = scene.add_mesh_simple(
            "/apogee/vehicle/ghost",
            ghost_v,
            ghost_f,
            color=GHOST_COLOR,
            wireframe=True,
            opacity=0.35,
            cast_shadow=False,
            receive_shadow=False,
            wxyz=q_bm,
        )
        self._rocket_label = scene.add_label(
            "/apogee/rocket_label", "", position=(0.0, 0.0, 0.0), visible=False
        )
        self._apogee_marker = scene.add_icosphere(
            "/apogee/predicted_apogee", radius=3.0, color=(255, 230, 0), opacity=0.6, visible=False
        )
        self._apogee_label = scene.add_label(
            "/apogee/predicted_apogee/label", "apogee", position=(0, 0, -5.0)
        )
        self._landing_marker = scene.add_cylinder(
            "/apogee/predicted_landing",
            radius=10.0,
            height=0.3,
            color=(230, 40, 200),
            opacity=0.5,
            visible=False,
        )
        self._landing_label = scene.add_label(
            "/apogee/predicted_landing/label", "landing", position=(0, -2.0, 0)
        )
        self._apply_size(8.0)

    def _build_gui(self) -> None:
        gui = self.server.gui
        self._size_slider = gui.add_slider(
            "Rocket size ×", min=1.0, max=50.0, step=1.0, initial_value=8.0, hint="draw the rocket larger"
        )
        self._follow_distance = gui.add_slider(
            "Follow distance (m)", min=5.0, max=500.0, step=5.0, initial_value=30.0
        )
        self._follow_azimuth = gui.add_slider(
            "Follow from (° from N)", min=0.0, max=355.0, step=5.0, initial_value=225.0
        )
        self._show_trail = gui.add_checkbox("Trail", True)
        self._show_cone = gui.add_checkbox("Tilt cone (2σ)", True)
        self._show_ghost = gui.add_checkbox("Vehicle's attitude", True)
        self._size_slider.on_update(lambda _: self._apply_size(float(self._size_slider.value)))
        self._follow_distance.on_update(lambda _: self._move_cameras(force=True))
        self._follow_azimuth.on_update(lambda _: self._move_cameras(force=True))
        self._show_trail.on_update(lambda _: self._apply_visibility())
        self._show_ghost.on_update(lambda _: self._apply_visibility())

    def _apply_size(self, size: float) -> None:
        with self._lock:
            self._size = size
            for part in (*self._rocket_parts, self._ghost):
                part.scale = size
            tip_b = self._rocket_axis_b * self._mesh.length_m * size
            self._tilt_cone.position = tip_b  # the cone opens from the nose tip
            self._cone_scale = None

    def _apply_visibility(self) -> None:
        with self._lock:
            for trail in (self._trail, *(c.trail for c in self._companions.values())):
                for chunk in trail.chunks:
                    chunk.visible = self._show_trail.value
                if trail.open_handle is not None:
                    trail.open_handle.visible = self._show_trail.value
            if not self._show_ghost.value:
                self._vehicle.visible = False

    def _on_client_connect(self, client: viser.ClientHandle) -> None:
        client.camera.far = CAMERA_FAR_M
        client.camera.up_direction = (0.0, 0.0, -1.0)
        dropdown = client.gui.add_dropdown("Camera", CAMERA_MODES, initial_value="follow", order=-1.0)
        with self._lock:
            self._camera_modes[client.client_id] = "follow"

        @dropdown.on_update
        def _(_event: object) -> None:
            with self._lock:
                self._camera_modes[client.client_id] = dropdown.value
            self._move_cameras(force=True)

        self._move_cameras(force=True)

    def _on_client_disconnect(self, client: viser.ClientHandle) -> None:
        with self._lock:
            self._camera_modes.pop(client.client_id, None)

    # ---------------------------------------------------------------- updates

    @property
    def rocket_axis_b(self) -> np.ndarray:
        """The rocket axis in the body frame the mesh is drawn along (unit vector)."""
        return self._rocket_axis_b.copy()

    def set_rocket_axis(self, axis_b: Sequence[float] | np.ndarray) -> bool:
        """Draw the rocket (mesh, tilt cone, vehicle ghost) along a new body-frame axis.

        The station calls this when the estimator detects the axis on the pad. Returns whether
        the axis changed.

        Raises:
            ValueError: a non-finite axis, or one shorter than 0.5 (not a direction).
        """
        axis = np.asarray(axis_b, dtype=float).ravel()
        if axis.shape != (3,) or not np.all(np.isfinite(axis)) or np.linalg.norm(axis) < 0.5:
            raise ValueError(
                f"RocketScene.set_rocket_axis: axis_b {axis_b!r} is not a finite 3-vector of length ~1"
            )
        axis = axis / np.linalg.norm(axis)
        with self._lock:
            if np.allclose(axis, self._rocket_axis_b, atol=1e-9):
                return False
            self._q_bm = rotation_between((1.0, 0.0, 0.0), axis)
            self._rocket_axis_b = quat.rotate(self._q_bm, np.array([1.0, 0.0, 0.0]))
            q_bm = tuple(float(v) for v in self._q_bm)
            for part in (*self._rocket_parts, self._tilt_cone, self._ghost):
                part.wxyz = q_bm
            self._apply_size(self._size)
        return True

    @property
    def updates(self) -> int:
        """How many states have been drawn (at most ``max_draw_hz`` per second)."""
        return self._updates

    @property
    def received(self) -> int:
        """How many states :meth:`update` was given."""
        return self._received

    @property
    def trail_points(self) -> int:
        """Trail points currently kept (closed chunks and the open one)."""
        with self._lock:
            return len(self._trail.chunks) * TRAIL_CHUNK + len(self._trail.open_points)

    def camera_mode(self, client_id: int) -> str | None:
        """The camera mode a client chose (``follow``, ``pad``, ``free``), None if unknown."""
        with self._lock:
            return self._camera_modes.get(client_id)

    def set_camera_mode(self, client_id: int, mode: str) -> None:
        """Set a client's camera mode (what its dropdown does)."""
        if mode not in CAMERA_MODES:
            raise ValueError(f"camera mode {mode!r} is not one of {', '.join(CAMERA_MODES)}")
        with self._lock:
            self._camera_modes[client_id] = mode
        self._move_cameras(force=True)

    def update(self, state: FlightState, *, vehicle_q_nb: Sequence[float] | np.ndarray | None = None) -> None:
        """Take one estimated state (and the vehicle's own attitude, when it sends one).

        Only stored (a few µs: the caller is the estimator's receiver thread): the scene's draw
        thread draws the newest state as soon as the last draw is ``1/max_draw_hz`` old, so a
        400 Hz stream costs ~60 draws/s. :meth:`flush` draws it at once.
        """
        pos = np.asarray(state.pos_ned_m, dtype=np.float64)
        if pos.shape != (3,) or not np.all(np.isfinite(pos)):
            raise ValueError(f"RocketScene.update: pos_ned_m must be 3 finite numbers, got {state.pos_ned_m}")
        with self._latest_lock:
            self._latest.offer((state, vehicle_q_nb))
            self._received += 1
        self._start_flusher()

    def flush(self) -> None:
        """Draw the pending state now (if any)."""
        with self._latest_lock:
            item = self._latest.take_now(time.monotonic())
        with self._lock:
            self._draw(item)
        self._move_cameras(force=True)

    def close(self) -> None:
        """Stop the background drawing thread (the scene's nodes stay)."""
        self._closed.set()
        self._wake.set()

    def _start_flusher(self) -> None:
        self._wake.set()
        if self._flusher is None and not self._closed.is_set():
            with self._latest_lock:
                if self._flusher is not None:
                    return
                self._flusher = threading.Thread(
                    target=self._flush_loop, name="rocket-scene-draw", daemon=True
                )
            self._flusher.start()

    def _flush_loop(self) -> None:
        while not self._closed.is_set():
            self._wake.wait()
            self._wake.clear()
            if self._closed.is_set():
                return
            with self._latest_lock:
                waits = [self._latest.wait_s(time.monotonic())]
                waits += [c.latest.wait_s(time.monotonic()) for c in self._companions.values()]
            waits = [w for w in waits if w is not None]
            delay = min(waits) if waits else None
            if delay:
                time.sleep(delay)
            with self._latest_lock:
                item = self._latest.take_now(time.monotonic())
                others = [(c, c.latest.take_now(time.monotonic())) for c in self._companions.values()]
            with self._lock:
                drew = self._draw(item)
                for companion, taken in others:
                    if taken is not None:
                        companion.draw(*taken)
            if drew:
                self._move_cameras()
            self._pay_camera_move()

    def _pay_camera_move(self) -> None:
        """Make the camera move the ``camera_hz`` limit skipped, once its period is up.

        Without it the last state of a burst (a paused replay after a seek) could be drawn with
        the cameras still where the previous state left them, looking at empty sky.
        """
        with self._lock:
            if not self._camera_owed:
                return
            delay = self._last_camera_s + self._camera_period_s - time.monotonic()
        if delay > 0:
            time.sleep(delay)
        self._move_cameras(force=True)

    @property
    def _last_draw_s(self) -> float:
        """When the last state was drawn (``time.monotonic``)."""
        return self._latest.last_s

    def _draw(self, item: tuple[FlightState, Sequence[float] | np.ndarray | None] | None) -> bool:
        """Draw a taken state (caller holds the lock). Returns whether there was one."""
        if item is None:
            return False
        state, vehicle_q_nb = item
        pos = np.asarray(state.pos_ned_m, dtype=np.float64)
        q_nb = quat.normalize(np.asarray(state.q_nb, dtype=np.float64))
        p_world = world_from_ned(pos)
        with self.server.atomic():
            self._rocket_pos = pos
            self._rocket_q = q_nb
            self._rocket.position = p_world
            self._rocket.wxyz = q_nb
            self._update_tilt_cone(state.tilt_sigma_deg)
            self._update_vehicle(p_world, vehicle_q_nb)
            if self._label_text:
                self._rocket_label.position = label_position(
                    p_world, q_nb, self._rocket_axis_b, self._mesh.length_m * self._size
                )
            self._update_trail(pos, Phase(state.phase))
            apogee = state.predicted_apogee_m
            self.set_predictions(
                apogee_m=apogee if math.isfinite(apogee) else None,
                apogee_ne_m=(float(pos[0]), float(pos[1])),
                landing_ne_m=state.predicted_landing_ne_m,
            )
            self._updates += 1
        return True

    def _update_tilt_cone(self, tilt_sigma_deg: float) -> None:
        if not (math.isfinite(tilt_sigma_deg) and self._show_cone.value):
            _show(self._tilt_cone, False)
            return
        k = cone_scale(TILT_CONE_SIGMAS * tilt_sigma_deg)
        length = 0.8 * self._mesh.length_m * self._size
        scale = (length * k[0], length * k[1], length * k[2])
        if (
            self._cone_scale is None
            or abs(scale[1] / self._cone_scale[1] - 1.0) > 0.01
            or scale[0] != self._cone_scale[0]
        ):
            self._tilt_cone.scale = self._cone_scale = scale
        _show(self._tilt_cone, True)

    def _update_vehicle(self, p_world: np.ndarray, vehicle_q_nb: Sequence[float] | np.ndarray | None) -> None:
        if vehicle_q_nb is None or not self._show_ghost.value:
            _show(self._vehicle, False)
            return
        q = np.asarray(vehicle_q_nb, dtype=np.float64)
        if q.shape != (4,) or not np.all(np.isfinite(q)) or np.linalg.norm(q) < 0.5:
            _show(self._vehicle, False)
            return
        self._vehicle.position = p_world
        self._vehicle.wxyz = quat.normalize(q)
        _show(self._vehicle, True)

    def _update_trail(
        self, pos: np.ndarray, phase: Phase, trail: _Trail | None = None, prefix: str = "/apogee/trail"
    ) -> None:
        trail = self._trail if trail is None else trail
        if trail.last_point is None:
            trail.last_point, trail.last_phase = pos, phase
            return
        moved = float(np.linalg.norm(pos - trail.last_point))
        if moved < self.trail_spacing_m and phase == trail.last_phase:
            return
        trail.open_points.append(np.stack([trail.last_point, pos]))
        trail.open_colors.append(PHASE_COLORS.get(phase, (200, 200, 200)))
        trail.last_point, trail.last_phase = pos, phase
        trail.points_total += 1
        self._send_open_chunk(trail, prefix)
        if len(trail.open_points) >= TRAIL_CHUNK:
            trail.chunks.append(trail.open_handle)
            trail.open_handle = None
            trail.open_points, trail.open_colors = [], []
            while len(trail.chunks) > self.max_trail_chunks:
                trail.chunks.pop(0).remove()

    def _send_open_chunk(self, trail: _Trail, prefix: str) -> None:
        points = world_from_ned(np.stack(trail.open_points))
        colors = np.repeat(np.array(trail.open_colors, dtype=np.uint8)[:, None, :], 2, axis=1)
        if trail.open_handle is None:
            trail.open_handle = self.server.scene.add_line_segments(
                f"{prefix}/{trail.counter:05d}",
                points,
                colors,
                thickness=3.0,
                thickness_units="screen",
                visible=bool(self._show_trail.value),
            )
            trail.counter += 1
        else:
            trail.open_handle.points = points
            trail.open_handle.colors = colors

    def set_predictions(
        self,
        *,
        apogee_m: float | None = None,
        apogee_ne_m: tuple[float, float] | None = None,
        landing_ne_m: tuple[float, float] | Sequence[float] | None = None,
    ) -> None:
        """Show (or hide, with None) the predicted apogee (m above the pad) and landing point (N, E m)."""
        with self._lock, self.server.atomic():
            now = time.monotonic()
            relabel = now - self._last_label_s > 0.2
            if apogee_m is None or not math.isfinite(apogee_m):
                _show(self._apogee_marker, False)
            else:
                n, e = apogee_ne_m if apogee_ne_m is not None else self._rocket_pos[:2]
                self._apogee_marker.position = world_from_ned((n, e, -apogee_m))
                _show(self._apogee_marker, True)
                text = f"apogee ≈ {apogee_m:.0f} m"
                if relabel and text != self._apogee_text:
                    self._apogee_label.text = self._apogee_text = text
                    self._last_label_s = now
            if landing_ne_m is None or not all(math.isfinite(float(x)) for x in landing_ne_m):
                _show(self._landing_marker, False)
            else:
                n, e = (float(x) for x in landing_ne_m)
                self._landing_marker.position = world_from_ned((n, e, -0.2))
                _show(self._landing_marker, True)
                text = f"landing {math.hypot(n, e):.0f} m from pad"
                if relabel and text != self._landing_text:
                    self._landing_label.text = self._landing_text = text
                    self._last_label_s = now

    def companion(self, key: tuple[int, int], label: str) -> CompanionRocket:
        """The rocket of another vehicle (made on first use): its ``update``/``reset`` as this scene's."""
        with self._lock:
            rocket = self._companions.get(key)
            if rocket is None:
                color = COMPANION_COLORS[len(self._companions) % len(COMPANION_COLORS)]
                rocket = CompanionRocket(self, key, label, color)
                self._companions = {**self._companions, key: rocket}
            return rocket

    def remove_companion(self, key: tuple[int, int]) -> None:
        """Take another vehicle's rocket out of the scene (another file replayed)."""
        with self._lock:
            rocket = self._companions.get(key)
            if rocket is not None:
                self._companions = {k: v for k, v in self._companions.items() if k != key}
                rocket.remove()

    @property
    def companions(self) -> dict[tuple[int, int], CompanionRocket]:
        """The other vehicles' rockets by (system id, component id)."""
        return dict(self._companions)

    def set_label(self, text: str) -> None:
        """Name the primary rocket in the view (shown once there are other vehicles; "" hides it)."""
        with self._lock:
            if text == self._label_text:
                return
            self._label_text = text
            self._rocket_label.text = text
            self._rocket_label.visible = bool(text)

    def reset(self) -> None:
        """Forget the trail and predictions (after a replay seek or a new flight)."""
        with self._lock, self.server.atomic():
            for chunk in self._trail.chunks:
                chunk.remove()
            if self._trail.open_handle is not None:
                self._trail.open_handle.remove()
            self._trail = _Trail(counter=self._trail.counter)
            self._apogee_marker.visible = False
            self._landing_marker.visible = False
            self._vehicle.visible = False
            self._tilt_cone.visible = False
            with self._latest_lock:
                self._latest.clear()

    # ---------------------------------------------------------------- cameras

    def _move_cameras(self, *, force: bool = False) -> None:
        """Move the cameras of clients in "follow" or "pad" mode, at most ``camera_hz``."""
        now = time.monotonic()
        with self._lock:
            if not force and now - self._last_camera_s < self._camera_period_s:
                self._camera_owed = True
                self._start_flusher()
                return
            self._last_camera_s = now
            self._camera_owed = False
            target = self._camera_target()
            for client_id, client in self.server.get_clients().items():
                mode = self._camera_modes.get(client_id)
                if mode is None or mode == "free":
                    continue
                try:
                    with client.atomic():
                        if mode == "follow":
                            self._follow(client, target)
                        elif mode == "all vehicles":
                            self._frame_all(client, target)
                        else:
                            client.camera.position = world_from_ned(PAD_EYE_NED_M)
                            client.camera.look_at = target
                except (AssertionError, ValueError):
                    continue  # camera not reported yet, or a degenerate look (target at the eye)

    def _camera_target(self) -> np.ndarray:
        """The middle of the drawn rocket (world), which the cameras look at.

        Implements: p + R(q_nb) · axis_b · (L · size / 2).
        """
        half_b = self._rocket_axis_b * (0.5 * self._mesh.length_m * self._size)
        return world_from_ned(self._rocket_pos + quat.rotate(self._rocket_q, half_b)).astype(np.float64)

    def _follow(self, client: viser.ClientHandle, target: np.ndarray) -> None:
        """Put the camera at the follow offset from the rocket, looking at it.

        The offset comes from the GUI (distance, azimuth), not from the client's camera reports:
        a report that lags the rocket by one frame would otherwise be taken as the user's view
        and the camera would drift behind a fast rocket. To orbit freely, choose "free".
        """
        client.camera.position = target + self._follow_offset()
        client.camera.look_at = target

    def _frame_all(self, client: viser.ClientHandle, target: np.ndarray) -> None:
        """Look at the middle of every drawn rocket from the follow direction, far enough to see them all.

        Implements: centre c = mean of the rockets' middles; distance = max(d_follow, 1.8·max|p − c|).
        """
        points = [target]
        for rocket in self._companions.values():
            if rocket.position_ned_m is not None:
                points.append(world_from_ned(rocket.position_ned_m).astype(np.float64))
        centre = np.mean(points, axis=0)
        spread = max(float(np.linalg.norm(p - centre)) for p in points)
        offset = self._follow_offset()
        scale = max(1.0, 1.8 * spread / max(float(np.linalg.norm(offset)), 1e-6))
        client.camera.position = centre + offset * scale
        client.camera.look_at = centre

    def _follow_offset(self) -> np.ndarray:
        """Implements: d·(cos el cos az, cos el sin az, -sin el) in NED, el = 20° above the rocket."""
        distance = float(self._follow_distance.value)
        az = math.radians(float(self._follow_azimuth.value))
        el = math.radians(20.0)
        return distance * np.array([math.cos(el) * math.cos(az), math.cos(el) * math.sin(az), -math.sin(el)])


class CompanionRocket:
    """Another vehicle's rocket in the scene of the primary: drawn in its own colours with its name,
    from the primary's pad (``offset_ned_m``: its pad north, east, down of the primary's), with a
    trail; no cone, ghost or predictions (the dashboard and the vehicle list carry its numbers).
    Made by :meth:`RocketScene.companion`; its states are drawn by the scene's draw thread, each
    vehicle at most ``max_draw_hz``."""

    def __init__(
        self, scene: RocketScene, key: tuple[int, int], label: str, color: tuple[int, int, int]
    ) -> None:
        self.scene = scene
        self.key = key
        self.label = label
        self.color = color
        self.latest: RateCap[tuple] = RateCap(scene._latest.period_s)
        self.trail = _Trail()
        self._prefix = f"/apogee/vehicles/{key[0]}-{key[1]}"
        self._q_bm = scene._q_bm
        self._axis_b = scene._rocket_axis_b
        server = scene.server
        mesh = scene._mesh
        self._frame = server.scene.add_frame(self._prefix, show_axes=False, visible=False)
        q_bm = tuple(float(v) for v in self._q_bm)
        self._parts = [
            server.scene.add_mesh_simple(f"{self._prefix}/{name}", v, f, color=c, wxyz=q_bm)
            for name, (v, f), c in (("body", mesh.body, color), ("nose", mesh.nose, COMPANION_NOSE_COLOR))
        ]
        self._parts.append(
            server.scene.add_mesh_simple(
                f"{self._prefix}/fins", *mesh.fins, color=FIN_COLOR, side="double", wxyz=q_bm
            )
        )
        self._label = server.scene.add_label(
            f"{self._prefix}_label", label, position=(0.0, 0.0, 0.0), visible=False
        )
        self.draws = 0
        self.position_ned_m: np.ndarray | None = None
        """Where it was last drawn (NED from the primary's pad)."""

    def update(
        self,
        state: FlightState,
        *,
        vehicle_q_nb: Sequence[float] | np.ndarray | None = None,
        offset_ned_m: Sequence[float] = (0.0, 0.0, 0.0),
    ) -> None:
        """Take one state of this vehicle (stored; the scene's draw thread draws the newest)."""
        pos = np.asarray(state.pos_ned_m, dtype=np.float64)
        if pos.shape != (3,) or not np.all(np.isfinite(pos)):
            raise ValueError(
                f"CompanionRocket.update: pos_ned_m must be 3 finite numbers, got {state.pos_ned_m}"
            )
        with self.scene._latest_lock:
            self.latest.offer((state, np.asarray(offset_ned_m, dtype=np.float64)))
        self.scene._start_flusher()

    def draw(self, state: FlightState, offset_ned_m: np.ndarray) -> None:
        """Draw a taken state (the scene's lock held)."""
        scene = self.scene
        pos = np.asarray(state.pos_ned_m, dtype=np.float64) + offset_ned_m
        q_nb = quat.normalize(np.asarray(state.q_nb, dtype=np.float64))
        p_world = world_from_ned(pos)
        size = scene._size
        with scene.server.atomic():
            for part in self._parts:
                if part.scale != size:
                    part.scale = size
            self._frame.position = p_world
            self._frame.wxyz = q_nb
            _show(self._frame, True)
            self._label.position = label_position(p_world, q_nb, self._axis_b, scene._mesh.length_m * size)
            _show(self._label, True)
            scene._update_trail(pos, Phase(state.phase), self.trail, f"{self._prefix}_trail")
        self.position_ned_m = pos
        self.draws += 1

    def set_rocket_axis(self, axis_b: Sequence[float] | np.ndarray) -> bool:
        """Draw it along a new body-frame axis (its estimator found it on the pad)."""
        axis = np.asarray(axis_b, dtype=float).ravel()
        if axis.shape != (3,) or not np.all(np.isfinite(axis)) or np.linalg.norm(axis) < 0.5:
            raise ValueError(f"CompanionRocket.set_rocket_axis: axis_b {axis_b!r} is not a direction")
        axis = axis / np.linalg.norm(axis)
        with self.scene._lock:
            if np.allclose(axis, self._axis_b, atol=1e-9):
                return False
            self._q_bm = rotation_between((1.0, 0.0, 0.0), axis)
            self._axis_b = quat.rotate(self._q_bm, np.array([1.0, 0.0, 0.0]))
            for part in self._parts:
                part.wxyz = tuple(float(v) for v in self._q_bm)
        return True

    def reset(self) -> None:
        """Forget its trail (after a seek)."""
        with self.scene._lock, self.scene.server.atomic():
            for chunk in self.trail.chunks:
                chunk.remove()
            if self.trail.open_handle is not None:
                self.trail.open_handle.remove()
            self.trail = _Trail(counter=self.trail.counter)
            with self.scene._latest_lock:
                self.latest.clear()

    def remove(self) -> None:
        """Take its nodes out of the scene."""
        self.reset()
        with self.scene._lock:
            self._label.remove()
            self._frame.remove()


def label_position(p_world: np.ndarray, q_nb: np.ndarray, axis_b: np.ndarray, length_m: float) -> np.ndarray:
    """Where a rocket's name floats: a little beyond its drawn nose.

    Implements: p + R(q_nb) · axis_b · 1.15 L, in the world frame (NED → world).
    """
    nose_ned = quat.rotate(q_nb, axis_b * (1.15 * length_m))
    return (np.asarray(p_world, dtype=np.float64) + world_from_ned(nose_ned)).astype(np.float64)


def _show(handle: viser.SceneNodeHandle, visible: bool) -> None:
    """Set a node's visibility only when it changes (each assignment is a message)."""
    if handle.visible != visible:
        handle.visible = visible
