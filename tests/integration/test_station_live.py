"""The live ground station on loopback: a sender process → UDP → recording, websocket, API.

These tests run the real receive threads, dispatcher, recorder, worker process (with the small
deterministic estimator of toy_estimator.py, which makes stale or lost samples visible), uvicorn
and websocket clients. The real estimator's phase sequence is checked in test_station_flight.py.
"""

from __future__ import annotations

import json
import socket
import threading
import time

import httpx
import pytest
from mavtools import PacketMaker, pad_stream, read_tlog_raw, write_tlog
from stationkit import (
    TOY,
    FrameReader,
    reader_process,
    running_station,
    send_tlog,
    stuck_websocket,
    typical_rate_hz,
    wait_until,
    ws_url,
)

from server.station import StationConfig


def live_config(tmp_path, *sources, **kwargs) -> StationConfig:
    return StationConfig(
        sources=sources or ("udpin:127.0.0.1:0",),
        flights_dir=tmp_path / "flights",
        estimator_factory=TOY,
        **kwargs,
    )


def boost_stream(duration_s: float, *, imu_hz: float = 400.0):
    """Pad for 1 s, then accelerating up at 3 g: the toy estimator's altitude grows."""
    maker = PacketMaker()
    n = int(duration_s * imu_hz)
    for i in range(n):
        t = i / imu_hz
        up = 3 * 9.80665 if t > 1.0 else 0.0
        yield t, maker.highres_imu(t, accel=(0.0, 0.0, -9.80665 - up))
        if i % 8 == 0:
            yield t, maker.scaled_pressure(t)
        if i % 40 == 0:
            yield t, maker.gps_raw_int(t)
        if i % 400 == 0:
            yield t, maker.radio_status(rssi=180)


def toy_altitudes(tlog) -> dict[float, float]:
    """The toy estimator's altitude at each IMU time of ``tlog``, run straight through it."""
    from toy_estimator import ToyEstimator

    from replay.mavio.decode import read_sensor_log

    est, out = ToyEstimator(), {}
    for sample in read_sensor_log(tlog).samples():
        state = est.step(sample)
        if state is not None:
            out[state.time_s] = -float(state.pos_ned_m[2])
    return out


@pytest.mark.parametrize("speed", [10.0, 1.0])
def test_udp_flight_is_recorded_byte_identical_and_streamed(tmp_path, speed) -> None:
    duration = 8.0 if speed == 10.0 else 1.5  # 10×: 0.8 s of sending; real time: a 1.5 s cut
    tlog = tmp_path / "send.tlog"
    n = write_tlog(tlog, boost_stream(duration))
    sent = [raw for _, raw in read_tlog_raw(tlog)]
    with running_station(live_config(tmp_path)) as gs:
        port = gs.station.sources[1].address[1]
        reader = FrameReader(ws_url(gs))
        sender = send_tlog(tlog, port, speed=speed)
        assert sender.wait(30) == 0
        last_t = (int(duration * 400) - 1) / 400
        final = reader.wait_for(lambda f: f["type"] == "state" and f["time_s"] >= last_t - 1e-9)
        status = httpx.get(gs.url + "api/status").json()
        recording = gs.station.recorder.path
        reader.close()
    back = [raw for _, raw in read_tlog_raw(recording)]
    assert len(back) == n and back == sent, f"recorded {len(back)} of {n} packets; must be byte-identical"
    states = reader.states()
    assert len(states) >= 10 and final["phase"] == "boost" and final["altitude_m"] > 3
    assert status["mode"] == "live" and status["vehicle"]["system_id"] == 1
    assert status["link"]["packets"] == n and status["link"]["loss_pct"] == 0.0
    assert status["link"]["rssi"] == 180
    assert final["gps"]["satellites"] == 12 and final["link"]["packets"] > 0
    # the newest sample's wall-clock age when its frame was built: small, but a pause of the whole
    # VM by its host (a second or two, docs/pitfalls.md) falls between receiving and building
    assert 0 <= final["sample_age_s"] < 3.0


