"""Receivers on real loopback sockets and a real pty, fed real pymavlink packets."""

from __future__ import annotations

import os
import socket
import threading
import time
from pathlib import Path

import pytest
from mavtools import PacketMaker, pad_stream

from server.framing import PacketParser
from server.link import DuplicateFilter, LinkQuality, SequenceTracker
from server.sources import Forwarder, open_source, parse_conn


class Collector:
    def __init__(self, capacity: int = 10**6) -> None:
        self.packets = []
        self.capacity = capacity
        self.lock = threading.Lock()

    def __call__(self, packets) -> bool:
        with self.lock:
            if len(self.packets) + len(packets) > self.capacity:
                return False
            self.packets.extend(packets)
        return True

    def wait(self, n: int, timeout_s: float = 5.0) -> list:
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline and len(self.packets) < n:
            time.sleep(0.01)
        return list(self.packets)


@pytest.mark.parametrize(
    ("conn", "kind", "detail"),
    [
        ("udpin:0.0.0.0:14550", "udpin", ("0.0.0.0", 14550)),
        ("udp:127.0.0.1:0", "udpin", ("127.0.0.1", 0)),
        ("udpout:10.0.0.2:14550", "udpout", ("10.0.0.2", 14550)),
        ("tcp:127.0.0.1:5760", "tcp", ("127.0.0.1", 5760)),
        ("tcpin:0.0.0.0:5760", "tcpin", ("0.0.0.0", 5760)),
    ],
)
def test_parse_conn_network_forms(conn, kind, detail) -> None:
    spec = parse_conn(conn)
    assert (spec.kind, (spec.host, spec.port)) == (kind, detail)


def test_parse_conn_serial_and_tlog() -> None:
    assert (parse_conn("/dev/ttyUSB0,115200").path, parse_conn("/dev/ttyUSB0,115200").baud) == (
        "/dev/ttyUSB0",
        115200,
    )
    assert parse_conn("/dev/ttyACM0").baud == 57600
    assert parse_conn("flights/a b.tlog").kind == "tlog"
    windows = parse_conn("COM3,57600")  # a Windows laptop's USB radio
    assert (windows.kind, windows.path, windows.baud) == ("serial", "COM3", 57600)
    assert (parse_conn("serial:/dev/cu.usbserial-A10K").path, parse_conn("com12").kind) == (
        "/dev/cu.usbserial-A10K",
        "serial",
    )
    with pytest.raises(ValueError, match="not a connection string"):
        parse_conn("COMPUTER")


@pytest.mark.parametrize(
    ("conn", "message"),
    [
        ("udpin:14550", "expected udpin:HOST:PORT"),
        ("tcp:host:port", "is not a number"),
        ("udpout:h:0", "out of range"),
        ("/dev/ttyUSB0,fast", "baud rate 'fast'"),
        ("http://x", "not a connection string"),
        ("", "empty"),
    ],
)
def test_parse_conn_rejects_with_a_clear_message(conn, message) -> None:
    with pytest.raises(ValueError, match=message):
        parse_conn(conn)


def test_parser_keeps_exact_bytes_and_counts_garbage() -> None:
    maker = PacketMaker(7, 9)
    packets = [maker.heartbeat(), maker.highres_imu(1.0), maker.gps_raw_int(1.0)]
    parser = PacketParser()
    junk = b"\x01\x02hello\xfd\x03junk"  # contains a start marker whose "frame" fails
    got = parser.feed(b"".join(packets[:2]) + junk + packets[2])
    assert [p.raw for p in got] == packets, "good packets around the junk must come through byte-exact"
    assert [(p.system_id, p.component_id, p.seq) for p in got] == [(7, 9, 0), (7, 9, 1), (7, 9, 2)]
    assert parser.counts.packets == 3
    assert parser.counts.bad_bytes >= len(junk) - 2, parser.counts


