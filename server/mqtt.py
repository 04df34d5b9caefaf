"""The flight through an MQTT broker: the broker's address, the client, the publisher, the follower.

``apogee serve|replay|demo --mqtt mqtt://HOST:PORT[/PREFIX]`` makes a :class:`MqttPublisher`, one
more output of the station's :class:`~server.publish.Publisher` beside the websocket hub. Topics,
per vehicle (``server/README.md``, "MQTT")::

    PREFIX/STATION/online                 "true", or "false" (retained; the broker's will on a lost link)
    PREFIX/STATION/SYSID-COMPID/state     state frames, the websocket's JSON, at --mqtt-rate (QoS 0)
    PREFIX/STATION/SYSID-COMPID/events    the events frame (retained, QoS 1)
    PREFIX/STATION/SYSID-COMPID/link      link health, /api/status's "link", 1 Hz (QoS 0)
    PREFIX/STATION/SYSID-COMPID/summary   the flight so far: phase, max altitude, events (retained, QoS 1)

Publishing never waits: each kind is one latest-value slot with its rate cap
(:class:`web.latest.RateCap`, the station's one such helper); an offer replaces the value not yet
sent (counted in ``replaced``), a thread of its own sends (what it cannot send is counted in
``dropped``). paho's outgoing queue is bounded too (``QUEUE_LIMIT``). A broker that is down or
restarts is reconnected to by paho's network thread, with back-off from ``RECONNECT_MIN_S`` to
``RECONNECT_MAX_S``; the retained topics are sent again on each connection. Nothing here knows the
station's parts: it is given a callable for the vehicle and one for the status. :class:`Follower`
is the other end, ``apogee view`` (``server/view.py``).
"""

from __future__ import annotations

import json
import math
import re
import socket
import ssl
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any
from urllib.parse import unquote, urlsplit

import paho.mqtt.client as paho

from server.frames import json_safe
from web.latest import RateCap

DEFAULT_PREFIX = "apogee"
DEFAULT_RATE_HZ = 20.0
QUEUE_LIMIT = 200
"""Messages paho may hold unsent (QoS 1 in flight, or waiting for a connection); more are dropped."""
RECONNECT_MIN_S = 0.5
RECONNECT_MAX_S = 2.0
KEEPALIVE_S = 10
EVENTS_PERIOD_S = 0.25
"""Events at most 4 times a second (the worker sends them with every batch: their sample count moves)."""
STATUS_PERIOD_S = 1.0
"""How often link health and the summary are taken from the station and published."""
KINDS = ("events", "summary", "link", "state")
RETAINED = frozenset({"events", "summary"})
_NAME_RE = re.compile(r"[^A-Za-z0-9_.-]+")


@dataclass(frozen=True, slots=True)
class Broker:
    """Where the broker is and how to log in (``mqtt://[USER[:PASS]@]HOST[:PORT][/PREFIX]``)."""

    host: str
    port: int
    prefix: str = DEFAULT_PREFIX
    tls: bool = False
    """``mqtts://``: TLS (the system's CAs, or ``ca_file``)."""
    username: str | None = None
    password: str | None = None
    ca_file: Path | None = None

    @property
    def url(self) -> str:
        """The address without the password (for status and messages)."""
        user = f"{self.username}@" if self.username else ""
        return f"{'mqtts' if self.tls else 'mqtt'}://{user}{self.host}:{self.port}/{self.prefix}"