def test_garbage_and_loss_are_counted_and_the_estimate_goes_on(tmp_path) -> None:
    tlog = tmp_path / "send.tlog"
    n = write_tlog(tlog, boost_stream(10.0))
    with running_station(live_config(tmp_path)) as gs:
        port = gs.station.sources[1].address[1]
        reader = FrameReader(ws_url(gs))
        slow = FrameReader(ws_url(gs, "rate_hz=10"))  # a client asking for 10 frames/s
        sender = send_tlog(tlog, port, speed=10.0, loss=0.2, garbage=0.05)
        out, _ = sender.communicate(timeout=30)
        stats = dict(kv.split("=") for kv in out.split())
        reader.wait_for(lambda f: f["type"] == "state" and f["time_s"] > 9.9)
        slow.close()
        times = slow.state_times()
        slow_rate = typical_rate_hz(times)
        assert 4 <= slow_rate <= 11, f"rate_hz=10 client got {slow_rate:.1f} state frames/s"
        wait_until(lambda: gs.station.status()["link"]["packets"] >= int(stats["sent"]), what="all packets")
        status = httpx.get(gs.url + "api/status").json()
        reader.close()
    link = status["link"]
    assert link["packets"] == int(stats["sent"]), (link, stats)
    assert link["lost"] == pytest.approx(int(stats["dropped"]), abs=3), "sequence gaps count the lost packets"
    assert 15 < link["loss_pct"] < 25, link
    assert status["sources"][0]["bad_bytes"] > 0 and int(stats["garbage"]) > 100
    assert status["worker"]["alive"] and status["phase"] == "boost"
    assert n > int(stats["sent"])


def test_two_receivers_hearing_one_rocket_are_deduplicated_and_forwarded(tmp_path) -> None:
    relay = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    relay.bind(("127.0.0.1", 0))
    relay.settimeout(0.5)
    config = live_config(
        tmp_path, "udpin:127.0.0.1:0", "udpin:127.0.0.1:0", forward=f"udp:127.0.0.1:{relay.getsockname()[1]}"
    )
    packets = [raw for _, raw in pad_stream(0.5)]
    other = PacketMaker(system_id=42, component_id=7)
    extra = [other.heartbeat(), other.gps_raw_int(1.0)]
    with running_station(config) as gs:
        ports = [gs.station.sources[i].address[1] for i in (1, 2)]
        tx = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        for raw in packets + extra:
            for port in ports:
                tx.sendto(raw, ("127.0.0.1", port))
            time.sleep(0.0002)
        wait_until(lambda: gs.station.dispatched == len(packets) + len(extra), what="dispatch")
        wait_until(lambda: gs.station.recorder.packets == len(packets) + len(extra), what="recording")
        status = httpx.get(gs.url + "api/status").json()
        recording = gs.station.recorder.path
        relayed = []
        try:
            while True:
                relayed.append(relay.recvfrom(1000)[0])
        except TimeoutError:
            pass
    assert [raw for _, raw in read_tlog_raw(recording)] == packets + extra, "each packet recorded once"
    assert status["link"]["duplicates"] == len(packets) + len(extra)
    assert relayed == packets + extra, "--out relays every packet unchanged, once"
    assert status["vehicle"]["system_id"] == 1
    assert {"system_id": 42, "component_id": 7, "messages": 2} in status["vehicle"]["others"]