def test_a_mavlink1_frame_of_the_wrong_length_is_no_packet_even_with_a_good_crc() -> None:
    """MAVLink 1 has no truncation: ALTITUDE is 32 bytes there. An 8-byte ALTITUDE frame whose CRC
    happens to match (what bench fuzz found in 10⁶ noise datagrams) is refused; real MAVLink 1
    packets (pymavlink's v1.0 dialect) still pass."""
    from pymavlink.dialects.v10 import ardupilotmega as mavlink1
    from pymavlink.generator.mavcrc import x25crc

    v1 = mavlink1.MAVLink(None, srcSystem=1, srcComponent=1)
    real = [
        bytes(v1.heartbeat_encode(6, 8, 0, 0, 4, 3).pack(v1)),
        bytes(v1.altitude_encode(1, *range(6)).pack(v1)),
    ]
    body = bytes([8, 0, 209, 61, 141]) + bytes(range(8))  # len, seq, sysid, compid, msgid, payload
    crc = x25crc(body)  # pymavlink's own CRC, CRC_EXTRA included: the frame is well formed but for its length
    crc.accumulate(bytes([mavlink1.MAVLink_altitude_message.crc_extra]))
    forged = b"\xfe" + body + bytes([crc.crc & 0xFF, crc.crc >> 8])
    parser = PacketParser(datagrams=True)
    got = [p.raw for d in (*real, forged) for p in parser.feed(d)]
    assert got == real, "the real v1 packets pass, the 8-byte ALTITUDE does not"


def test_parser_resyncs_after_a_corrupt_frame_in_a_stream() -> None:
    maker = PacketMaker()
    good = [maker.highres_imu(i * 0.0025) for i in range(5)]
    corrupt = bytearray(good[1])
    corrupt[20] ^= 0xFF  # CRC now fails
    stream = good[0] + bytes(corrupt) + good[2] + good[3] + good[4]
    parser = PacketParser()
    got = [p.raw for p in parser.feed(stream)]
    assert got == [good[0], good[2], good[3], good[4]]
    assert parser.counts.bad_crc == 1


def test_sequence_tracker_counts_gaps_and_wraparound() -> None:
    t = SequenceTracker()
    for seq in [250, 251, 253, 254, 255, 0, 3, 2]:
        t.observe(seq)
    assert (t.received, t.lost, t.reordered) == (8, 3, 1)
    assert t.loss_pct == pytest.approx(100 * 3 / 11)


def test_sequence_tracker_a_sender_that_restarts_is_not_128_late_packets() -> None:
    t = SequenceTracker()
    for seq in [10, 11, 12, 200, 13, 14]:  # 200: one late/stray packet, then the stream goes on
        t.observe(seq)
    assert (t.received, t.lost, t.reordered, t.restarts) == (6, 0, 1, 0)
    for seq in [15, 16, 150, 151, 152, 154]:  # the sender restarted: its sequence goes on from 150
        t.observe(seq)
    assert (t.lost, t.reordered, t.restarts) == (1, 1, 1), "only 153 is lost; 150 was no late packet"
    t.resync()
    t.observe(7)
    assert t.lost == 1, "after resync the next packet starts the count afresh"


def test_duplicate_filter_window() -> None:
    f = DuplicateFilter(window_s=1.0)
    key = (1, 1, 5, 105, 123)
    assert f.is_new(key, 0.0)
    assert not f.is_new(key, 0.5)
    assert f.is_new(key, 2.0), "a key outside the window is new again"
    assert f.duplicates == 1


