"""The flight through an MQTT broker: the broker's address, the client, the publisher, the follower.

``apogee serve|replay|demo --mqtt mqtt://HOST:PORT[/PREFIX]`` makes a :class:`MqttPublisher`, one
more output of each vehicle's :class:`~server.publish.Publisher` beside the websocket hub (the
primary's and every other vehicle's the station estimates). Topics, per vehicle
(``server/README.md``, "MQTT")::

    PREFIX/STATION/online                 "true", or "false" (retained; the broker's will on a lost link)
    PREFIX/STATION/SYSID-COMPID/state     state frames, the websocket's JSON, at --mqtt-rate (QoS 0)
    PREFIX/STATION/SYSID-COMPID/events    the events frame (retained, QoS 1)
    PREFIX/STATION/SYSID-COMPID/link      link health, /api/status's "link", 1 Hz (QoS 0)
    PREFIX/STATION/SYSID-COMPID/summary   the flight so far: phase, max altitude, events (retained, QoS 1)

Publishing never waits: each kind of each vehicle (:class:`VehicleStream`) is one latest-value
slot with its rate cap (:class:`web.latest.RateCap`, the station's one such helper); an offer
replaces the value not yet sent (counted in ``replaced``), one thread of its own sends every
vehicle's over one connection (what it cannot send is counted in ``dropped``), each count per
vehicle. paho's outgoing queue is bounded too (``QUEUE_LIMIT``). A broker that is down or
restarts is reconnected to by paho's network thread, with back-off from ``RECONNECT_MIN_S`` to
``RECONNECT_MAX_S``; the retained topics are sent again on each connection. Nothing here knows the
station's parts but in :func:`publish_station`: it is given a callable for the primary vehicle and
one for the status. :class:`Follower` is the other end, ``apogee view`` (``server/view.py``): one
vehicle of one station.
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
COUNTS = ("offered", "published", "replaced", "dropped")
"""Each vehicle's counts (``/api/status`` ``mqtt.vehicles[]``), and their totals."""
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


PRIMARY = ""
"""The primary vehicle's stream (its topic level is the primary's ``SYSID-COMPID``, once heard)."""


def stream_of(vehicle: dict | tuple[int, int] | None) -> str:
    """The stream of a frame's ``vehicle`` (None: the primary's; else its ``SYSID-COMPID``)."""
    if vehicle is None:
        return PRIMARY
    if isinstance(vehicle, dict):
        return f"{int(vehicle['system_id'])}-{int(vehicle['component_id'])}"
    return vehicle_level(vehicle)


class VehicleStream:
    """One vehicle's topics: a latest-value slot per kind with its rate cap, and its counts."""

    def __init__(self, rate_hz: float) -> None:
        periods = {"state": 1.0 / rate_hz, "events": EVENTS_PERIOD_S}
        self.slots: dict[str, RateCap] = {k: RateCap(periods.get(k, 0.0)) for k in KINDS}
        self.next_s = dict.fromkeys(KINDS, -math.inf)
        """Each kind's next release on its grid (see :meth:`period`)."""
        self.retained: dict[str, Any] = {}
        """The newest payload of each retained kind, offered again on each (re)connection."""
        self.offered = 0
        self.published = 0
        self.replaced = 0
        """Values replaced by a newer one before their period was up (the rate cap: newest wins)."""
        self.dropped = 0
        """Values not sent: no connection to the broker, or paho's queue full."""
        self.states = 0
        """State frames sent (of ``published``)."""

    def period(self, kind: str) -> float:
        """The wait after the last release: to the next point of a fixed grid, one period apart.

        A thread's timed wait ends late on a loaded machine (a 50 ms wait measured 130 ms here);
        counting each period from the late release would add that lateness to every period (20/s
        became 11-14/s). On the grid a late release is followed by a shorter wait (at least half a
        period), so the rate holds.
        """
        last = self.slots[kind].last_s
        return 0.0 if last == -math.inf else max(0.0, self.next_s[kind] - last)

    def counts(self) -> dict:
        return {name: getattr(self, name) for name in COUNTS} | {"states": self.states}


class _Total:
    """A count of the publisher's, summed over its vehicles' streams (``publisher.published``, …)."""

    def __set_name__(self, owner: type, name: str) -> None:
        self.name = name

    def __get__(self, publisher: MqttPublisher, owner: type | None = None) -> int:
        return sum(getattr(s, self.name) for s in list(publisher._streams.values()))