def parse_broker(
    url: str,
    *,
    username: str | None = None,
    password_file: str | Path | None = None,
    ca_file: str | Path | None = None,
) -> Broker:
    """Parse ``--mqtt URL`` (and the credential/TLS options); ValueError naming what is wrong."""
    parts = urlsplit(url)
    if parts.scheme not in ("mqtt", "mqtts") or not parts.hostname:
        raise ValueError(f"--mqtt {url!r}: expected mqtt://HOST[:PORT][/PREFIX] or mqtts://...")
    tls = parts.scheme == "mqtts"
    try:
        port = parts.port or (8883 if tls else 1883)
    except ValueError:
        raise ValueError(f"--mqtt {url!r}: the port is not a number in 1-65535") from None
    prefix = parts.path.strip("/") or DEFAULT_PREFIX
    if any(c in prefix for c in "+#") or "//" in prefix:
        raise ValueError(f"--mqtt {url!r}: the topic prefix {prefix!r} may not hold '+', '#' or empty levels")
    user = unquote(parts.username) if parts.username else None
    secret = unquote(parts.password) if parts.password is not None else None
    if username is not None:
        user = username
    if password_file is not None:
        try:
            secret = Path(password_file).read_text().strip()
        except OSError as exc:
            raise ValueError(f"--mqtt-password-file {password_file}: {exc.strerror or exc}") from None
    if secret is not None and user is None:
        raise ValueError("--mqtt: a password needs a user name (mqtt://USER:PASS@HOST or --mqtt-username)")
    if ca_file is not None:
        if not Path(ca_file).is_file():
            raise ValueError(f"--mqtt-ca {ca_file}: no such file")
        if not tls:
            raise ValueError(f"--mqtt-ca needs an mqtts:// broker, not {url!r}")
    return Broker(
        host=parts.hostname,
        port=port,
        prefix=prefix,
        tls=tls,
        username=user,
        password=secret,
        ca_file=None if ca_file is None else Path(ca_file),
    )


def topic_name(text: str) -> str:
    """``text`` as one topic level: letters, digits, ``_.-`` (anything else becomes ``-``)."""
    return _NAME_RE.sub("-", text).strip("-") or "station"


def vehicle_level(vehicle: tuple[int, int] | None) -> str:
    """The topic level of a vehicle: ``SYSID-COMPID`` (``0-0`` before one is heard)."""
    return "0-0" if vehicle is None else f"{vehicle[0]}-{vehicle[1]}"


def make_client(broker: Broker, client_id: str) -> paho.Client:
    """A paho client (MQTT 3.1.1) with the broker's credentials, TLS and the reconnect back-off."""
    client = paho.Client(
        paho.CallbackAPIVersion.VERSION2,
        client_id=client_id,
        protocol=paho.MQTTv311,
        reconnect_on_failure=True,
    )
    if broker.username is not None:
        client.username_pw_set(broker.username, broker.password)
    if broker.tls:
        client.tls_set(
            ca_certs=None if broker.ca_file is None else str(broker.ca_file), cert_reqs=ssl.CERT_REQUIRED
        )
    client.reconnect_delay_set(min_delay=RECONNECT_MIN_S, max_delay=RECONNECT_MAX_S)
    return client


def dumps(payload: Any) -> bytes:
    """JSON as the websocket sends it (compact, NaN not allowed: frames already hold null)."""
    return json.dumps(payload, separators=(",", ":"), allow_nan=False).encode()


class Connection:
    """Connection bookkeeping shared by the publisher and the view's subscriber (paho's callbacks)."""

    def __init__(self, broker: Broker, client_id: str) -> None:
        self.broker = broker
        self.client = make_client(broker, client_id)
        self.connected = threading.Event()
        self.connects = 0
        self.disconnects = 0
        self.last_error: str | None = None
        self.client.on_connect = self._on_connect
        self.client.on_disconnect = self._on_disconnect
        self.client.on_connect_fail = self._on_connect_fail

    def _on_connect(self, client, userdata, flags, reason_code, properties) -> None:
        if reason_code.is_failure:
            self.last_error = f"broker refused the connection: {reason_code}"
            return
        self.connects += 1
        self.connected.set()
        self.connected_now()

    def connected_now(self) -> None:
        """Called on paho's thread after each successful connection."""

    def _on_connect_fail(self, client, userdata) -> None:
        self.last_error = f"cannot connect to {self.broker.host}:{self.broker.port} (retrying)"

    def _on_disconnect(self, client, userdata, flags, reason_code, properties) -> None:
        if self.connected.is_set():
            self.disconnects += 1
        self.connected.clear()
        if reason_code.is_failure:
            self.last_error = f"disconnected: {reason_code}"

    def open(self) -> None:
        """Connect in the background (paho's thread retries with back-off until ``close``)."""
        self.client.connect_async(self.broker.host, self.broker.port, keepalive=KEEPALIVE_S)
        self.client.loop_start()

    def close(self) -> None:
        self.client.disconnect()
        self.client.loop_stop()

    def connection_status(self) -> dict:
        return {
            "broker": self.broker.url,
            "connected": self.connected.is_set(),
            "connects": self.connects,
            "disconnects": self.disconnects,
            "last_error": self.last_error,
        }


