"""A real Mosquitto for the tests and benchmarks: Debian's ``/usr/sbin/mosquitto`` on a free loopback
port with a temporary configuration, stopped (or killed and restarted) by the test.

Missing broker: the test is skipped on a developer's machine, fails in CI (``CI=true``), as the
browser tests do with Chromium (``.ci/system-deps`` installs it).
"""

from __future__ import annotations

import contextlib
import json
import os
import pwd
import select
import signal
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path

MOSQUITTO = Path(os.environ.get("APOGEE_MOSQUITTO", "/usr/sbin/mosquitto"))


def require_mosquitto() -> None:
    """Skip (fail in CI) when Mosquitto is not installed."""
    import pytest

    if MOSQUITTO.is_file() and os.access(MOSQUITTO, os.X_OK):
        return
    message = f"{MOSQUITTO} not installed (Debian's mosquitto; 'make system-deps' installs it)"
    if os.environ.get("CI") == "true":
        pytest.fail(message)
    pytest.skip(message)


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


class Mosquitto:
    """One broker process; ``kill()`` and ``start()`` again on the same port (a broker restart)."""

    def __init__(
        self,
        folder: Path,
        *,
        port: int | None = None,
        password_file: Path | None = None,
        tls: tuple[Path, Path] | None = None,
    ) -> None:
        """``tls``: (certificate, key) files: the listener speaks TLS only (``mqtts://``)."""
        self.folder = Path(folder)
        self.folder.mkdir(parents=True, exist_ok=True)
        self.port = port or free_port()
        self.config = self.folder / "mosquitto.conf"
        self.config.write_text(
            f"listener {self.port} 127.0.0.1\n"
            f"user {pwd.getpwuid(os.getuid()).pw_name}\n"  # as root it would switch to 'mosquitto'
            "persistence false\n"
            "max_queued_messages 1000\n"
            "log_dest stderr\n"
            "log_type error\n"
            + ("allow_anonymous true\n" if password_file is None else f"password_file {password_file}\n")
            + ("" if tls is None else f"certfile {tls[0]}\nkeyfile {tls[1]}\n")
        )
        self.process: subprocess.Popen | None = None

    @property
    def url(self) -> str:
        return f"mqtt://127.0.0.1:{self.port}"

    def start(self, timeout_s: float = 10.0) -> Mosquitto:
        log = (self.folder / "mosquitto.log").open("ab")
        self.process = subprocess.Popen(
            [str(MOSQUITTO), "-c", str(self.config)], stdout=log, stderr=log, stdin=subprocess.DEVNULL
        )
        log.close()
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            if self.process.poll() is not None:
                raise RuntimeError(f"mosquitto exited {self.process.returncode}: {self.log()}")
            with contextlib.suppress(OSError), socket.create_connection(("127.0.0.1", self.port), 0.2):
                return self
            time.sleep(0.05)
        raise RuntimeError(f"mosquitto did not listen on {self.port} within {timeout_s} s: {self.log()}")

    def kill(self) -> None:
        """SIGKILL: the broker dies as a crashed or powered-off one does (no goodbye to clients)."""
        if self.process is not None and self.process.poll() is None:
            self.process.send_signal(signal.SIGKILL)
            self.process.wait(5)

    def stop(self) -> None:
        if self.process is not None and self.process.poll() is None:
            self.process.terminate()
            try:
                self.process.wait(5)
            except subprocess.TimeoutExpired:
                self.kill()

    def log(self) -> str:
        path = self.folder / "mosquitto.log"
        return path.read_text(errors="replace")[-2000:] if path.is_file() else ""

    def __enter__(self) -> Mosquitto:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.stop()


class Subscribers:
    """``n`` MQTT subscribers to ``topic`` on one thread (paho's clients, read with ``select``).

    Each keeps ``(arrival time, payload)`` of every message in ``received[i]``. One thread for all:
    a thousand subscribers cost a thousand sockets, not a thousand threads.
    """

    def __init__(self, url, topic: str, n: int, *, keep_payload: bool = True) -> None:
        """``url``: ``mqtt://…`` or a :class:`server.mqtt.Broker` (credentials, TLS)."""
        from server.mqtt import make_client, parse_broker

        broker = parse_broker(url) if isinstance(url, str) else url
        self.received: list[list[tuple[float, bytes]]] = [[] for _ in range(n)]
        self.topics: list[list[str]] = [[] for _ in range(n)]
        """Each message's topic, beside ``received`` (a wildcard subscription's streams told apart)."""
        self.counts = [0] * n
        self.clients = []
        self._keep = keep_payload
        for i in range(n):
            client = make_client(broker, f"test-sub-{i}-{os.getpid()}")
            client.on_message = self._on_message(i)
            client.on_connect = lambda c, u, f, rc, p, topic=topic: c.subscribe(topic, qos=0)
            client.connect(broker.host, broker.port, keepalive=30)
            self.clients.append(client)
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name="mqtt-subscribers", daemon=True)
        self._thread.start()

    def _on_message(self, i: int):
        def on_message(client, userdata, msg) -> None:
            self.counts[i] += 1
            if self._keep:
                self.received[i].append((time.monotonic(), msg.payload))
                self.topics[i].append(msg.topic)

        return on_message

    def _run(self) -> None:
        last_misc = 0.0
        while not self._stop.is_set():
            socks = {c.socket(): c for c in self.clients if c.socket() is not None}
            writers = [s for s, c in socks.items() if c.want_write()]
            readable, writable, _ = select.select(list(socks), writers, [], 0.1)
            for s in readable:
                socks[s].loop_read(100)
            for s in writable:
                socks[s].loop_write()
            now = time.monotonic()
            if now - last_misc > 0.5:
                last_misc = now
                for c in self.clients:
                    c.loop_misc()

    def wait_connected(self, timeout_s: float = 20.0) -> None:
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            if all(c.is_connected() for c in self.clients):
                time.sleep(0.3)  # the SUBACKs follow the CONNACKs
                return
            time.sleep(0.05)
        raise AssertionError(f"{sum(not c.is_connected() for c in self.clients)} subscribers never connected")

    def close(self) -> None:
        self._stop.set()
        self._thread.join(5)
        for c in self.clients:
            with contextlib.suppress(Exception):
                c.disconnect()
                c.socket() and c.socket().close()


def subscriber_process(url: str, topic: str, n: int) -> subprocess.Popen:
    """:class:`Subscribers` in another process (as other machines would be: not sharing the GIL of the
    station under test). It prints ``ready`` once all are connected; close its stdin and it prints,
    as one JSON line, each subscriber's ``[[arrival_s, payload], ...]`` (payloads as text)."""
    return subprocess.Popen(
        [sys.executable, __file__, url, topic, str(n)],
        stdin=subprocess.PIPE,
        stdout=subprocess.PIPE,
        text=True,
        cwd=Path(__file__).resolve().parents[1],
    )


def read_subscribers(proc: subprocess.Popen) -> list[list[tuple[float, str]]]:
    """Close a :func:`subscriber_process`'s stdin and read what each subscriber received."""
    out, _ = proc.communicate(timeout=60)
    return [[(t, p) for t, p in received] for received in json.loads(out.strip().splitlines()[-1])]


if __name__ == "__main__":
    subs = Subscribers(sys.argv[1], sys.argv[2], int(sys.argv[3]))
    subs.wait_connected(60)
    print("ready", flush=True)
    sys.stdin.read()
    subs.close()
    print(json.dumps([[(t, p.decode()) for t, p in r] for r in subs.received]), flush=True)