def test_twenty_clients_one_never_reading_the_others_keep_their_rate(tmp_path) -> None:
    tlog = tmp_path / "send.tlog"
    write_tlog(tlog, boost_stream(4.0))
    with running_station(live_config(tmp_path), ws_send_timeout_s=1.0) as gs:
        port = gs.station.sources[1].address[1]
        hub = gs.app.state.hub
        stuck = stuck_websocket("127.0.0.1", gs.port)
        readers = reader_process(ws_url(gs), 19, 2.0)  # 19 clients in another process, like browsers
        for _ in range(19):
            assert readers.stdout.readline().strip() == "connected"
        wait_until(lambda: hub.clients == 20, what="20 clients")
        sender = send_tlog(tlog, port, speed=1.0)
        time.sleep(1.0)
        published0, t0 = hub.published, time.monotonic()
        time.sleep(2.0)
        publish_rate = (hub.published - published0) / (time.monotonic() - t0)
        assert sender.wait(30) == 0
        out, _ = readers.communicate(timeout=30)
        ingest = gs.station.status()
        hub_status = hub.status()
        stuck.close()
    rates = sorted(typical_rate_hz(t) for t in json.loads(out))
    expected = min(60.0, publish_rate)
    assert len(rates) == 19 and rates[0] >= 0.7 * expected, (
        f"slowest clients {rates[:3]} frames/s; station published {publish_rate:.0f}/s (cap 60 per client)"
    )
    assert rates[-1] <= 62, f"the per-client cap is 60 Hz: {rates[-1]:.1f}"
    # The stuck client holds one latest-value slot per frame type, nothing more; it is dropped when its
    # socket buffers are full and a send times out (test_a_client_whose_socket_is_full_is_dropped...).
    assert hub_status["dropped_clients"] <= 1, hub_status
    assert ingest["sources"][0]["drops"] == 0 and ingest["link"]["lost"] == 0


def test_worker_killed_mid_flight_restarts_and_recording_never_stops(tmp_path) -> None:
    tlog = tmp_path / "send.tlog"
    n = write_tlog(tlog, boost_stream(4.0))
    with running_station(live_config(tmp_path)) as gs:
        port = gs.station.sources[1].address[1]
        reader = FrameReader(ws_url(gs))
        sender = send_tlog(tlog, port, speed=2.0)
        reader.wait_for(lambda f: f["type"] == "state" and f["time_s"] > 0.5)
        pid = gs.station.worker.pid
        gs.station.worker.kill_for_test()
        assert sender.wait(30) == 0
        final = reader.wait_for(lambda f: f["type"] == "state" and f["time_s"] >= 3.99, timeout_s=30)
        status = gs.station.status()
        recording = gs.station.recorder.path
        reader.close()
    assert status["worker"]["restarts"] == 1 and status["worker"]["pid"] != pid
    assert len(read_tlog_raw(recording)) == n
    from toy_estimator import ToyEstimator

    from replay.mavio.decode import read_sensor_log

    est = ToyEstimator()
    for s in read_sensor_log(tlog).samples():
        state = est.step(s) or None
    assert final["altitude_m"] == pytest.approx(-state.pos_ned_m[2], abs=1e-3), "caught up exactly"


def test_a_second_receiver_seconds_behind_is_still_deduplicated(tmp_path) -> None:
    """Receiver B hears every packet 2.5 s after receiver A (a relay over a slow link; or the
    machine paused between two copies): each recorded once (main's 2 s window: every one twice)."""
    config = live_config(tmp_path, "udpin:127.0.0.1:0", "udpin:127.0.0.1:0")
    packets = [raw for _, raw in pad_stream(0.5)]
    with running_station(config) as gs:
        a, b = (gs.station.sources[i].address[1] for i in (1, 2))
        tx = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        for raw in packets:
            tx.sendto(raw, ("127.0.0.1", a))
        wait_until(lambda: gs.station.dispatched == len(packets), what="A's packets")
        time.sleep(2.5)
        for raw in packets:
            tx.sendto(raw, ("127.0.0.1", b))
            time.sleep(0.0002)
        dedup = gs.station.ingest.dedup
        wait_until(lambda: dedup.duplicates + gs.station.dispatched >= 2 * len(packets), what="B's copies")
        recording = gs.station.recorder.path
        dispatched = gs.station.dispatched
    assert dispatched == len(packets)
    assert [raw for _, raw in read_tlog_raw(recording)] == packets, "each packet recorded once"