class MqttPublisher(Connection):
    """One station's flight to the broker; an output of :class:`server.publish.Publisher`.

    Args:
        broker: where to publish.
        station: the station's topic level (default: this machine's host name).
        rate_hz: state frames per second at most (the newest state each period).
        vehicle: returns the vehicle the frames are of, ``(sysid, compid)`` or None.
        status: returns the station's ``/api/status`` body (link health and the summary come from it).
    """

    name = "mqtt"

    def __init__(
        self,
        broker: Broker,
        *,
        station: str | None = None,
        rate_hz: float = DEFAULT_RATE_HZ,
        vehicle: Callable[[], tuple[int, int] | None] = lambda: None,
        status: Callable[[], dict] | None = None,
    ) -> None:
        if not 0 < rate_hz <= 1000:
            raise ValueError(f"--mqtt-rate {rate_hz} must be in (0, 1000] frames/s")
        self.station = topic_name(station or socket.gethostname())
        super().__init__(broker, client_id=f"apogee-{self.station}-{int(time.time() * 1000) % 10**9}")
        self.rate_hz = float(rate_hz)
        self._vehicle = vehicle
        self._status = status
        periods = {"state": 1.0 / rate_hz, "events": EVENTS_PERIOD_S}
        self._slots: dict[str, RateCap] = {k: RateCap(periods.get(k, 0.0)) for k in KINDS}
        self._next_s = dict.fromkeys(KINDS, -math.inf)
        """Each kind's next release on its grid (see :meth:`_period`)."""
        self._retained: dict[str, Any] = {}
        """The newest payload of each retained kind, offered again on each (re)connection."""
        self._lock = threading.Lock()
        self._wake = threading.Event()
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self.offered = 0
        self.published = 0
        self.replaced = 0
        """Values replaced by a newer one before their period was up (the rate cap: newest wins)."""
        self.dropped = 0
        """Values not sent: no connection to the broker, or paho's queue full."""
        self.bad_frames = 0
        self.online_topic = f"{broker.prefix}/{self.station}/online"
        self.client.max_queued_messages_set(QUEUE_LIMIT)
        self.client.will_set(self.online_topic, b"false", qos=1, retain=True)

    def topic(self, kind: str) -> str:
        return f"{self.broker.prefix}/{self.station}/{vehicle_level(self._vehicle())}/{kind}"

    # -- the station's side: any thread, never blocks ------------------------------------------
    def publish(self, frame: dict) -> None:
        """A built frame (the hub's interface): events are published; other kinds are not."""
        if frame.get("type") == "events":
            self._offer("events", frame)

    def publish_lazy(self, kind: str, build: Callable[[], dict]) -> None:
        """A state frame to build only if it is sent (most are decimated away)."""
        if kind == "state":
            self._offer("state", build)

    def clear(self, kind: str) -> None:
        with self._lock:
            if kind in self._slots:
                self._slots[kind].clear()

    def _offer(self, kind: str, value: Any) -> None:
        with self._lock:
            slot = self._slots[kind]
            replaced = slot.pending
            if replaced:
                self.replaced += 1
            slot.offer(value)
            self.offered += 1
            if kind in RETAINED:
                self._retained[kind] = value
            # Wake the sender for a new value, or when this one may go now: its own timed wait can
            # end tens of ms late on a loaded machine (a 50 ms wait measured 130 ms here).
            wake = not replaced or slot.wait_s(time.monotonic(), self._period(kind)) == 0
        if wake:
            self._wake.set()

    # -- lifecycle -----------------------------------------------------------------------------------
    def start(self) -> MqttPublisher:
        self.open()
        self._thread = threading.Thread(target=self._run, name="mqtt-publish", daemon=True)
        self._thread.start()
        return self

    def stop(self) -> None:
        """Send what is pending, say the station is offline, disconnect."""
        self._stop.set()
        self._wake.set()
        if self._thread is not None:
            self._thread.join(3.0)
        if self.connected.is_set():
            self.client.publish(self.online_topic, b"false", qos=1, retain=True).wait_for_publish(2.0)
        self.close()

    def connected_now(self) -> None:
        self.client.publish(self.online_topic, b"true", qos=1, retain=True)
        with self._lock:
            for kind, value in self._retained.items():
                self._slots[kind].offer(value)
        self._wake.set()

    def _run(self) -> None:
        next_status = time.monotonic()
        while True:
            now = time.monotonic()
            if self._status is not None and now >= next_status:
                next_status = now + STATUS_PERIOD_S
                self._offer_status()
            with self._lock:
                waits = [
                    w for k, s in self._slots.items() if (w := s.wait_s(now, self._period(k))) is not None
                ]
                due = [
                    (k, v) for k, s in self._slots.items() if (v := s.take(now, self._period(k))) is not None
                ]
                for kind, _ in due:
                    period = self._slots[kind].period_s
                    self._next_s[kind] = max(self._next_s[kind] + period, now + period / 2)
            for kind, value in due:
                self._send(kind, value)
            if self._stop.is_set():
                return
            wait = min([*waits, max(0.0, next_status - now)]) if not due else 0.0
            if wait > 0:
                self._wake.wait(wait)
                self._wake.clear()

    def _period(self, kind: str) -> float:
        """The wait after the last release: to the next point of a fixed grid, one period apart.

        A thread's timed wait ends late on a loaded machine (a 50 ms wait measured 130 ms here);
        counting each period from the late release would add that lateness to every period (20/s
        became 11-14/s). On the grid a late release is followed by a shorter wait (at least half a
        period), so the rate holds.
        """
        last = self._slots[kind].last_s
        return 0.0 if last == -math.inf else max(0.0, self._next_s[kind] - last)

    def _offer_status(self) -> None:
        try:
            body = self._status()
        except Exception:
            self.bad_frames += 1
            return
        self._offer("link", json_safe(body.get("link") or {}))
        self._offer("summary", json_safe(summary(body, station=self.station)))

    def _send(self, kind: str, value: Any) -> None:
        try:
            payload = dumps(value() if callable(value) else value)
        except (ValueError, TypeError):
            self.bad_frames += 1
            return
        retain = kind in RETAINED
        info = self.client.publish(self.topic(kind), payload, qos=1 if retain else 0, retain=retain)
        if info.rc == paho.MQTT_ERR_SUCCESS:
            self.published += 1
        else:  # not connected (QoS 0 is not queued) or paho's queue is full: newer values will follow
            self.dropped += 1

    def status(self) -> dict:
        """``/api/status``'s ``mqtt``."""
        return self.connection_status() | {
            "topic": f"{self.broker.prefix}/{self.station}/{vehicle_level(self._vehicle())}/",
            "rate_hz": self.rate_hz,
            "offered": self.offered,
            "published": self.published,
            "replaced": self.replaced,
            "dropped": self.dropped,
            "bad_frames": self.bad_frames,
        }


