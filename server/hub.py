"""The telemetry hub: fans frames out to every websocket client, each at its own pace.

Each client has one *latest-value slot* per frame type (state, events, replay) instead of a
queue (:class:`web.latest.LatestByKey`): a publisher overwrites the slot, the client's sender
takes whatever is newest when it is ready. So a client is decimated to what it can take (and to
at most ``max_rate_hz`` state frames per second); one whose socket stops draining has its send
time out after ``send_timeout_s`` and is dropped (counted in ``dropped_clients``). A send waits
only once the buffers in flight are full (the client's kernel, this side's 64 KiB send buffer,
uvicorn's write buffer): that drop comes ``send_timeout_s`` after those are full, not after the
client's last read. A client that acknowledges what it received (``?ack=1``, then ``{"type":
"ack", "frames": N}`` — the page does) is flow-controlled instead: at most ``ACK_WINDOW_FRAMES``
frames unacknowledged are in flight (past that it waits, its slots keep the newest), and it is
dropped once it has had frames unacknowledged for ``send_timeout_s`` without an acknowledgement
that moves on (plus the oldest such frame's time on a slow link, :data:`SLOW_LINK_BYTES_PER_S`) —
2 s after it stops reading, whatever the buffers on the way hold (server/README.md). Nothing a
client does can stall the publisher, the other clients or ingest.

Publishing is thread-safe (the estimator's receiver thread publishes) and wakes the clients at
once: a client's state is sent the moment its period allows, never on a fixed tick. A frame's
JSON text is made once, shared by every client, and — for state frames, published for every
estimator state (hundreds a second) — only when a client first sends it (:meth:`publish_lazy`):
the states decimated away cost no JSON at all.
"""

from __future__ import annotations

import asyncio
import contextlib
import json
import threading
import time
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass, field

from starlette.websockets import WebSocket, WebSocketDisconnect

from web.latest import LatestByKey

ACK_WINDOW_FRAMES = 64
"""Frames an acknowledging client may have unacknowledged; past that the hub sends it nothing more
until it acknowledges (a second of states at 60 Hz: many round trips of a LAN or a phone's link)."""
AWAKE_TICK_S = 0.1
"""The hub's awake clock ticks this often while it has clients; a tick counts at most 3 of these,
so a stretch in which the server itself did not run (the host paused the machine, a laptop's lid
shut) is not a client's stall: every acknowledging client would otherwise be dropped at once."""
SLOW_LINK_BYTES_PER_S = 32 * 1024
"""The slowest link a client may be on (a phone's poor 3G, 256 kbit/s): the next frame it must take
adds its own size at this rate to the send timeout (a 300 kB history frame: 9 s more), so a slow
link taking a big frame is not a stall; a state frame (~1.5 kB) adds 0.05 s."""

KINDS = ("events", "replay", "history", "state")  # rare ones first; history before the states it precedes
# Other vehicles' frames have slots of their own, ``state@SYS-COMP`` (capped as ``state``), ``events@…``,
# ``history@…`` (server/publish.py): the frames' ``type`` stays state, events, history.


class _Frame:
    """One published frame; its JSON text is built on first use and then shared."""

    __slots__ = ("_build", "_text")

    def __init__(self, *, text: str | None = None, build: Callable[[], dict] | None = None) -> None:
        self._text = text
        self._build = build

    @property
    def text(self) -> str:
        """The frame's JSON (ValueError/TypeError if the builder made something JSON cannot hold).

        Two threads asking at once may both build it: the same text, so harmless.
        """
        if self._text is None:
            self._text = _dumps(self._build())
            self._build = None
        return self._text


def _dumps(frame: dict) -> str:
    return json.dumps(frame, separators=(",", ":"), allow_nan=False)


@dataclass(slots=True)
class _Client:
    id: int
    websocket: WebSocket
    slots: LatestByKey[str, _Frame]
    wake: asyncio.Event = field(default_factory=asyncio.Event)
    sent: int = 0
    connected_s: float = field(default_factory=time.monotonic)
    acks: bool = False
    """The client acknowledges the frames it received (``?ack=1``): flow-controlled, see the module."""
    acked: int = 0
    progress_s: float = 0.0
    """When (on the hub's awake clock, :meth:`TelemetryHub.awake_s`) the client last made progress:
    the acknowledgement that moved ``acked`` on, or the send that left it behind after it had
    acknowledged everything."""
    acked_wake: asyncio.Event = field(default_factory=asyncio.Event)
    inflight: deque[int] = field(default_factory=deque)
    """The sizes (bytes) of the frames sent and not yet acknowledged, oldest first."""

    def unacked(self) -> int:
        return self.sent - self.acked if self.acks else 0

    def deadline_s(self, timeout_s: float) -> float:
        """When this acknowledging client, behind, is a stall: the timeout after its last progress,
        plus the time the oldest frame it has not acknowledged takes on a slow link."""
        first = self.inflight[0] if self.inflight else 0
        return self.progress_s + timeout_s + first / SLOW_LINK_BYTES_PER_S

    def acknowledge(self, frames: object, now_s: float) -> None:
        """Take an acknowledgement of ``frames`` received in all (a count; anything else is ignored)."""
        if not self.acks or isinstance(frames, bool) or not isinstance(frames, int):
            return
        frames = min(frames, self.sent)
        if frames > self.acked:
            for _ in range(frames - self.acked):
                self.inflight.popleft()
            self.acked = frames
            self.progress_s = now_s
            self.acked_wake.set()


