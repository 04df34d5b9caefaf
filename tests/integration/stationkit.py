"""Helpers for the service tests: a ground station on ephemeral loopback ports, a sender process,
websocket readers (the websockets library) and a raw websocket client that never reads."""

from __future__ import annotations

import base64
import contextlib
import json
import os
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path

from websockets.sync.client import connect

HERE = Path(__file__).resolve().parent
REPO = HERE.parents[1]
TOY = "toy_estimator:ToyEstimator"


@contextlib.contextmanager
def running_station(config, **kwargs):
    from server.station_server import StationServer

    gs = StationServer(
        config, host=kwargs.pop("host", "127.0.0.1"), port=0, viser=kwargs.pop("viser", False), **kwargs
    )
    gs.start_background()
    try:
        yield gs
    finally:
        gs.stop()


def send_tlog(
    tlog: Path, port: int, *, speed: float = 1.0, loss: float = 0.0, garbage: float = 0.0, host="127.0.0.1"
):
    """Start the sender process (tests/integration/mavtools.py send); returns the Popen."""
    cmd = [
        sys.executable,
        str(HERE / "mavtools.py"),
        "send",
        str(tlog),
        f"udp:{host}:{port}",
        "--speed",
        str(speed),
    ]
    if loss:
        cmd += ["--loss", str(loss)]
    if garbage:
        cmd += ["--garbage", str(garbage)]
    return subprocess.Popen(cmd, stdout=subprocess.PIPE, text=True, cwd=REPO)


def ws_url(gs, query: str = "") -> str:
    return gs.url.replace("http://", "ws://") + "ws/telemetry" + (f"?{query}" if query else "")


class FrameReader:
    """Reads a websocket on a thread and keeps (arrival time, frame) pairs."""

    def __init__(self, url: str, *, ack_every_s: float | None = None, **connect_kwargs) -> None:
        """``ack_every_s``: connect with ``?ack=1`` and acknowledge what was received at most that often
        (0: every frame, as the page does)."""
        if ack_every_s is not None:
            url += ("&" if "?" in url else "?") + "ack=1"
        self.ack_every_s = ack_every_s
        self.ws = connect(url, open_timeout=10, max_size=2**22, **connect_kwargs)
        self.frames: list[tuple[float, dict]] = []
        self._stop = threading.Event()
        self.thread = threading.Thread(target=self._run, daemon=True)
        self.thread.start()

    def _run(self) -> None:
        acked_s = 0.0
        while not self._stop.is_set():
            try:
                text = self.ws.recv(timeout=0.2)
            except TimeoutError:
                text = None
            except Exception:
                return
            now = time.monotonic()
            if text is not None:
                self.frames.append((now, json.loads(text)))
            if self.ack_every_s is not None and now - acked_s >= self.ack_every_s:
                try:
                    self.ws.send(json.dumps({"type": "ack", "frames": len(self.frames)}))
                except Exception:
                    return
                acked_s = now

    def states(self) -> list[dict]:
        return [f for _, f in self.frames if f["type"] == "state"]

    def state_times(self) -> list[float]:
        return [t for t, f in self.frames if f["type"] == "state"]

    def wait_for(self, predicate, timeout_s: float = 20.0):
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            for _, f in reversed(self.frames):
                if predicate(f):
                    return f
            time.sleep(0.02)
        raise AssertionError(f"no matching frame within {timeout_s} s; last: {self.frames[-1:]}")

    def close(self) -> None:
        self._stop.set()
        self.thread.join(2)
        with contextlib.suppress(Exception):
            self.ws.close()


def stuck_websocket(
    host: str, port: int, path: str = "/ws/telemetry", *, rcvbuf: int | None = 4096
) -> socket.socket:
    """Open a websocket by hand and never read from it (a frozen browser tab); ``rcvbuf`` None: the
    kernel's own receive buffer (autotuned, megabytes)."""
    s = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
    if rcvbuf is not None:
        s.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, rcvbuf)
    s.connect((host, port))
    key = base64.b64encode(os.urandom(16)).decode()
    s.sendall(
        (
            f"GET {path} HTTP/1.1\r\nHost: {host}:{port}\r\nUpgrade: websocket\r\nConnection: Upgrade\r\n"
            f"Sec-WebSocket-Key: {key}\r\nSec-WebSocket-Version: 13\r\n\r\n"
        ).encode()
    )
    return s