def test_a_copy_from_another_receiver_seconds_late_is_a_copy() -> None:
    """Receiver 2 hears the packet 5 s after receiver 1 (main's 2 s window: recorded twice); the
    same bytes from the same receiver after the 2 s window are new (a heartbeat that did not
    change, its seq come round)."""
    f = DuplicateFilter(window_s=2.0, copy_window_s=10.0)
    key = (1, 1, 5, 105, 123)
    assert f.is_new(key, 0.0, source_id=1)
    assert not f.is_new(key, 0.5, source_id=1)
    assert not f.is_new(key, 5.0, source_id=2), "another receiver's copy, 5 s late"
    assert f.is_new(key, 5.0, source_id=1), "the same receiver, past the window: the sender's own"
    assert not f.is_new(key, 14.0, source_id=2), "within 10 s of the last time it was new"
    assert f.is_new(key, 15.1, source_id=2), "older than copy_window_s"
    assert f.duplicates == 3


def test_udpin_receives_datagrams_and_counts_garbage() -> None:
    sink = Collector()
    src = open_source(parse_conn("udpin:127.0.0.1:0"), source_id=3, sink=sink)
    try:
        records = [raw for _, raw in pad_stream(0.5)]
        tx = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        for i, raw in enumerate(records):
            tx.sendto(raw, src.address)
            if i % 50 == 0:
                tx.sendto(b"\xfd\x20garbage-datagram", src.address)
        got = sink.wait(len(records))
        assert [p.raw for p in got] == records
        assert all(p.source_id == 3 for p in got)
        status = src.status()
        assert status["packets"] == len(records)
        assert status["bad_bytes"] >= 16 * (len(records) // 50), status
    finally:
        src.stop()


def test_udpin_counts_drops_when_the_sink_is_full() -> None:
    sink = Collector(capacity=10)
    src = open_source(parse_conn("udpin:127.0.0.1:0"), source_id=0, sink=sink)
    try:
        maker = PacketMaker()
        tx = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        for i in range(30):
            tx.sendto(maker.highres_imu(i * 0.01), src.address)
        deadline = time.monotonic() + 3
        while src.parser.counts.packets < 30 and time.monotonic() < deadline:
            time.sleep(0.01)
        assert (len(sink.packets), src.drops) == (10, 20)
    finally:
        src.stop()


def test_udpin_counts_the_datagrams_the_kernel_dropped() -> None:
    """A receive thread held up (its sink blocks) while a burst overflows the socket's buffer
    (shrunk to 4 kB for the test): every datagram is either read or counted as a kernel drop."""
    release = threading.Event()
    got: list = []

    def slow_sink(packets) -> bool:
        release.wait(10)
        got.extend(packets)
        return True

    src = open_source(parse_conn("udpin:127.0.0.1:0"), source_id=0, sink=slow_sink)
    try:
        assert src.status()["rcvbuf_bytes"] >= 8 * 1024 * 1024, "the big buffer was granted (root)"
        src.sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 4096)
        maker = PacketMaker()
        tx = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        for i in range(300):
            tx.sendto(maker.highres_imu(i * 0.01), src.address)
        release.set()
        time.sleep(0.5)
        for i in range(5):  # the count comes with the datagrams queued after the drops
            tx.sendto(maker.highres_imu(3.0 + i * 0.01), src.address)
        deadline = time.monotonic() + 5
        while src.parser.counts.packets + (src.kernel_drops or 0) < 305 and time.monotonic() < deadline:
            time.sleep(0.02)
        status = src.status()
        assert status["kernel_drops"] > 100, status
        assert status["packets"] + status["kernel_drops"] == 305 == len(got) + status["kernel_drops"], status
    finally:
        release.set()
        src.stop()


def test_udpout_sends_heartbeats_and_receives_replies() -> None:
    vehicle = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    vehicle.bind(("127.0.0.1", 0))
    vehicle.settimeout(3)
    sink = Collector()
    src = open_source(parse_conn(f"udpout:127.0.0.1:{vehicle.getsockname()[1]}"), source_id=0, sink=sink)
    try:
        data, gcs_address = vehicle.recvfrom(1000)
        hb = PacketParser().feed(data)
        assert hb and hb[0].msg_type == "HEARTBEAT" and hb[0].system_id == 255
        reply = PacketMaker().highres_imu(2.0)
        vehicle.sendto(reply, gcs_address)
        assert [p.raw for p in sink.wait(1)] == [reply]
    finally:
        src.stop()
        vehicle.close()