class MqttPublisher(Connection):
    """One station's flight to the broker, every vehicle under its own topics; an output of each
    vehicle's :class:`server.publish.Publisher`.

    Args:
        broker: where to publish.
        station: the station's topic level (default: this machine's host name).
        rate_hz: state frames per second at most, per vehicle (the newest state each period).
        vehicle: returns the primary vehicle, ``(sysid, compid)`` or None (its topic level).
        status: returns the station's ``/api/status`` body (link health and the summaries come from
            it: the primary's from the body, each other vehicle's from its ``vehicles[]`` row).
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
        self._streams: dict[str, VehicleStream] = {PRIMARY: VehicleStream(self.rate_hz)}
        """Each vehicle's stream: the primary's, then each other vehicle's as first offered."""
        self._lock = threading.Lock()
        self._wake = threading.Event()
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self.bad_frames = 0
        self.online_topic = f"{broker.prefix}/{self.station}/online"
        self.client.max_queued_messages_set(QUEUE_LIMIT)
        self.client.will_set(self.online_topic, b"false", qos=1, retain=True)

    def level(self, stream: str) -> str:
        """The topic level of a stream: the primary's ``SYSID-COMPID`` now, or the other vehicle's."""
        return stream or vehicle_level(self._vehicle())

    def topic(self, kind: str, stream: str = PRIMARY) -> str:
        return f"{self.broker.prefix}/{self.station}/{self.level(stream)}/{kind}"

    offered = _Total()
    published = _Total()
    replaced = _Total()
    dropped = _Total()

    # -- the station's side: any thread, never blocks ------------------------------------------
    def publish(self, frame: dict) -> None:
        """A built frame (the hub's interface): events are published; other kinds are not."""
        if frame.get("type") == "events":
            self._offer(stream_of(frame.get("vehicle")), "events", frame)

    def publish_lazy(self, kind: str, build: Callable[[], dict]) -> None:
        """A frame to build only if it is sent (most states are decimated away). ``kind`` is the
        hub's slot: ``state``/``events`` for the primary, ``state@SYSID-COMPID``, … for another."""
        base, _, stream = kind.partition("@")
        if base in ("state", "events"):
            self._offer(stream, base, build)

    def clear(self, kind: str) -> None:
        base, _, stream = kind.partition("@")
        with self._lock:
            target = self._streams.get(stream)
            if target is not None and base in target.slots:
                target.slots[base].clear()

    def _offer(self, stream: str, kind: str, value: Any) -> None:
        with self._lock:
            target = self._streams.get(stream)
            if target is None:
                target = self._streams[stream] = VehicleStream(self.rate_hz)
            slot = target.slots[kind]
            replaced = slot.pending
            if replaced:
                target.replaced += 1
            slot.offer(value)
            target.offered += 1
            if kind in RETAINED:
                target.retained[kind] = value
            # Wake the sender for a new value, or when this one may go now: its own timed wait can
            # end tens of ms late on a loaded machine (a 50 ms wait measured 130 ms here).
            wake = not replaced or slot.wait_s(time.monotonic(), target.period(kind)) == 0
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
            for target in self._streams.values():
                for kind, value in target.retained.items():
                    target.slots[kind].offer(value)
        self._wake.set()

    def _run(self) -> None:
        next_status = time.monotonic()
        while True:
            now = time.monotonic()
            if self._status is not None and now >= next_status:
                next_status = now + STATUS_PERIOD_S
                self._offer_status()
            waits: list[float] = []
            due: list[tuple[str, VehicleStream, str, Any]] = []
            with self._lock:
                for stream, target in self._streams.items():
                    for kind, slot in target.slots.items():
                        period = target.period(kind)
                        if (w := slot.wait_s(now, period)) is not None:
                            waits.append(w)
                        if (v := slot.take(now, period)) is not None:
                            due.append((stream, target, kind, v))
                            step = slot.period_s
                            target.next_s[kind] = max(target.next_s[kind] + step, now + step / 2)
            for stream, target, kind, value in due:
                self._send(stream, target, kind, value)
            if self._stop.is_set():
                return
            wait = min([*waits, max(0.0, next_status - now)]) if not due else 0.0
            if wait > 0:
                self._wake.wait(wait)
                self._wake.clear()

    def _offer_status(self) -> None:
        try:
            body = self._status()
            others = [
                (vehicle_level((row["system_id"], row["component_id"])), row)
                for row in body.get("vehicles") or []
                if not row.get("primary")
            ]
        except Exception:
            self.bad_frames += 1
            return
        link = body.get("link") or {}
        self._offer(PRIMARY, "link", json_safe(link))
        self._offer(PRIMARY, "summary", json_safe(summary(body, station=self.station)))
        for stream, row in others:
            self._offer(stream, "link", json_safe(vehicle_link(link, row)))
            self._offer(stream, "summary", json_safe(summary(body, station=self.station, row=row)))

    def _send(self, stream: str, target: VehicleStream, kind: str, value: Any) -> None:
        try:
            payload = dumps(value() if callable(value) else value)
        except (ValueError, TypeError):
            self.bad_frames += 1
            return
        retain = kind in RETAINED
        info = self.client.publish(self.topic(kind, stream), payload, qos=1 if retain else 0, retain=retain)
        with self._lock:
            if info.rc == paho.MQTT_ERR_SUCCESS:
                target.published += 1
                target.states += kind == "state"
            else:  # not connected (QoS 0 is not queued) or paho's queue is full: newer values will follow
                target.dropped += 1

    def status(self) -> dict:
        """``/api/status``'s ``mqtt``: the totals over the vehicles, and each vehicle's."""
        with self._lock:
            streams = list(self._streams.items())
        rows = [
            {"topic": f"{self.broker.prefix}/{self.station}/{self.level(s)}/", "primary": s == PRIMARY}
            | t.counts()
            for s, t in streams
        ]
        return self.connection_status() | {
            "topic": rows[0]["topic"],
            "rate_hz": self.rate_hz,
            **{name: sum(r[name] for r in rows) for name in COUNTS},
            "bad_frames": self.bad_frames,
            "vehicles": rows,
        }