class SlowReader:
    """A websocket client by hand on a slow link: it reads at most ``bytes_per_s`` (a small receive
    buffer, so the kernel does not take more for it) and acknowledges each whole frame (``?ack=1``)."""

    def __init__(self, host: str, port: int, *, bytes_per_s: float, path: str = "/ws/telemetry?ack=1"):
        self.sock = stuck_websocket(host, port, path, rcvbuf=4096)
        self.bytes_per_s = bytes_per_s
        self.frames: list[str] = []
        self.closed = False
        self._stop = threading.Event()
        self.thread = threading.Thread(target=self._run, daemon=True)
        self.thread.start()

    def _recv(self, buf: bytearray, n: int) -> None:
        while len(buf) < n and not self._stop.is_set():
            chunk = self.sock.recv(min(1024, n - len(buf)))
            if not chunk:
                raise ConnectionError("closed")
            buf += chunk
            time.sleep(len(chunk) / self.bytes_per_s)

    def _run(self) -> None:
        buf = bytearray()
        try:
            self._recv(buf, 4)
            while b"\r\n\r\n" not in buf:
                self._recv(buf, len(buf) + 1)
            del buf[: buf.index(b"\r\n\r\n") + 4]
            while not self._stop.is_set():
                self._recv(buf, 2)
                opcode, size = buf[0] & 0x0F, buf[1] & 0x7F
                head = 2 + {126: 2, 127: 8}.get(size, 0)
                self._recv(buf, head)
                if size >= 126:
                    size = int.from_bytes(buf[2:head], "big")
                self._recv(buf, head + size)
                payload = bytes(buf[head : head + size])
                del buf[: head + size]
                if opcode == 8:
                    raise ConnectionError("closed by the server")
                if opcode == 1:
                    self.frames.append(payload.decode())
                    ack = json.dumps({"type": "ack", "frames": len(self.frames)}).encode()
                    mask = os.urandom(4)
                    masked = bytes(b ^ mask[i % 4] for i, b in enumerate(ack))
                    self.sock.sendall(bytes([0x81, 0x80 | len(ack)]) + mask + masked)
        except (ConnectionError, OSError):
            self.closed = True

    def close(self) -> None:
        self._stop.set()
        with contextlib.suppress(OSError):
            self.sock.close()
        self.thread.join(2)


def typical_rate_hz(times_s) -> float:
    """1 / the median interval between arrivals: the rate a client sees while the machine runs.

    Why not (n − 1) / span: the virtual machines these tests run on are paused by their host now
    and then (vmstat's ``st``: 50–66 % steal for a couple of seconds every ten or so, measured
    here) — everything stops, the station and the test alike, and a span containing a pause says
    nothing about the rate. A pause stretches a few intervals, not the median.
    """
    gaps = sorted(b - a for a, b in zip(times_s, times_s[1:], strict=False))
    if not gaps:
        raise AssertionError(f"{len(times_s)} arrivals: no rate")
    return 1.0 / max(gaps[len(gaps) // 2], 1e-9)


def wait_until(predicate, timeout_s: float = 10.0, what: str = "condition") -> None:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if predicate():
            return
        time.sleep(0.02)
    raise AssertionError(f"timed out after {timeout_s} s waiting for {what}")


_READERS = r"""
import asyncio, json, sys, time
from websockets.asyncio.client import connect

async def one(url, seconds, out):
    async with connect(url, max_size=2**22) as ws:
        print("connected", flush=True)
        times = []
        end = None
        while True:
            timeout = None if end is None else max(0.0, end - time.monotonic())
            try:
                text = await asyncio.wait_for(ws.recv(), timeout)
            except (asyncio.TimeoutError, TimeoutError):
                break
            frame = json.loads(text)
            if frame["type"] == "state":
                times.append(time.monotonic())
                if end is None:
                    end = time.monotonic() + seconds
        out.append(times)

async def main(url, n, seconds):
    out = []
    await asyncio.gather(*(one(url, seconds, out) for _ in range(n)))
    print(json.dumps(out), flush=True)

asyncio.run(main(sys.argv[1], int(sys.argv[2]), float(sys.argv[3])))
"""


def reader_process(url: str, n: int, seconds: float) -> subprocess.Popen:
    """``n`` websocket clients in another process (asyncio); each records its state-frame arrival times
    for ``seconds`` after its first one, then the process prints them all as JSON."""
    return subprocess.Popen(
        [sys.executable, "-c", _READERS, url, str(n), str(seconds)], stdout=subprocess.PIPE, text=True
    )
