"""MAVLink sources: UDP, TCP and serial receivers, each on its own thread.

A connection string uses the MAVProxy/pymavlink forms (``udpin:0.0.0.0:14550``, ``udpout:H:P``,
``tcp:H:P``, ``tcpin:H:P``, ``/dev/ttyUSB0,57600`` — ``COM3,57600`` on Windows, ``serial:DEVICE,BAUD``
anywhere —, or a ``.tlog`` path, which the station replays through the replay clock). The
sockets are opened here with the standard library and the serial port with pyserial (Linux,
macOS, Windows), never through ``mavutil.mavlink_connection`` (which takes a new file for a serial
port and executes paths containing ``/bin/``).

The receive thread of a source only reads, parses (its own :class:`~server.framing.PacketParser`)
and hands the packets to a non-blocking sink; it never waits on the estimator, the browser or the
disk. When the sink is full the packets are counted as ``drops``.
"""

from __future__ import annotations

import contextlib
import errno
import os
import re
import selectors
import socket
import sys
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from server.framing import Packet, PacketParser

PacketSink = Callable[[list[Packet]], bool]
"""Takes the packets of one read; returns False when it had to drop them (queue full)."""

KINDS = ("udpin", "udpout", "tcp", "tcpin", "serial", "tlog")
_WINDOWS_PORT = re.compile(r"^COM\d+(,|$)", re.IGNORECASE)
_DEFAULT_BAUD = 57600
_POLL_S = 0.2
_LINUX = sys.platform.startswith("linux")
_CMSG_DROPS = socket.CMSG_SPACE(4) if hasattr(socket, "CMSG_SPACE") else 0  # (not on Windows)
RCVBUF_WANTED_BYTES = 32 * 1024 * 1024
"""Socket receive buffer asked for a UDP source. Linux charges each datagram its whole buffer
(about 1.3 kB for a 60-byte MAVLink packet on loopback), so 32 MB hold ~25,000 datagrams: five
seconds of a 10× replay of a 400 Hz flight. Linux's default (212,992 bytes) overflowed near 5k
datagrams/s while the receive thread was busy (issue 14); 8 MB overflowed when the virtual
machine was paused by its host for a second and the sender then caught up in one burst."""
_SO_RCVBUFFORCE = getattr(socket, "SO_RCVBUFFORCE", 33 if _LINUX else None)
_SO_RXQ_OVFL = getattr(socket, "SO_RXQ_OVFL", 40 if _LINUX else None)
"""Linux: each datagram read carries the socket's count of datagrams the kernel dropped."""


def big_receive_buffer(sock: socket.socket, wanted: int = RCVBUF_WANTED_BYTES) -> int:
    """Ask for a ``wanted``-byte receive buffer; return what the kernel gave (bytes).

    Linux caps SO_RCVBUF at ``net.core.rmem_max`` (and reports twice the size asked, its
    bookkeeping included); with CAP_NET_ADMIN, SO_RCVBUFFORCE passes the cap, so it is tried
    first. Whatever is granted is reported in the source's status as ``rcvbuf_bytes``.
    """
    forced = False
    if _SO_RCVBUFFORCE is not None:
        try:
            sock.setsockopt(socket.SOL_SOCKET, _SO_RCVBUFFORCE, wanted)
            forced = True
        except OSError:
            pass  # no CAP_NET_ADMIN: capped at rmem_max
    if not forced:
        with contextlib.suppress(OSError):
            sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, wanted)
    return sock.getsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF)


def count_kernel_drops(sock: socket.socket) -> bool:
    """Ask Linux to report the datagrams it drops for ``sock`` (SO_RXQ_OVFL); False if it cannot."""
    if _SO_RXQ_OVFL is None:
        return False
    try:
        sock.setsockopt(socket.SOL_SOCKET, _SO_RXQ_OVFL, 1)
    except OSError:
        return False
    return True


@dataclass(frozen=True, slots=True)
class SourceSpec:
    """A parsed connection string."""

    kind: str
    """One of :data:`KINDS`."""
    conn: str
    """The string as the user gave it."""
    host: str = ""
    port: int = 0
    path: str = ""
    """Serial device or .tlog file."""
    baud: int = 0