def vehicle_link(link: dict, row: dict) -> dict:
    """Another vehicle's link health: the station's (one radio link, shared) with that vehicle's own
    ``lost`` and ``loss_pct`` (its sender's row of ``senders``; the station's where it has none)."""
    key = (row.get("system_id"), row.get("component_id"))
    own = next((s for s in link.get("senders") or [] if (s["system_id"], s["component_id"]) == key), None)
    return link if own is None else link | {"lost": own["lost"], "loss_pct": own["loss_pct"]}


def summary(status: dict, *, station: str, row: dict | None = None) -> dict:
    """The flight so far, from a station's ``/api/status``: what the retained ``summary`` topic holds.

    ``row``: another vehicle's row of ``vehicles[]`` (its phase, time, maximum, events, GPS, and
    the rocket axis :func:`publish_station` adds); None for the primary (the body's own fields)."""
    own = status if row is None else row
    vehicle = (status.get("vehicle") or {}) if row is None else row
    recording = status.get("recording") or {}
    replay = status.get("replay") or {}
    return {
        "type": "summary",
        "station": station,
        "mode": status.get("mode"),
        "system_id": vehicle.get("system_id"),
        "component_id": vehicle.get("component_id"),
        "primary": row is None,
        "phase": own.get("phase"),
        "time_s": own.get("time_s"),
        "max_altitude_m": own.get("max_altitude_m"),
        "events": own.get("events") or {},
        "gps": own.get("gps"),
        "rocket_axis_b": own.get("rocket_axis_b"),
        "file": replay.get("file") or recording.get("path"),
        "updated_utc": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
    }


MAX_SEEN = 64
"""Vehicles (and other streams) a follower lists at most; more are counted, not listed."""


def says_primary(kind: str, body: dict) -> bool | None:
    """Whether a message says it is of the station's primary vehicle: its state and events frames
    carry no ``vehicle`` (or null), its summary ``primary: true`` (a station that publishes one
    vehicle only does not say: its summary is the primary's); None for link health (no mark)."""
    if kind in ("state", "events"):
        return body.get("vehicle") is None
    if kind == "summary":
        return bool(body.get("primary", True))
    return None


def as_followed(kind: str, body: dict) -> dict:
    """The followed vehicle's frame as the view's own: without ``vehicle`` (the page shows only
    frames without it on its dashboard, as the primary's; a state frame keeps ``vehicle: null``)."""
    if body.get("vehicle") is None:
        return body
    frame = {k: v for k, v in body.items() if k != "vehicle"}
    return frame | {"vehicle": None} if kind == "state" else frame


