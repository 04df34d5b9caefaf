"""The station's own defences (issue 14, part 2): what it opens to the network, stalled clients,
a hung estimator worker."""

from __future__ import annotations

import contextlib
import os
import socket
import time

from mavtools import write_tlog
from stationkit import (
    TOY,
    FrameReader,
    SlowReader,
    running_station,
    send_tlog,
    stuck_websocket,
    wait_until,
    ws_url,
)
from test_station_live import boost_stream

from server.station import StationConfig


def listening_addresses(port: int) -> set[str]:
    """Local addresses of the TCP sockets listening on ``port`` (from /proc/net/tcp, IPv4)."""
    found = set()
    with open("/proc/net/tcp") as f:
        next(f)
        for line in f:
            local, _remote, state = line.split()[1:4]
            addr, p = local.split(":")
            if state == "0A" and int(p, 16) == port:
                found.add(socket.inet_ntoa(bytes.fromhex(addr)[::-1]))
    return found


@contextlib.contextmanager
def sending_a_boost(tmp_path, seconds: float):
    """A live station (the toy estimator) on loopback, a boost of ``seconds`` sent to its UDP source
    at its own pace meanwhile."""
    tlog = tmp_path / "send.tlog"
    write_tlog(tlog, boost_stream(seconds))
    config = StationConfig(
        sources=("udpin:127.0.0.1:0",), flights_dir=tmp_path / "flights", estimator_factory=TOY
    )
    with running_station(config) as gs:
        sender = send_tlog(tlog, gs.station.sources[1].address[1], speed=1.0)
        try:
            yield gs
        finally:
            sender.kill()
            sender.wait()


def test_viser_binds_loopback_when_the_page_binds_every_address(tmp_path) -> None:
    config = StationConfig(sources=("udpin:127.0.0.1:0",), flights_dir=tmp_path / "flights")
    with running_station(config, host="0.0.0.0", viser=True) as gs:
        assert listening_addresses(gs.port) == {"0.0.0.0"}
        assert listening_addresses(gs.settings.viser_port) == {"127.0.0.1"}, "the 3D view stays local"
        assert listening_addresses(gs.viser_server.get_port()) == {"127.0.0.1"}
    with running_station(config, host="0.0.0.0", viser=True, viser_host="0.0.0.0") as gs:
        assert listening_addresses(gs.settings.viser_port) == {"0.0.0.0"}, "its gate (test_viser_gate)"
        assert listening_addresses(gs.viser_server.get_port()) == {"127.0.0.1"}, "viser itself never"


def test_a_stalled_websocket_client_is_dropped_after_the_send_timeout(tmp_path) -> None:
    """A client that never reads: dropped within the 2 s send timeout (+ the time its 64 KiB send
    buffer takes to fill), counted; before, the kernel's autotuned buffers took frames in for ~44 s
    until uvicorn's own ping timeout, uncounted."""
    with sending_a_boost(tmp_path, 20.0) as gs:
        hub = gs.app.state.hub
        assert hub.send_timeout_s == 2.0
        reader = FrameReader(ws_url(gs))  # a client that reads goes on
        stuck = stuck_websocket("127.0.0.1", gs.port)
        wait_until(lambda: hub.clients == 2, what="2 clients")
        t0 = time.monotonic()
        wait_until(lambda: hub.dropped_clients == 1, timeout_s=15.0, what="the stalled client dropped")
        dropped_after_s = time.monotonic() - t0
        wait_until(lambda: hub.clients == 1, timeout_s=3.0, what="the stalled client gone")
        n = len(reader.states())
        time.sleep(0.5)
        assert len(reader.states()) > n, "the reading client still gets states"
        reader.close()
        stuck.close()
    print(f"stalled client dropped after {dropped_after_s:.1f} s")
    assert dropped_after_s < 10.0, f"dropped after {dropped_after_s:.1f} s"  # measured 5.8 s; main: ~44 s


def test_an_acknowledging_client_that_stalls_is_dropped_2_s_after_it_stops_reading(tmp_path) -> None:
    """A client that acknowledges (``?ack=1``, as the page does) and then never reads, with the
    kernel's autotuned receive buffer (megabytes: it would absorb frames for many seconds): dropped
    and counted ~2 s after its first unacknowledged frame. Clients that read go on — one that
    acknowledges every frame, one that acknowledges only every second (slow, never 2 s without
    progress: decimated by its window, not dropped), one that never acknowledges (the old contract)."""
    from server.hub import ACK_WINDOW_FRAMES

    with sending_a_boost(tmp_path, 25.0) as gs:
        hub = gs.app.state.hub
        url = ws_url(gs)
        page_like = FrameReader(url, ack_every_s=0.0)
        slow = FrameReader(url, ack_every_s=1.0)
        legacy = FrameReader(url)
        wait_until(lambda: len(page_like.states()) > 10, what="states flowing")
        stuck = stuck_websocket("127.0.0.1", gs.port, "/ws/telemetry?ack=1", rcvbuf=None)
        wait_until(lambda: hub.clients == 4, what="4 clients")
        t0 = time.monotonic()
        wait_until(lambda: hub.dropped_clients >= 1, timeout_s=15.0, what="the stalled client dropped")
        dropped_after_s = time.monotonic() - t0
        wait_until(lambda: hub.clients == 3, timeout_s=3.0, what="the stalled client gone")
        counts = [len(r.states()) for r in (page_like, slow, legacy)]
        time.sleep(3.0)  # more than the timeout: the slow acknowledger must not be dropped
        status = hub.status()
        grew = [len(r.states()) - n for r, n in zip((page_like, slow, legacy), counts, strict=True)]
        for r in (page_like, slow, legacy):
            r.close()
        stuck.close()
    print(f"stalled acknowledging client dropped after {dropped_after_s:.2f} s; states in 3 s after: {grew}")
    assert hub.dropped_clients == 1, "only the stalled client is dropped"
    assert all(g > 0 for g in grew), f"clients that read still get states: {grew}"
    assert status["acking_clients"] == 2 and status["acks"] > 0, status
    assert grew[1] <= 3 * ACK_WINDOW_FRAMES + 3, f"the slow client is held to its window: {grew[1]}"
    # 2 s is the rule; the machine's pauses (1-2 s, docs) may add to it. main: the kernel's buffers
    # took frames in for far longer (a 4 KiB buffer: 4.4-5.8 s; the autotuned one here: > 15 s).
    assert 1.5 <= dropped_after_s < 4.5, f"dropped after {dropped_after_s:.2f} s"