def test_sources_api_connects_and_disconnects(tmp_path) -> None:
    with running_station(live_config(tmp_path)) as gs:
        c = httpx.Client(base_url=gs.url)
        r = c.post("/api/sources", json={"conn": "udpin:127.0.0.1:0"})
        assert r.status_code == 201 and r.json()["kind"] == "udpin"
        new_id = r.json()["id"]
        assert [s["id"] for s in c.get("/api/sources").json()["sources"]] == [1, new_id]
        r = c.post("/api/sources", json={"conn": "bogus"})
        assert r.status_code == 400 and "not a connection string" in r.json()["detail"]
        assert c.delete(f"/api/sources/{new_id}").status_code == 204
        assert c.delete(f"/api/sources/{new_id}").status_code == 404
        r = c.post("/api/replay/play")
        assert r.status_code == 409 and "live" in r.json()["detail"]
    from server.library import FlightLibrary

    assert not list((tmp_path / "flights").glob("*.tlog")), "a session that heard nothing leaves no file"
    assert FlightLibrary(tmp_path / "flights").list() == []


def test_websocket_origin_is_checked(tmp_path) -> None:
    from websockets.exceptions import InvalidStatus

    with running_station(live_config(tmp_path)) as gs:
        ok = FrameReader(ws_url(gs), origin=f"http://127.0.0.1:{gs.port}")
        ok.close()
        with pytest.raises(InvalidStatus):
            FrameReader(ws_url(gs), origin="http://evil.example")


def test_bound_beyond_loopback_control_needs_the_token(tmp_path) -> None:
    with running_station(live_config(tmp_path), host="0.0.0.0") as gs:
        token = gs.token
        assert token and len(token) >= 20
        url = f"http://127.0.0.1:{gs.port}"
        assert httpx.get(url + "/api/status").json()["token_required"] is True
        r = httpx.post(url + "/api/sources", json={"conn": "udpin:127.0.0.1:0"})
        assert r.status_code == 401 and "token" in r.json()["detail"]
        r = httpx.post(url + "/api/flights?name=x.tlog", content=b"x")
        assert r.status_code == 401
        r = httpx.post(
            url + "/api/sources", json={"conn": "udpin:127.0.0.1:0"}, headers={"X-Apogee-Token": token}
        )
        assert r.status_code == 201
        r = httpx.post(
            url + "/api/sources", json={"conn": "udpin:127.0.0.1:0"}, headers={"Authorization": "Bearer nope"}
        )
        assert r.status_code == 401
        with httpx.Client(base_url=url) as browser:  # the page opened with ?token= keeps it in a cookie
            assert browser.get(f"/?token={token}").status_code == 200
            assert browser.post("/api/sources", json={"conn": "udpin:127.0.0.1:0"}).status_code == 201


def test_policy_loopback_needs_no_token() -> None:
    from server.settings import Settings, is_loopback_host, origin_allowed, token_needed

    assert not token_needed("127.0.0.1") and not token_needed("127.0.0.2") and not token_needed("::1")
    assert not token_needed("localhost")
    assert token_needed("0.0.0.0") and token_needed("192.168.1.5") and token_needed("groundstation.local")
    assert Settings.for_bind("127.0.0.1", 8000).token is None
    assert is_loopback_host("[::1]")
    assert origin_allowed(None, "x:1") and origin_allowed("http://a:8000", "a:8000")
    assert not origin_allowed("http://a:8001", "a:8000") and not origin_allowed("null", "a:8000")