def parse_conn(conn: str) -> SourceSpec:
    """Parse a MAVProxy-style connection string; ValueError naming the string and the allowed forms."""
    allowed = (
        "udpin:HOST:PORT, udpout:HOST:PORT, tcp:HOST:PORT, tcpin:HOST:PORT, /dev/ttyX[,BAUD], COMn[,BAUD], "
        "serial:DEVICE[,BAUD] or FILE.tlog"
    )
    text = conn.strip()
    if not text:
        raise ValueError(f"source '': empty connection string; allowed: {allowed}")
    if text.lower().endswith(".tlog"):
        return SourceSpec("tlog", conn, path=text)
    head, sep, rest = text.partition(":")
    kind = {"udp": "udpin"}.get(head, head)
    if sep and kind in ("udpin", "udpout", "tcp", "tcpin"):
        host, sep2, port_text = rest.rpartition(":")
        if not sep2 or not host:
            raise ValueError(f"source '{conn}': expected {kind}:HOST:PORT")
        try:
            port = int(port_text)
        except ValueError:
            raise ValueError(f"source '{conn}': port '{port_text}' is not a number") from None
        if not 0 <= port <= 65535 or (port == 0 and kind in ("udpout", "tcp")):
            raise ValueError(f"source '{conn}': port {port} out of range 1-65535")
        return SourceSpec(kind, conn, host=host.strip("[]"), port=port)
    if text.startswith("/dev/") or text.startswith("serial:") or _WINDOWS_PORT.match(text):
        device = text.removeprefix("serial:")
        path, _, baud_text = device.partition(",")
        try:
            baud = int(baud_text) if baud_text else _DEFAULT_BAUD
        except ValueError:
            raise ValueError(f"source '{conn}': baud rate '{baud_text}' is not a number") from None
        if baud <= 0:
            raise ValueError(f"source '{conn}': baud rate must be positive")
        return SourceSpec("serial", conn, path=path, baud=baud)
    raise ValueError(f"source '{conn}': not a connection string; allowed: {allowed}")


def gcs_heartbeat_factory() -> Callable[[], bytes]:
    """A function returning the next ground-station HEARTBEAT packet (sysid 255, compid 190)."""
    mav = mavlink.MAVLink(None, srcSystem=255, srcComponent=190)

    def next_packet() -> bytes:
        msg = mav.heartbeat_encode(mavlink.MAV_TYPE_GCS, mavlink.MAV_AUTOPILOT_INVALID, 0, 0, 0)
        packet = bytes(msg.pack(mav))
        mav.seq = (mav.seq + 1) % 256
        return packet

    return next_packet


class Source:
    """Base of the receivers: a daemon thread, counters, ``start()``/``stop()``/``status()``."""

    datagrams = False
    sends_heartbeat = False

    def __init__(self, spec: SourceSpec, *, source_id: int, sink: PacketSink) -> None:
        self.spec = spec
        self.source_id = source_id
        self._sink = sink
        self.parser = PacketParser(source_id=source_id, datagrams=self.datagrams)
        self.drops = 0
        self.kernel_drops: int | None = None
        """Datagrams the kernel dropped before they were read — the socket's buffer was full
        (UDP sources on Linux, as of the last datagram read: the kernel stamps its count on the
        datagrams queued after a drop; None where it is not known)."""
        self.rcvbuf_bytes: int | None = None
        """The socket receive buffer the kernel granted (UDP sources; None for the others)."""
        self.connected = False
        self.last_error: str | None = None
        self.started_s = time.time()
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run_guarded, name=f"source-{source_id}", daemon=True)
        self._heartbeat = gcs_heartbeat_factory()
        self._last_heartbeat_s = 0.0

    # -- lifecycle -------------------------------------------------------------------------------
    def open(self) -> None:
        """Open the socket/port now, so that a bad address fails at start-up with a clear error."""

    def start(self) -> Source:
        self.open()
        self._thread.start()
        return self

    def stop(self, timeout_s: float = 2.0) -> None:
        self._stop.set()
        if self._thread.is_alive():
            self._thread.join(timeout_s)
        self.close()

    def close(self) -> None:
        """Release the socket/port."""

    @property
    def alive(self) -> bool:
        return self._thread.is_alive()

    # -- receive path ----------------------------------------------------------------------------
    def _run_guarded(self) -> None:
        while not self._stop.is_set():
            try:
                self._run()
            except OSError as exc:
                self.connected = False
                self.last_error = f"{type(exc).__name__}: {exc}"
                self._stop.wait(1.0)

    def _run(self) -> None:
        raise NotImplementedError

    def _deliver(self, data: bytes, parser: PacketParser | None = None) -> None:
        packets = (parser or self.parser).feed(data, time.time())
        if packets and not self._sink(packets):
            self.drops += len(packets)

    def _maybe_heartbeat(self, send: Callable[[bytes], object]) -> None:
        now = time.monotonic()
        if self.sends_heartbeat and now - self._last_heartbeat_s >= 1.0:
            self._last_heartbeat_s = now
            with contextlib.suppress(OSError):
                send(self._heartbeat())

    def status(self) -> dict:
        c = self.parser.counts
        return {
            "id": self.source_id,
            "conn": self.spec.conn,
            "kind": self.spec.kind,
            "connected": self.connected,
            "alive": self.alive,
            "packets": c.packets,
            "bytes": c.bytes,
            "bad_bytes": c.bad_bytes,
            "bad_crc": c.bad_crc,
            "unknown": c.unknown,
            "unknown_refused": c.unknown_refused,
            "rcvbuf_bytes": self.rcvbuf_bytes,
            "drops": self.drops,
            "kernel_drops": self.kernel_drops,
            "last_error": self.last_error,
        }