def test_tcp_client_and_tcpin_server_stream_split_packets() -> None:
    sink = Collector()
    server = open_source(parse_conn("tcpin:127.0.0.1:0"), source_id=1, sink=sink)
    try:
        records = [raw for _, raw in pad_stream(0.2)]
        stream = b"".join(records)
        with socket.create_connection(server.address) as c:
            for i in range(0, len(stream), 37):  # split across packet boundaries
                c.sendall(stream[i : i + 37])
            got = sink.wait(len(records))
        assert [p.raw for p in got] == records
    finally:
        server.stop()

    listener = socket.create_server(("127.0.0.1", 0))
    sink2 = Collector()
    client = open_source(parse_conn(f"tcp:127.0.0.1:{listener.getsockname()[1]}"), source_id=2, sink=sink2)
    try:
        listener.settimeout(3)
        conn, _ = listener.accept()
        with conn:
            conn.sendall(stream)
            got = sink2.wait(len(records))
            assert [p.raw for p in got] == records
    finally:
        client.stop()
        listener.close()


def test_serial_source_reads_a_real_pty() -> None:
    master, slave = os.openpty()
    path = os.ttyname(slave)
    sink = Collector()
    src = open_source(parse_conn(f"{path},115200"), source_id=4, sink=sink)
    try:
        records = [raw for _, raw in pad_stream(0.1)]
        for raw in records:
            os.write(master, raw)
        got = sink.wait(len(records))
        assert [p.raw for p in got] == records
    finally:
        src.stop()
        os.close(master)
        os.close(slave)


def test_serial_source_refuses_a_regular_file(tmp_path) -> None:
    f = tmp_path / "not-a-tty"
    f.write_bytes(b"")
    with pytest.raises(ValueError, match="not a serial port"):
        open_source(parse_conn(f"/dev/../{f},57600"), source_id=0, sink=Collector())


def test_link_quality_snapshot_and_forwarder() -> None:
    link = LinkQuality()
    for seq in (0, 1, 2, 5):
        link.observe(1, 1, seq, 40, 10.0)
    snap = link.snapshot(vehicle=(1, 1), now_s=10.5)
    assert (snap["packets"], snap["lost"], snap["last_packet_age_s"]) == (4, 2, 0.5)
    assert snap["loss_pct"] == pytest.approx(100 * 2 / 6, abs=1e-3)

    rx = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    rx.bind(("127.0.0.1", 0))
    rx.settimeout(2)
    fwd = Forwarder(f"udp:127.0.0.1:{rx.getsockname()[1]}")
    raw = PacketMaker().heartbeat()
    fwd.send(raw)
    assert rx.recvfrom(1000)[0] == raw
    fwd.close()
    rx.close()
    with pytest.raises(ValueError, match="expected udp:HOST:PORT"):
        Forwarder("tcp:1.2.3.4:5")


