"""The station's own defences (issue 14, part 2): what it opens to the network, stalled clients,
a hung estimator worker."""

from __future__ import annotations

import os
import socket
import time

from mavtools import write_tlog
from stationkit import TOY, FrameReader, running_station, send_tlog, stuck_websocket, wait_until, ws_url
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


def test_viser_binds_loopback_when_the_page_binds_every_address(tmp_path) -> None:
    config = StationConfig(sources=("udpin:127.0.0.1:0",), flights_dir=tmp_path / "flights")
    with running_station(config, host="0.0.0.0", viser=True) as gs:
        assert listening_addresses(gs.port) == {"0.0.0.0"}
        assert listening_addresses(gs.settings.viser_port) == {"127.0.0.1"}, "viser has no token"
    with running_station(config, host="0.0.0.0", viser=True, viser_host="0.0.0.0") as gs:
        assert listening_addresses(gs.settings.viser_port) == {"0.0.0.0"}


def test_a_stalled_websocket_client_is_dropped_after_the_send_timeout(tmp_path) -> None:
    """A client that never reads: dropped within the 2 s send timeout (+ the time its 64 KiB send
    buffer takes to fill), counted; before, the kernel's autotuned buffers took frames in for ~44 s
    until uvicorn's own ping timeout, uncounted."""
    tlog = tmp_path / "send.tlog"
    write_tlog(tlog, boost_stream(20.0))
    config = StationConfig(
        sources=("udpin:127.0.0.1:0",), flights_dir=tmp_path / "flights", estimator_factory=TOY
    )
    with running_station(config) as gs:
        hub = gs.app.state.hub
        assert hub.send_timeout_s == 2.0
        sender = send_tlog(tlog, gs.station.sources[1].address[1], speed=1.0)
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
        sender.kill()
        sender.wait()
    print(f"stalled client dropped after {dropped_after_s:.1f} s")
    assert dropped_after_s < 10.0, f"dropped after {dropped_after_s:.1f} s"  # measured 5.8 s; main: ~44 s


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