def test_uploads_are_limited_sanitised_and_checked(tmp_path) -> None:
    good = tmp_path / "good.tlog"
    write_tlog(good, pad_stream(0.2))
    with running_station(live_config(tmp_path), upload_limit_bytes=50_000) as gs:
        c = httpx.Client(base_url=gs.url)
        r = c.post("/api/flights", files={"file": ("../../../../etc/evil.tlog", good.read_bytes())})
        assert r.status_code == 201, r.text
        row = r.json()
        assert row["status"] == "uploaded" and row["file"].startswith("uploads/") and "/.." not in row["file"]
        assert row["file"].endswith("_evil.tlog") and row["packets"] == 93
        assert c.get(row["urls"]["tlog"]).content == good.read_bytes()
        r = c.post("/api/flights?name=big.tlog", content=b"\0" * 60_000)
        assert r.status_code == 413
        r = c.post("/api/flights?name=..%2F..%2Fpasswd", content=good.read_bytes())
        assert r.status_code == 400 and ".tlog" in r.json()["detail"]
        r = c.post("/api/flights?name=junk.tlog", content=b"this is not mavlink" * 10)
        assert r.status_code == 422
        streamed = (chunk for chunk in [b"\0" * 30_000, b"\0" * 30_000])  # no Content-Length
        r = c.post("/api/flights?name=chunked.tlog", content=streamed)
        assert r.status_code == 413
        listed = c.get("/api/flights").json()["flights"]
        assert {f["status"] for f in listed} == {"uploaded", "recording"}
        assert not list((tmp_path / "flights" / "uploads").glob("*.part"))
        kml = c.get(row["urls"]["kml"])
        assert kml.status_code == 200 and "<LineString>" in kml.text
        assert c.get("/api/flights/999/tlog").status_code == 404
        assert c.get("/api/flights/99999999999999999999/tlog").status_code == 404  # past SQLite's 64 bits


def test_concurrent_status_requests_do_not_disturb_ingest(tmp_path) -> None:
    tlog = tmp_path / "send.tlog"
    n = write_tlog(tlog, boost_stream(4.0))
    with running_station(live_config(tmp_path)) as gs:
        port = gs.station.sources[1].address[1]
        stop = threading.Event()

        def hammer():
            with httpx.Client(base_url=gs.url) as c:
                while not stop.is_set():
                    c.get("/api/status")

        threads = [threading.Thread(target=hammer) for _ in range(3)]
        for t in threads:
            t.start()
        sender = send_tlog(tlog, port, speed=4.0)
        assert sender.wait(30) == 0
        stop.set()
        for t in threads:
            t.join()
        wait_until(lambda: gs.station.recorder.packets == n, what="all recorded")
        assert gs.station.status()["link"]["lost"] == 0


def test_a_client_whose_socket_is_full_is_dropped_and_the_others_go_on(tmp_path) -> None:
    with running_station(live_config(tmp_path), ws_send_timeout_s=0.5) as gs:
        hub = gs.app.state.hub
        stuck = stuck_websocket("127.0.0.1", gs.port)
        reader = FrameReader(ws_url(gs))
        wait_until(lambda: hub.clients == 2, what="2 clients")
        big = "x" * 2_000_000  # a few of these fill any socket buffer
        deadline = time.monotonic() + 15
        i = 0
        while hub.status()["dropped_clients"] == 0 and time.monotonic() < deadline:
            hub.publish({"type": "events", "events": {"i": i, "pad": big}})
            i += 1
            time.sleep(0.05)
        dropped = hub.status()["dropped_clients"]
        wait_until(lambda: any(f["type"] == "events" and f["events"]["i"] == i - 1 for _, f in reader.frames))
        reader.close()
        stuck.close()
    assert dropped == 1, f"after {i} 2 MB frames the stuck client should have been dropped"
    assert hub.clients == 0


