"""The telemetry hub: fans frames out to every websocket client, each at its own pace.

Each client has one *latest-value slot* per frame type (state, events, replay) instead of a
queue (:class:`web.latest.LatestByKey`): a publisher overwrites the slot, the client's sender
takes whatever is newest when it is ready. So a client is decimated to what it can take (and to
at most ``max_rate_hz`` state frames per second); one whose socket stops draining has its send
time out after ``send_timeout_s`` and is dropped (counted in ``dropped_clients``). A send waits
only once the buffers in flight are full (the client's kernel, this side's 64 KiB send buffer,
uvicorn's write buffer): the drop comes ``send_timeout_s`` after that, not after the client's
last read (server/README.md). Nothing a client does can stall the publisher, the other clients
or ingest.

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
from collections.abc import Callable
from dataclasses import dataclass, field

from starlette.websockets import WebSocket, WebSocketDisconnect

from web.latest import LatestByKey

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

    def status(self) -> dict:
        return {
            "clients": len(self._clients),
            "published": self.published,
            "dropped_clients": self.dropped_clients,
            "bad_frames": self.bad_frames,
            "max_rate_hz": self.max_rate_hz,
        }

    async def serve(self, websocket: WebSocket, *, rate_hz: float | None = None) -> None:
        """Run one accepted client until it disconnects or is dropped."""
        if self._loop is None:
            self._loop = asyncio.get_running_loop()
        rate = self.max_rate_hz if rate_hz is None else max(0.5, min(float(rate_hz), self.max_rate_hz))
        slots: LatestByKey[str, _Frame] = LatestByKey(
            {kind: 1.0 / rate if kind == "state" else 0.0 for kind in KINDS},
            default_period_s=lambda kind: 1.0 / rate if kind.startswith("state@") else 0.0,
        )
        client = _Client(self._next_id, websocket, slots)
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
        reader = asyncio.create_task(self._read(client))
        try:
            await self._send_loop(client, reader)
        finally:
            self._clients.pop(client.id, None)
            reader.cancel()

    async def _read(self, client: _Client) -> None:
        """Drain what the client sends (nothing is expected); returns when it disconnects."""
        try:
            while True:
                message = await client.websocket.receive()
                if message["type"] == "websocket.disconnect":
                    return
        except (WebSocketDisconnect, RuntimeError):
            return

    async def _send_loop(self, client: _Client, reader: asyncio.Task) -> None:
        while not reader.done():
            wait_s = client.slots.wait_s(time.monotonic())
            if wait_s is None:  # nothing pending: sleep until a frame is published or the client goes
                waiter = asyncio.ensure_future(client.wake.wait())
                done, _ = await asyncio.wait({waiter, reader}, return_when=asyncio.FIRST_COMPLETED)
                if reader in done:
                    waiter.cancel()
                    return
                client.wake.clear()
            elif wait_s > 0:  # the state's period is not up: the slot may be overwritten meanwhile
                await asyncio.sleep(wait_s)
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
                client.sent += 1

    @staticmethod
    async def _close(websocket: WebSocket, code: int) -> None:
        with contextlib.suppress(Exception):  # the peer is gone or stuck: abandoned either way
            await asyncio.wait_for(websocket.close(code=code), 1.0)