def test_a_pause_of_the_server_itself_drops_no_acknowledging_client(tmp_path) -> None:
    """The server's event loop held for 3 s (as when the host pauses the machine, which these VMs'
    host does for 1-2 s every ~10 s): clients that acknowledged everything they got are not stalls
    — none is dropped, and they get states after it. Without the hub's awake clock, 3 s past every
    deadline on waking: each dropped."""
    with sending_a_boost(tmp_path, 20.0) as gs:
        hub = gs.app.state.hub
        readers = [FrameReader(ws_url(gs), ack_every_s=0.0) for _ in range(3)]
        wait_until(lambda: all(len(r.states()) > 20 for r in readers), what="states flowing")
        loop = hub._loop

        def freeze() -> None:  # once a frame is out and not yet acknowledged: 3 s of nothing
            if any(c.unacked() for c in hub._clients.values()):
                time.sleep(3.0)
            else:
                loop.call_soon(freeze)

        for _ in range(2):
            loop.call_soon_threadsafe(freeze)
            time.sleep(3.5)
        counts = [len(r.states()) for r in readers]
        time.sleep(1.0)
        grew = [len(r.states()) - n for r, n in zip(readers, counts, strict=True)]
        dropped = hub.dropped_clients
        for r in readers:
            r.close()
    assert dropped == 0, f"{dropped} clients dropped for the server's own pause"
    assert all(g > 0 for g in grew), grew


def test_an_acknowledging_client_on_a_slow_link_takes_a_big_frame_without_being_dropped(tmp_path) -> None:
    """A client reading at 48 kB/s (slower than the frame in 2 s, faster than the slowest link the
    hub allows for, 32 kB/s) greeted with a 160 kB frame: it takes 3.3 s to arrive whole and be
    acknowledged — not a stall (the frame's time on a slow link is added to the timeout); it then
    gets states (without that allowance: dropped after 2 s, then again at each reconnect)."""
    with sending_a_boost(tmp_path, 20.0) as gs:
        hub = gs.app.state.hub
        hub.greet("history", lambda: {"type": "history", "source": "live", "time_s": [0.5] * 40_000})
        slow = SlowReader("127.0.0.1", gs.port, bytes_per_s=48_000)
        wait_until(lambda: any('"history"' in f for f in slow.frames), timeout_s=20, what="the big frame")
        wait_until(lambda: any('"state"' in f for f in slow.frames), timeout_s=10, what="states after it")
        assert hub.dropped_clients == 0 and not slow.closed
        slow.close()
    history = next(f for f in slow.frames if '"history"' in f)
    assert len(history) > 150_000, len(history)  # 3.3 s at 48 kB/s


def test_a_csv_export_is_computed_once_per_revision_off_the_live_path(tmp_path) -> None:
    """4 parallel downloads of one flight's CSV: one computation, in the export process, the
    others wait for it; a 5th is served from disk; the file growing is a new revision."""
    import concurrent.futures as cf

    import httpx

    tlog = tmp_path / "pad.tlog"
    write_tlog(tlog, boost_stream(6.0))
    config = StationConfig(
        sources=("udpin:127.0.0.1:0",), flights_dir=tmp_path / "flights", estimator_factory=TOY
    )
    with running_station(config) as gs:
        c = httpx.Client(base_url=gs.url, timeout=120)
        row = c.post("/api/flights?name=pad.tlog", content=tlog.read_bytes()).json()
        jobs = gs.app.state.exports
        with cf.ThreadPoolExecutor(4) as pool:
            answers = list(pool.map(lambda _: c.get(row["urls"]["csv"]), range(4)))
        assert [a.status_code for a in answers] == [200] * 4, answers[0].text
        assert len({a.content for a in answers}) == 1 and answers[0].text.startswith("time_s,")
        assert jobs.computed == 1, "concurrent requests wait for the one computation"
        assert c.get(row["urls"]["csv"]).content == answers[0].content and jobs.computed == 1
        stored = tmp_path / "flights" / row["file"]
        with open(stored, "ab") as f:  # the flight grew (a recording): a new revision
            f.write(tlog.read_bytes()[:2000])
        assert c.get(row["urls"]["csv"]).status_code == 200 and jobs.computed == 2
        exports = sorted(p.name for p in (tmp_path / "flights" / "exports").iterdir())
        assert len([n for n in exports if n.endswith(".csv")]) == 1, exports
        assert c.get(row["urls"]["kml"]).status_code == 200 and jobs.computed == 3
        pids = {p.pid for p in jobs._executor()._processes.values()}
        assert pids and os.getpid() not in pids, "computed in the export process"