def test_state_frames_are_built_only_for_what_a_client_is_sent(tmp_path) -> None:
    """publish_lazy: 300 states at 300 Hz to one 20 Hz client build about 20 frames a second, not
    300; the newest always gets through; a builder that fails is counted and skipped."""
    with running_station(live_config(tmp_path)) as gs:
        hub = gs.app.state.hub
        reader = FrameReader(ws_url(gs, "rate_hz=20"))
        wait_until(lambda: hub.clients == 1, what="1 client")
        built: list[int] = []

        def frame(i: int) -> dict:
            built.append(i)
            return {"type": "state", "time_s": 1000.0 + i, "i": i}

        def broken() -> dict:
            return {"type": "state", "time_s": float("nan")}  # NaN: no JSON for it

        t0 = time.monotonic()
        for i in range(300):
            hub.publish_lazy("state", lambda i=i: frame(i))
            time.sleep(max(0.0, t0 + (i + 1) / 300 - time.monotonic()))
        span = time.monotonic() - t0
        newest = reader.wait_for(lambda f: f.get("i") == 299, timeout_s=5)
        n_built = len(built)
        hub.publish_lazy("state", broken)  # alone for 0.3 s: the client's sender takes it
        time.sleep(0.3)
        hub.publish_lazy("state", lambda: frame(300))
        reader.wait_for(lambda f: f.get("i") == 300, timeout_s=5)
        reader.close()
        status = hub.status()
    received = [f["i"] for f in reader.states() if "i" in f]
    assert newest["time_s"] == 1299.0
    assert received == sorted(received) and len(set(received)) == len(received), "newest wins, in order"
    assert sorted(built) == received, "a frame is built once, and only when it is sent"
    assert n_built <= 20 * span + 3, f"{n_built} frames built in {span:.2f} s for a 20 Hz client"
    rate = typical_rate_hz(reader.state_times())
    assert rate >= 10, f"{n_built} frames in {span:.2f} s, typically {rate:.1f} a second, for a 20 Hz client"
    assert status["bad_frames"] == 1, "the NaN frame was counted and skipped; the next one was sent"


def test_a_tcp_source_added_through_the_api_is_recorded(tmp_path) -> None:
    packets = [raw for _, raw in pad_stream(1.0)]
    with running_station(live_config(tmp_path)) as gs:
        r = httpx.post(gs.url + "api/sources", json={"conn": "tcpin:127.0.0.1:0"})
        assert r.status_code == 201
        tcp = gs.station.sources[r.json()["id"]]
        with socket.create_connection(tcp.address) as conn:
            stream = b"".join(packets)
            for i in range(0, len(stream), 1000):  # split across packet boundaries, as a serial radio does
                conn.sendall(stream[i : i + 1000])
            wait_until(lambda: gs.station.recorder.packets == len(packets), what="TCP packets recorded")
        sources = httpx.get(gs.url + "api/sources").json()["sources"]
        recording = gs.station.recorder.path
    assert [raw for _, raw in read_tlog_raw(recording)] == packets
    assert {s["kind"] for s in sources} == {"udpin", "tcpin"}


def test_a_client_connecting_late_gets_the_flight_so_far_first(tmp_path) -> None:
    """Live: a page opened (or reloaded) after the boost is sent the whole flight, not one dot."""
    tlog = tmp_path / "send.tlog"
    write_tlog(tlog, boost_stream(4.0))
    with running_station(live_config(tmp_path)) as gs:
        port = gs.station.sources[1].address[1]
        early = FrameReader(ws_url(gs))
        assert send_tlog(tlog, port, speed=1.0).wait(30) == 0
        early.wait_for(lambda f: f["type"] == "state" and f["time_s"] > 3.99)
        late = FrameReader(ws_url(gs))
        history = late.wait_for(lambda f: f["type"] == "history", timeout_s=5)
        kinds = [f["type"] for _, f in late.frames]
        early.close()
        late.close()
    assert history["source"] == "live" and "state" not in kinds[: kinds.index("history")]
    t, alt = history["time_s"], history["altitude_m"]
    assert t[0] < 0.1 and t[-1] > 3.9, f"history spans {t[0]} .. {t[-1]} s of a 4 s flight"
    assert 60 < len(t) <= 81, f"{len(t)} points: the states decimated to 20 a second"
    truth = toy_altitudes(tlog)  # the toy estimator run straight through the file sent
    wrong = [
        (ti, a, truth.get(ti))
        for ti, a in zip(t, alt, strict=True)
        if truth.get(ti) != pytest.approx(a, abs=1e-3)
    ]
    assert not wrong, f"history points that are not the estimator's state at their time: {wrong[:5]}"