class Follower(Connection):
    """Subscribes to one station's vehicle: the one named, else the station's primary.

    A station publishes every vehicle it estimates under its own ``SYSID-COMPID`` level. With no
    ``vehicle`` named the follower follows the first whose messages say it is the primary
    (:func:`says_primary`) in a message the station sends now — not a retained one, which may be
    of a vehicle the station had before (its summary comes every second) — and the newest message
    of each kind it heard of that vehicle before (its retained events) is handed on then. Only the
    followed vehicle's messages reach the hub and the scene — two vehicles' frames are never mixed
    — as the view's own (:func:`as_followed`); every vehicle heard is listed in :meth:`status`
    (``vehicles``).

    Args:
        broker: where the station publishes.
        station: the station's topic level, or None for the first station heard.
        vehicle: ``SYSID-COMPID``, or None for the station's primary.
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
        self.unlisted = 0
        """Streams and vehicles heard beyond :data:`MAX_SEEN` (counted, not listed)."""
        self.seen: dict[str, dict] = {}
        """Each vehicle of the followed station heard: messages, primary, phase, time_s."""
        self._waiting: dict[str, dict[str, dict]] = {}
        """Before a vehicle is chosen: the newest payload of each kind of each vehicle heard."""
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
        try:
            body = json.loads(payload)
        except ValueError:
            body = None
        if not isinstance(body, dict):
            self.bad_messages += 1
            return
        with self._lock:
            if self.station is None:
                self.station = station
            if station != self.station:
                self._other(f"{station}/{vehicle}")
                return
            primary = says_primary(kind, body)
            self._note(vehicle, kind, body, primary)
            backlog: dict[str, dict] = {}
            # chosen on a message sent now, not a retained one: the broker keeps the retained
            # topics of a vehicle the station no longer has (another file replayed, a restart)
            if self.vehicle is None and vehicle != vehicle_level(None) and primary and not msg.retain:
                self.vehicle = vehicle
                backlog = self._waiting.pop(vehicle, {})
                self._waiting.clear()
            if vehicle != self.vehicle:
                self._other(f"{station}/{vehicle}")
                if self.vehicle is None and vehicle in self.seen:
                    self._waiting.setdefault(vehicle, {})[kind] = body
                return
        for k, b in backlog.items():
            if k != kind:
                self._accept(k, b)
        self._accept(kind, body)

    def _other(self, stream: str) -> None:
        if stream in self.other_streams:
            return
        if len(self.other_streams) < MAX_SEEN:
            self.other_streams.add(stream)
        else:
            self.unlisted += 1

    def _note(self, vehicle: str, kind: str, body: dict, primary: bool | None) -> None:
        """The vehicle in :attr:`seen` (under the lock)."""
        row = self.seen.get(vehicle)
        if row is None:
            if len(self.seen) >= MAX_SEEN:
                self.unlisted += 1
                return
            row = self.seen[vehicle] = {"messages": 0, "primary": None, "phase": None, "time_s": None}
        row["messages"] += 1
        if primary is not None:
            row["primary"] = primary
        if kind in ("state", "summary"):
            row["phase"], row["time_s"] = body.get("phase"), body.get("time_s")

    def _accept(self, kind: str, body: dict) -> None:
        self.received += 1
        self.latest[kind] = body
        try:
            self._hand_on(kind, as_followed(kind, body))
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
        with self._lock:
            seen = [
                {"vehicle": v, "followed": v == self.vehicle} | row for v, row in sorted(self.seen.items())
            ]
            others = sorted(self.other_streams)
        return self.connection_status() | {
            "subscription": self.subscription,
            "station": self.station,
            "vehicle": self.vehicle,
            "station_online": self.online,
            "received": self.received,
            "bad_messages": self.bad_messages,
            "other_streams": others,
            "vehicles": seen,
            "unlisted": self.unlisted,
        }


def publish_station(
    station, broker: Broker, *, name: str | None = None, rate_hz: float = DEFAULT_RATE_HZ
) -> MqttPublisher:
    """Start publishing a :class:`~server.station.Station`'s flight, every vehicle it estimates
    (:meth:`~server.station.Station.add_output`); ``stop()`` the result when done."""

    def status() -> dict:
        body = station.status()
        axes = {other.key: other.publisher.axis_b for other in station.others.values()}
        rows = [
            row | {"rocket_axis_b": axes.get((row["system_id"], row["component_id"]))}
            for row in body.get("vehicles") or []
        ]
        return body | {"rocket_axis_b": station.publisher.axis_b, "vehicles": rows}

    publisher = MqttPublisher(
        broker,
        station=name,
        rate_hz=rate_hz,
        vehicle=lambda: station.ingest.decoder.vehicle,
        status=status,
    )
    station.add_output(publisher)
    return publisher.start()