def summary(status: dict, *, station: str) -> dict:
    """The flight so far, from a station's ``/api/status``: what the retained ``summary`` topic holds."""
    vehicle = status.get("vehicle") or {}
    recording = status.get("recording") or {}
    replay = status.get("replay") or {}
    return {
        "type": "summary",
        "station": station,
        "mode": status.get("mode"),
        "system_id": vehicle.get("system_id"),
        "component_id": vehicle.get("component_id"),
        "phase": status.get("phase"),
        "time_s": status.get("time_s"),
        "max_altitude_m": status.get("max_altitude_m"),
        "events": status.get("events") or {},
        "gps": status.get("gps"),
        "rocket_axis_b": status.get("rocket_axis_b"),
        "file": replay.get("file") or recording.get("path"),
        "updated_utc": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
    }


class Follower(Connection):
    """Subscribes to one station's vehicle; the first heard unless ``station``/``vehicle`` name one.

    Args:
        broker: where the station publishes.
        station: the station's topic level, or None for the first station heard.
        vehicle: ``SYSID-COMPID``, or None for the first vehicle heard.
    """

    def __init__(self, broker: Broker, *, station: str | None = None, vehicle: str | None = None) -> None:
        super().__init__(broker, client_id=f"apogee-view-{int(time.time() * 1000) % 10**9}")
        self.station = None if station is None else topic_name(station)
        self.vehicle = vehicle
        self.hub = None
        self.scene = None
        self.to_state: Callable[[dict], Any] = lambda frame: frame
        """A state frame → what the scene draws (``server.view.flight_state``)."""
        self.latest: dict[str, dict] = {}
        """The newest payload of each kind (state, events, link, summary) of the followed vehicle."""
        self.online: bool | None = None
        self.received = 0
        self.bad_messages = 0
        self.other_streams: set[str] = set()
        self.axis_b: tuple[float, ...] | None = None
        self._lock = threading.Lock()
        self.client.on_message = self._on_message

    @property
    def subscription(self) -> str:
        return f"{self.broker.prefix}/{self.station or '+'}/#"

    def connected_now(self) -> None:
        self.client.subscribe(self.subscription, qos=1)

    def _on_message(self, client, userdata, msg) -> None:
        levels = msg.topic[len(self.broker.prefix) + 1 :].split("/")
        try:
            payload = msg.payload.decode()
        except UnicodeDecodeError:
            self.bad_messages += 1
            return
        if len(levels) == 2 and levels[1] == "online":
            if self.station is None or levels[0] == self.station:
                self.online = payload == "true"
            return
        if len(levels) != 3:
            return
        station, vehicle, kind = levels
        with self._lock:
            if self.station is None:
                self.station = station
            if self.vehicle is None and vehicle != vehicle_level(None):
                self.vehicle = vehicle
        if station != self.station or vehicle != self.vehicle:
            self.other_streams.add(f"{station}/{vehicle}")
            return
        try:
            body = json.loads(payload)
        except ValueError:
            self.bad_messages += 1
            return
        self.received += 1
        self.latest[kind] = body
        try:
            self._hand_on(kind, body)
        except (KeyError, TypeError, ValueError):
            self.bad_messages += 1

    def _hand_on(self, kind: str, body: dict) -> None:
        hub, scene = self.hub, self.scene
        if kind == "state":
            if hub is not None:
                hub.publish(body)
            if scene is not None:
                scene.update(self.to_state(body), vehicle_q_nb=body.get("vehicle_q_nb"))
        elif kind == "events" and hub is not None:
            hub.publish(body)
        elif kind == "summary":
            axis = body.get("rocket_axis_b")
            if scene is not None and axis is not None and tuple(axis) != self.axis_b:
                self.axis_b = tuple(axis)
                scene.set_rocket_axis(self.axis_b)

    def status(self) -> dict:
        return self.connection_status() | {
            "subscription": self.subscription,
            "station": self.station,
            "vehicle": self.vehicle,
            "station_online": self.online,
            "received": self.received,
            "bad_messages": self.bad_messages,
            "other_streams": sorted(self.other_streams),
        }


def publish_station(
    station, broker: Broker, *, name: str | None = None, rate_hz: float = DEFAULT_RATE_HZ
) -> MqttPublisher:
    """Start publishing a :class:`~server.station.Station`'s flight; ``stop()`` the result when done."""

    def status() -> dict:
        return station.status() | {"rocket_axis_b": station.publisher.axis_b}

    publisher = MqttPublisher(
        broker,
        station=name,
        rate_hz=rate_hz,
        vehicle=lambda: station.ingest.decoder.vehicle,
        status=status,
    )
    station.publisher.outputs.append(publisher)
    return publisher.start()