class TelemetryHub:
    """Per-client latest-value fan-out of JSON frames (see module docstring)."""

    def __init__(self, *, max_rate_hz: float = 60.0, send_timeout_s: float = 2.0) -> None:
        if not 0 < max_rate_hz <= 1000:
            raise ValueError(f"hub max_rate_hz {max_rate_hz} must be in (0, 1000]")
        self.max_rate_hz = max_rate_hz
        self.send_timeout_s = send_timeout_s
        self._loop: asyncio.AbstractEventLoop | None = None
        self._clients: dict[int, _Client] = {}
        self._latest: dict[str, _Frame] = {}
        self._lock = threading.Lock()
        self._next_id = 1
        self._greetings: dict[str, Callable[[], dict]] = {}
        self.published = 0
        self.dropped_clients = 0
        self.bad_frames = 0
        """Lazy frames whose builder failed (skipped, the client goes on)."""
        self.acks_received = 0
        """Acknowledgements that moved a client on (``?ack=1`` clients: the page)."""
        self._awake_s = 0.0
        self._tick_s = time.monotonic()
        self._ticker: asyncio.TimerHandle | None = None

    @property
    def clients(self) -> int:
        return len(self._clients)

    def bind_loop(self, loop: asyncio.AbstractEventLoop) -> None:
        """Called once from the server's event loop at start-up."""
        self._loop = loop

    def publish(self, frame: dict) -> None:
        """Offer a frame to every client (any thread; never blocks). Its JSON is made here, once."""
        self._offer_all(frame["type"], _Frame(text=_dumps(frame)))

    def publish_lazy(self, kind: str, build: Callable[[], dict]) -> None:
        """Offer a frame that ``build()`` makes only if a client sends it (any thread; never blocks).

        ``build`` runs on the server's event loop (or in :meth:`latest`'s caller) at most once; it
        must use only what it captured, not state that changes after this call.
        """
        self._offer_all(kind, _Frame(build=build))

    def _offer_all(self, kind: str, frame: _Frame) -> None:
        with self._lock:
            self._latest[kind] = frame
        self.published += 1
        loop = self._loop
        if loop is not None and self._clients:
            with contextlib.suppress(RuntimeError):  # loop closed at shutdown
                loop.call_soon_threadsafe(self._offer, kind, frame)

    def latest(self, kind: str) -> dict | None:
        with self._lock:
            frame = self._latest.get(kind)
        if frame is None:
            return None
        try:
            return json.loads(frame.text)
        except (ValueError, TypeError):
            return None

    def greet(self, kind: str, build: Callable[[], dict]) -> None:
        """Send each client, as it connects, a frame of ``kind`` made for it by ``build()`` (on the
        event loop): what changes too often to publish, such as the flight's history so far."""
        self._greetings[kind] = build

    def clear(self, kind: str) -> None:
        """Forget the newest frame of a kind (after a seek its state is stale)."""
        with self._lock:
            self._latest.pop(kind, None)

    def _offer(self, kind: str, frame: _Frame) -> None:
        for client in self._clients.values():
            client.slots.offer(kind, frame)
            client.wake.set()

    def awake_s(self) -> float:
        """Seconds the hub has been running while it had clients, pauses of the machine left out
        (:data:`AWAKE_TICK_S`): the clock of the acknowledging clients' timeouts."""
        return self._awake_s + min(time.monotonic() - self._tick_s, 3 * AWAKE_TICK_S)

    def _tick(self) -> None:
        now = time.monotonic()
        self._awake_s += min(now - self._tick_s, 3 * AWAKE_TICK_S)
        self._tick_s = now
        self._ticker = None
        if self._clients and self._loop is not None:
            self._ticker = self._loop.call_later(AWAKE_TICK_S, self._tick)

    def status(self) -> dict:
        return {
            "clients": len(self._clients),
            "published": self.published,
            "dropped_clients": self.dropped_clients,
            "bad_frames": self.bad_frames,
            "max_rate_hz": self.max_rate_hz,
            "acking_clients": sum(1 for c in self._clients.values() if c.acks),
            "acks": self.acks_received,
        }

    async def serve(self, websocket: WebSocket, *, rate_hz: float | None = None, ack: bool = False) -> None:
        """Run one accepted client until it disconnects or is dropped; ``ack``: it acknowledges frames."""
        if self._loop is None:
            self._loop = asyncio.get_running_loop()
        rate = self.max_rate_hz if rate_hz is None else max(0.5, min(float(rate_hz), self.max_rate_hz))
        slots: LatestByKey[str, _Frame] = LatestByKey(
            {kind: 1.0 / rate if kind == "state" else 0.0 for kind in KINDS},
            default_period_s=lambda kind: 1.0 / rate if kind.startswith("state@") else 0.0,
        )
        client = _Client(self._next_id, websocket, slots, acks=ack)
        self._next_id += 1
        with self._lock:
            latest = dict(self._latest)
        for kind, frame in latest.items():
            slots.offer(kind, frame)
        for kind, build in self._greetings.items():
            slots.offer(kind, _Frame(build=build))
        if latest or self._greetings:
            client.wake.set()
        self._clients[client.id] = client
        if self._ticker is None:
            self._tick()
        reader = asyncio.create_task(self._read(client))
        try:
            await self._send_loop(client, reader)
        finally:
            self._clients.pop(client.id, None)
            reader.cancel()

    async def _read(self, client: _Client) -> None:
        """Take the client's acknowledgements (nothing else is expected); returns when it disconnects."""
        try:
            while True:
                message = await client.websocket.receive()
                if message["type"] == "websocket.disconnect":
                    return
                text = message.get("text")
                if client.acks and text and len(text) < 200:
                    try:
                        ack = json.loads(text)
                    except ValueError:
                        continue
                    if isinstance(ack, dict) and ack.get("type") == "ack":
                        before = client.acked
                        client.acknowledge(ack.get("frames"), self.awake_s())
                        self.acks_received += client.acked > before
        except (WebSocketDisconnect, RuntimeError):
            return

    async def _send_loop(self, client: _Client, reader: asyncio.Task) -> None:
        while not reader.done():
            now = time.monotonic()
            deadline_s = None
            if client.unacked():  # an acknowledging client behind: it must move on within the timeout
                deadline_s = client.deadline_s(self.send_timeout_s) - self.awake_s()
                if deadline_s <= 0:
                    self.dropped_clients += 1
                    await self._close(client.websocket, 1013)
                    return
            if client.unacked() >= ACK_WINDOW_FRAMES:  # its window is full: wait for its acknowledgement
                client.acked_wake.clear()
                if not await self._wait(client.acked_wake, reader, deadline_s):
                    return
                continue
            wait_s = client.slots.wait_s(now)
            if wait_s is None:  # nothing pending: sleep until a frame is published or the client goes
                if not await self._wait(client.wake, reader, deadline_s):
                    return
                client.wake.clear()
                continue
            if wait_s > 0:  # the state's period is not up: the slot may be overwritten meanwhile
                await asyncio.sleep(wait_s if deadline_s is None else min(wait_s, deadline_s))
                continue
            for _kind, frame in client.slots.take_due(time.monotonic()):
                try:
                    text = frame.text
                except (ValueError, TypeError):
                    self.bad_frames += 1
                    continue
                try:
                    await asyncio.wait_for(client.websocket.send_text(text), self.send_timeout_s)
                except TimeoutError:
                    self.dropped_clients += 1
                    await self._close(client.websocket, 1013)
                    return
                except (WebSocketDisconnect, RuntimeError, OSError):
                    return
                if client.acks:
                    if client.unacked() == 0:
                        client.progress_s = self.awake_s()
                    client.inflight.append(len(text))
                client.sent += 1

    @staticmethod
    async def _wait(event: asyncio.Event, reader: asyncio.Task, timeout_s: float | None) -> bool:
        """Wait for ``event`` (or ``timeout_s``); False when the client disconnected meanwhile."""
        waiter = asyncio.ensure_future(event.wait())
        done, _ = await asyncio.wait({waiter, reader}, timeout=timeout_s, return_when=asyncio.FIRST_COMPLETED)
        if waiter not in done:
            waiter.cancel()
        return reader not in done

    @staticmethod
    async def _close(websocket: WebSocket, code: int) -> None:
        with contextlib.suppress(Exception):  # the peer is gone or stuck: abandoned either way
            await asyncio.wait_for(websocket.close(code=code), 1.0)