def test_senders_are_capped_and_the_vehicle_keeps_its_place() -> None:
    import json

    link = LinkQuality()
    for i in range(7_525):  # forged senders, one packet each; the vehicle starts after the first 100
        link.observe(2 + i // 250, i % 250, 0, 30, 1.0)
        if i >= 100:
            for k in range(2):
                link.observe(1, 1, (2 * i + k) & 0xFF, 60, 1.0)
    snap = link.snapshot(vehicle=(1, 1))
    assert len(snap["senders"]) == 32
    vehicle = [s for s in snap["senders"] if (s["system_id"], s["component_id"]) == (1, 1)]
    assert vehicle and vehicle[0]["received"] == 2 * (7_525 - 100) and vehicle[0]["lost"] == 0
    assert snap["others"]["packets"] + sum(s["received"] for s in snap["senders"]) == snap["packets"]
    assert snap["others"]["evicted"] == 7_525 - 31
    assert len(json.dumps(snap)) < 8_000, "the status a page polls stays small"


def _api_station(tmp_path, **settings):
    from stationkit import TOY, running_station

    from server.station import StationConfig

    config = StationConfig(
        sources=("udpin:127.0.0.1:0",), flights_dir=tmp_path / "flights", estimator_factory=TOY
    )
    return running_station(config, **settings)


def test_the_api_opens_no_terminal_and_no_file(tmp_path) -> None:
    import termios

    import httpx

    from server.security import NOT_A_SERIAL_PORT

    master, slave = os.openpty()
    before = termios.tcgetattr(slave)
    paths = [
        (f"serial:{os.ttyname(slave)}", os.ttyname(slave)),  # someone's terminal: raw mode would
        (f"{os.ttyname(slave)},115200", os.ttyname(slave)),  # hand us its keystrokes
        ("/dev/../etc/passwd", "/dev/../etc/passwd"),
        ("serial:/etc/shadow", "/etc/shadow"),
        ("serial:/etc", "/etc"),
        ("/dev/does-not-exist", "/dev/does-not-exist"),
        ("/dev/null", "/dev/null"),
        ("/dev/tty", "/dev/tty"),
        ("COM3,57600", "COM3"),
    ]
    hosts = [
        "udpin:0.0.0.0:0",  # all interfaces while the server listens on loopback
        "tcpin:0.0.0.0:0",
        "tcp:10.255.255.1:5760",  # a host nobody configured
        "udpout:192.0.2.1:14550",
    ]
    try:
        with _api_station(tmp_path) as gs:
            answers = [httpx.post(gs.url + "api/sources", json={"conn": c}) for c, _ in paths]
            assert [r.status_code for r in answers] == [422] * len(paths), "a path where a port was expected"
            assert [r.json()["detail"] for r in answers] == [
                NOT_A_SERIAL_PORT.format(path=path) for _, path in paths
            ], "one text, the path given echoed: it tells nothing about what exists"
            answers = [httpx.post(gs.url + "api/sources", json={"conn": c}) for c in hosts]
            assert [r.status_code for r in answers] == [403] * len(hosts)
            assert len({r.json()["detail"] for r in answers}) == 1, "one text"
            assert len(gs.station.sources) == 1
        assert termios.tcgetattr(slave) == before, "the terminal was not touched"
    finally:
        os.close(master)
        os.close(slave)


def test_the_api_opens_configured_hosts_own_listeners_and_no_more_than_the_cap(tmp_path) -> None:
    import httpx

    listener = socket.create_server(("127.0.0.1", 0))
    try:
        with _api_station(tmp_path, source_hosts=("127.0.0.1",), max_sources=4) as gs:

            def post(conn: str) -> httpx.Response:
                return httpx.post(gs.url + "api/sources", json={"conn": conn})

            assert post(f"tcp:127.0.0.1:{listener.getsockname()[1]}").status_code == 201, (
                "--allow-source-host"
            )
            assert post("udpin:127.0.0.1:0").status_code == 201, "a listener on the server's own address"
            assert post("tcpin:localhost:0").status_code == 201
            r = post("udpin:127.0.0.1:0")
            assert r.status_code == 403 and "at most 4 sources" in r.json()["detail"]
            assert len(gs.station.sources) == 4
    finally:
        listener.close()


def test_serial_port_check_follows_the_tty_driver() -> None:
    from server.security import is_serial_port

    master, slave = os.openpty()
    try:
        assert is_serial_port(os.ttyname(slave)) is None, "a pty is nobody's serial port"
    finally:
        os.close(master)
        os.close(slave)
    assert is_serial_port("/dev/../etc/passwd") is None and is_serial_port("/dev/tty") is None
    real = [p.parent.name for p in Path("/sys/class/tty").glob("*/device")]
    for name in real[:3]:
        assert is_serial_port(f"/dev/{name}") == f"/dev/{name}"