class UdpInSource(Source):
    """``udpin:HOST:PORT`` — bind and listen; port 0 binds any free port (see :attr:`address`)."""

    datagrams = True

    def open(self) -> None:
        family = socket.AF_INET6 if ":" in self.spec.host else socket.AF_INET
        sock = socket.socket(family, socket.SOCK_DGRAM)
        sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        self.rcvbuf_bytes = big_receive_buffer(sock)
        self.kernel_drops = 0 if count_kernel_drops(sock) else None
        try:
            sock.bind((self.spec.host, self.spec.port))
        except OSError as exc:
            sock.close()
            raise OSError(
                f"source '{self.spec.conn}': cannot bind UDP {self.spec.host}:{self.spec.port}: {exc}"
            ) from exc
        sock.settimeout(_POLL_S)
        self.sock = sock
        self.address = sock.getsockname()[:2]
        self.connected = True

    def _run(self) -> None:
        sock = self.sock
        while not self._stop.is_set():
            try:
                data = self._receive(sock)
            except TimeoutError:
                continue
            self._deliver(data)

    def _receive(self, sock: socket.socket) -> bytes:
        """One datagram; the kernel's drop count with it when it gives one (SO_RXQ_OVFL)."""
        if self.kernel_drops is None:
            return sock.recvfrom(65535)[0]
        data, ancdata, _, _ = sock.recvmsg(65535, _CMSG_DROPS)
        for level, kind, value in ancdata:
            if level == socket.SOL_SOCKET and kind == _SO_RXQ_OVFL and len(value) >= 4:
                self.kernel_drops = int.from_bytes(value[:4], sys.byteorder)
        return data

    def close(self) -> None:
        with contextlib.suppress(OSError, AttributeError):
            self.sock.close()


class UdpOutSource(UdpInSource):
    """``udpout:HOST:PORT`` — send heartbeats to the vehicle's address and receive its replies."""

    sends_heartbeat = True

    def open(self) -> None:
        family = socket.AF_INET6 if ":" in self.spec.host else socket.AF_INET
        sock = socket.socket(family, socket.SOCK_DGRAM)
        self.rcvbuf_bytes = big_receive_buffer(sock)
        self.kernel_drops = 0 if count_kernel_drops(sock) else None
        sock.settimeout(_POLL_S)
        self.sock = sock
        self.remote = (self.spec.host, self.spec.port)
        self.connected = True

    def _run(self) -> None:
        sock = self.sock
        while not self._stop.is_set():
            self._maybe_heartbeat(lambda b: sock.sendto(b, self.remote))
            try:
                data = self._receive(sock)
            except TimeoutError:
                continue
            self._deliver(data)


class TcpSource(Source):
    """``tcp:HOST:PORT`` — connect (and reconnect every second) to a TCP server."""

    sends_heartbeat = True

    def _run(self) -> None:
        sock = socket.create_connection((self.spec.host, self.spec.port), timeout=2.0)
        sock.settimeout(_POLL_S)
        self.sock = sock
        self.connected = True
        self.last_error = None
        try:
            while not self._stop.is_set():
                self._maybe_heartbeat(sock.sendall)
                try:
                    data = sock.recv(65536)
                except TimeoutError:
                    continue
                if not data:
                    raise ConnectionResetError("connection closed by the remote end")
                self._deliver(data)
        finally:
            self.connected = False
            sock.close()

    def close(self) -> None:
        with contextlib.suppress(OSError, AttributeError):
            self.sock.close()


class TcpInSource(Source):
    """``tcpin:HOST:PORT`` — listen and read every client that connects (one parser per client)."""

    def open(self) -> None:
        family = socket.AF_INET6 if ":" in self.spec.host else socket.AF_INET
        sock = socket.socket(family, socket.SOCK_STREAM)
        sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        try:
            sock.bind((self.spec.host, self.spec.port))
        except OSError as exc:
            sock.close()
            raise OSError(
                f"source '{self.spec.conn}': cannot listen on TCP {self.spec.host}:{self.spec.port}: {exc}"
            ) from exc
        sock.listen(4)
        sock.setblocking(False)
        self.sock = sock
        self.address = sock.getsockname()[:2]
        self.clients = 0

    def _run(self) -> None:
        sel = selectors.DefaultSelector()
        sel.register(self.sock, selectors.EVENT_READ, None)
        try:
            while not self._stop.is_set():
                for key, _ in sel.select(_POLL_S):
                    if key.data is None:
                        conn, _ = self.sock.accept()
                        conn.setblocking(False)
                        parser = PacketParser(source_id=self.source_id)
                        parser.counts = self.parser.counts  # one set of counters for the source
                        sel.register(conn, selectors.EVENT_READ, parser)
                        self.clients += 1
                        self.connected = True
                        continue
                    conn = key.fileobj
                    try:
                        data = conn.recv(65536)
                    except (BlockingIOError, InterruptedError):
                        continue
                    except OSError:
                        data = b""
                    if not data:
                        sel.unregister(conn)
                        conn.close()
                        self.clients -= 1
                        self.connected = self.clients > 0
                        continue
                    self._deliver(data, key.data)
        finally:
            for key in list(sel.get_map().values()):
                if key.data is not None:
                    key.fileobj.close()
            sel.close()

    def close(self) -> None:
        with contextlib.suppress(OSError, AttributeError):
            self.sock.close()


class SerialSource(Source):
    """``/dev/ttyX,BAUD`` (``COM3,BAUD`` on Windows) — a serial port through pyserial: raw, 8N1, no
    flow control, exclusive on POSIX. A port that goes away (a USB radio unplugged) is closed,
    ``connected`` turns false with the error, and it is opened again every second until it is back.
    """

    def open(self) -> None:
        self.port = self._open_port()

    def _open_port(self):
        import serial

        exclusive = {"exclusive": True} if os.name == "posix" else {}
        try:
            port = serial.Serial(self.spec.path, self.spec.baud, timeout=_POLL_S, **exclusive)
        except ValueError as exc:  # pyserial: a baud rate or setting the port cannot take
            raise ValueError(f"source '{self.spec.conn}': {exc}") from None
        except (serial.SerialException, OSError) as exc:
            if getattr(exc, "errno", None) == errno.ENOTTY or "Inappropriate ioctl" in str(exc):
                raise ValueError(
                    f"source '{self.spec.conn}': {self.spec.path} is not a serial port"
                ) from None
            raise OSError(
                f"source '{self.spec.conn}': cannot open serial port {self.spec.path}: {exc}"
            ) from exc
        self.connected = True
        self.last_error = None
        return port

    def _run(self) -> None:
        import serial

        if self.port is None:
            try:
                self.port = self._open_port()
            except ValueError as exc:
                raise OSError(str(exc)) from None
        port = self.port
        try:
            while not self._stop.is_set():
                data = port.read(max(1, min(65536, port.in_waiting)))  # ≤ _POLL_S when nothing comes
                if data:
                    self._deliver(data)
        except (serial.SerialException, OSError, TypeError) as exc:  # TypeError: closed under a read
            if self._stop.is_set():
                return
            raise OSError(f"serial port {self.spec.path}: {exc}") from None
        finally:
            self.connected = False
            self.port = None
            with contextlib.suppress(Exception):
                port.close()

    def close(self) -> None:
        port = getattr(self, "port", None)
        if port is not None:
            with contextlib.suppress(Exception):
                port.close()


_CLASSES: dict[str, type[Source]] = {
    "udpin": UdpInSource,
    "udpout": UdpOutSource,
    "tcp": TcpSource,
    "tcpin": TcpInSource,
    "serial": SerialSource,
}


def open_source(spec: SourceSpec, *, source_id: int, sink: PacketSink) -> Source:
    """Create, open and start the receiver for a live ``spec`` (not ``tlog``: the station replays those)."""
    cls = _CLASSES.get(spec.kind)
    if cls is None:
        raise ValueError(f"source '{spec.conn}': kind '{spec.kind}' is not a live source")
    return cls(spec, source_id=source_id, sink=sink).start()


class Forwarder:
    """``--out udp:HOST:PORT``: relays raw packets unchanged (non-blocking; failures counted)."""

    def __init__(self, target: str) -> None:
        head, _, rest = target.partition(":")
        if head not in ("udp", "udpout"):
            raise ValueError(f"--out '{target}': expected udp:HOST:PORT")
        host, _, port_text = rest.rpartition(":")
        try:
            port = int(port_text)
        except ValueError:
            raise ValueError(f"--out '{target}': port '{port_text}' is not a number") from None
        if not host or not 1 <= port <= 65535:
            raise ValueError(f"--out '{target}': expected udp:HOST:PORT with a port 1-65535")
        self.target = target
        self.address = (host, port)
        self.sock = socket.socket(socket.AF_INET6 if ":" in host else socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.setblocking(False)
        self.sent = 0
        self.failed = 0

    def send(self, raw: bytes) -> None:
        try:
            self.sock.sendto(raw, self.address)
            self.sent += 1
        except OSError:
            self.failed += 1

    def close(self) -> None:
        self.sock.close()

    def status(self) -> dict:
        return {"target": self.target, "sent": self.sent, "failed": self.failed}
