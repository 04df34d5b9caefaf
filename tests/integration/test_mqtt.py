"""The flight through a real Mosquitto (tests/mqtt_broker.py): a replay fanned out to 200
subscribers at the configured rate and in order; the retained events and summary; the broker
killed and restarted mid-flight while the station's own frames and recording go on; credentials;
two vehicles (booster and sustainer, replay/sim/fleet.py) each under its own topics, and
`apogee view --vehicle` of the second serving that vehicle's states only.
"""

from __future__ import annotations

import json
import subprocess
import sys
import time

import httpx
import pytest
from mavtools import read_tlog_raw, write_tlog
from mqtt_broker import Mosquitto, Subscribers, read_subscribers, require_mosquitto, subscriber_process
from stationkit import FrameReader, running_station, send_tlog, typical_rate_hz, wait_until, ws_url
from test_serve_cli import start
from test_station_live import boost_stream, live_config
from test_station_replay import replay_config

from replay.sim.fleet import booster_and_sustainer
from server.mqtt import make_client, parse_broker, publish_station
from server.station import StationConfig


@pytest.fixture
def broker(tmp_path):
    require_mosquitto()
    with Mosquitto(tmp_path / "broker") as b:
        yield b


@pytest.fixture(scope="module")
def fleet(tmp_path_factory):
    return booster_and_sustainer(tmp_path_factory.mktemp("fleet") / "fleet.tlog", imu_rate_hz=100.0)


def states_of(received) -> list[tuple[float, dict]]:
    return [(t, json.loads(p)) for t, p in received]


def test_a_replay_reaches_200_subscribers_at_the_configured_rate_in_order(tmp_path, broker) -> None:
    tlog = tmp_path / "flight.tlog"
    write_tlog(tlog, boost_stream(8.0))
    subs = subscriber_process(broker.url, "apogee/pad/+/state", 200)
    assert subs.stdout.readline().strip() == "ready"
    with running_station(replay_config(tmp_path, tlog, start_paused=True)) as gs:
        publisher = publish_station(gs.station, parse_broker(broker.url), name="pad", rate_hz=20.0)
        try:
            wait_until(publisher.connected.is_set, 10, "the publisher to connect")
            reader = FrameReader(ws_url(gs))
            httpx.post(gs.url + "api/replay/play")
            wait_until(lambda: gs.station.replay.snapshot()["cursor_s"] >= 7.99, 30, "the replay's end")
            time.sleep(0.5)
            ws_states = reader.states()
            reader.close()
            status = httpx.get(gs.url + "api/status").json()["mqtt"]
        finally:
            publisher.stop()
    received = read_subscribers(subs)
    assert status["connected"] and status["topic"] == "apogee/pad/1-1/" and status["rate_hz"] == 20.0
    first = states_of(received[0])
    assert len(first) > 50, f"an 8 s replay at 20 Hz: {len(first)} states"
    for i, one in enumerate(received):
        states = states_of(one)
        times = [f["time_s"] for _, f in states]
        assert times == sorted(set(times)), f"subscriber {i}: out of order or repeated"
        assert len(states) >= 0.98 * len(first), f"subscriber {i} got {len(states)} of {len(first)}"
        # the rate published, by the states' own (vehicle) times: a 1x replay, so one vehicle second
        # is one wall second at the station; arrival times would also measure the broker's batching
        playing = [f["time_s"] for (_, f) in states if 0.5 < f["time_s"] < 7.5]
        rate = typical_rate_hz(playing)
        assert 17.0 <= rate <= 21.0, f"subscriber {i}: {rate:.1f} states/s, configured 20"
    # The same JSON as the websocket's: the last state published is one the station's page was sent.
    last = first[-1][1]
    assert set(last) == set(ws_states[-1]) and last["type"] == "state"
    assert any(f == last for f in ws_states) or last["time_s"] > ws_states[-1]["time_s"] - 0.1


def test_events_and_summary_are_retained_for_a_late_subscriber(tmp_path, broker) -> None:
    tlog = tmp_path / "flight.tlog"
    write_tlog(tlog, boost_stream(4.0))
    with running_station(replay_config(tmp_path, tlog, speed="max")) as gs:
        publisher = publish_station(gs.station, parse_broker(broker.url), name="pad", rate_hz=10.0)
        try:
            wait_until(lambda: gs.station.replay.snapshot()["cursor_s"] >= 3.99, 30, "the replay's end")
            wait_until(lambda: publisher.published >= 3, 10, "a summary to be published")
            time.sleep(1.2)  # one more status period: the summary holds the end
            late = Subscribers(broker.url, "apogee/pad/#", 1)
            late.wait_connected()
            wait_until(lambda: late.counts[0] >= 3, 5, "the retained messages")
            late.close()
        finally:
            publisher.stop()
    got = {}
    for _, payload in late.received[0]:
        got.setdefault("x", []).append(payload)
    topics_seen = {json.loads(p).get("type") for p in got["x"] if p.startswith(b"{")}
    assert {"events", "summary"} <= topics_seen
    summary = next(json.loads(p) for p in got["x"] if p.startswith(b'{"type":"summary"'))
    assert summary["station"] == "pad" and summary["system_id"] == 1 and summary["mode"] == "replay"
    assert summary["max_altitude_m"] > 10 and summary["time_s"] == pytest.approx(3.9975, abs=0.05)


def test_broker_killed_and_restarted_mid_flight(tmp_path, broker) -> None:
    """The station's websocket frames and recording never notice; publishing resumes within 5 s."""
    tlog = tmp_path / "send.tlog"
    n = write_tlog(tlog, boost_stream(9.0))
    sent = [raw for _, raw in read_tlog_raw(tlog)]
    arrivals: list[float] = []
    sub = make_client(parse_broker(broker.url), "watcher")
    sub.on_connect = lambda c, u, f, rc, p: c.subscribe("apogee/pad/+/state")
    sub.on_message = lambda c, u, m: arrivals.append(time.monotonic())
    sub.connect_async("127.0.0.1", broker.port)
    sub.loop_start()
    try:
        with running_station(live_config(tmp_path)) as gs:
            publisher = publish_station(gs.station, parse_broker(broker.url), name="pad", rate_hz=20.0)
            try:
                port = gs.station.sources[1].address[1]
                reader = FrameReader(ws_url(gs))
                sender = send_tlog(tlog, port, speed=1.0)
                wait_until(lambda: len(arrivals) > 20, 15, "states through the broker")
                broker.kill()
                killed = time.monotonic()
                time.sleep(1.5)
                wait_until(lambda: not publisher.connected.is_set(), 5, "the publisher to notice")
                broker.start()
                restarted = time.monotonic()
                wait_until(lambda: arrivals and arrivals[-1] > restarted, 5.0, "states again within 5 s")
                resumed = arrivals[-1] - restarted
                assert sender.wait(30) == 0
                final = reader.wait_for(lambda f: f["type"] == "state" and f["time_s"] >= 8.99, timeout_s=30)
                status = httpx.get(gs.url + "api/status").json()["mqtt"]
                recording = gs.station.recorder.path
                ws_times = reader.state_times()
                reader.close()
            finally:
                publisher.stop()
    finally:
        sub.loop_stop()
    assert resumed < 5.0
    back = [raw for _, raw in read_tlog_raw(recording)]
    assert len(back) == n and back == sent, "the recording is whole and byte-identical"
    during = [t for t in ws_times if killed - 0.5 <= t <= restarted + 2.0]
    gaps = [b - a for a, b in zip(during, during[1:], strict=False)]
    assert len(during) > 100 and max(gaps) < 0.5, f"websocket frames stalled {max(gaps):.2f} s"
    assert final["altitude_m"] > 3
    assert status["disconnects"] >= 1 and status["connects"] >= 2 and status["connected"]
    assert status["dropped"] > 0, "the states made while the broker was down were dropped, and counted"


def by_topic(subs: Subscribers) -> dict[str, list[dict]]:
    """Each topic's JSON payloads in arrival order (one subscriber's)."""
    got: dict[str, list[dict]] = {}
    for topic, (_, payload) in zip(subs.topics[0], subs.received[0], strict=True):
        if payload.startswith(b"{"):
            got.setdefault(topic, []).append(json.loads(payload))
    return got


def test_two_vehicles_each_under_its_own_topics_and_the_view_of_the_second(tmp_path, broker, fleet) -> None:
    """Booster (2-1) and sustainer (1-1, the primary) replayed at 4x: each vehicle's states under
    its own topic, in order, at the configured rate, of its own flight (its truth's apogee, not the
    other's); its events and summary retained; ``apogee view --vehicle 2-1`` serves the booster's
    states only (the page's own: no ``vehicle``), ``apogee view`` without it the primary's."""
    sustainer, booster = fleet.flights[(1, 1)].truth.events, fleet.flights[(2, 1)].truth.events
    assert booster["apogee_m"] < 0.6 * sustainer["apogee_m"], "two flights told apart by their apogee"
    speed = 4.0
    watcher = Subscribers(broker.url, "apogee/pad/#", 1)
    watcher.wait_connected()
    views = []
    config = StationConfig(
        replay_file=fleet.tlog,
        flights_dir=tmp_path / "flights",
        speed=speed,
        start_paused=True,
        hindsight_events=False,
    )
    try:
        with running_station(config) as gs:
            publisher = publish_station(gs.station, parse_broker(broker.url), name="pad", rate_hz=20.0)
            try:
                for vehicle in (("--vehicle", "2-1"), ()):
                    views.append(start("view", "--mqtt", broker.url, "--station", "pad", *vehicle))
                for _, url in views:
                    wait_until(
                        lambda u=url: httpx.get(u + "api/status").json()["mqtt"]["connected"], 15, "the view"
                    )
                reader = FrameReader(views[0][1].replace("http://", "ws://") + "ws/telemetry")
                wait_until(publisher.connected.is_set, 10, "the publisher to connect")
                httpx.post(gs.url + "api/replay/play")
                replay = gs.station.replay
                end_s = replay.snapshot()["end_s"]
                try:
                    wait_until(lambda: replay.snapshot()["cursor_s"] >= end_s - 0.01, 180, "the end")
                except AssertionError as exc:
                    raise AssertionError(f"{exc}: {replay.snapshot()}, {publisher.status()}") from None
                time.sleep(1.5)  # the last events, and one more status period for the summaries
                status = httpx.get(gs.url + "api/status").json()["mqtt"]
                view_status = [httpx.get(url + "api/status").json() for _, url in views]
                view_states = reader.states()
                reader.close()
            finally:
                publisher.stop()
        sent = publisher.status()
        time.sleep(0.5)  # the broker's last deliveries
    finally:
        watcher.close()
        for proc, _ in views:
            proc.terminate()
            proc.wait(10)
    got = by_topic(watcher)
    vehicles = {(1, 1): sustainer, (2, 1): booster}
    for (sys_id, comp_id), truth in vehicles.items():
        level = f"apogee/pad/{sys_id}-{comp_id}/"
        mark = None if (sys_id, comp_id) == (1, 1) else {"system_id": sys_id, "component_id": comp_id}
        states = got.get(level + "state", [])
        assert len(states) > 100, f"{level}state: {len(states)} states"
        assert all(f["type"] == "state" and f["vehicle"] == mark for f in states), f"{level}: one vehicle's"
        times = [f["time_s"] for f in states]
        assert times == sorted(set(times)), f"{level}state out of order or repeated"
        flying = [t for t in times if truth["liftoff_s"] < t < truth["landing_s"]]
        rate = speed * typical_rate_hz(flying)  # (vehicle time runs 4x the wall clock)
        assert 15.0 <= rate <= 21.0, f"{level}state: {rate:.1f} states/s, configured 20"
        top = max(f["altitude_m"] for f in states)
        assert top == pytest.approx(truth["apogee_m"], rel=0.05), f"{level}: its own flight's apogee"
        events = got.get(level + "events", [])
        assert events and all(e.get("vehicle") == mark for e in events)
        assert events[-1]["events"]["apogee_m"] == pytest.approx(truth["apogee_m"], rel=0.05)
        assert abs(events[-1]["events"]["liftoff_s"] - truth["liftoff_s"]) < 0.2
        summary = got[level + "summary"][-1]
        assert (summary["system_id"], summary["component_id"], summary["primary"]) == (
            sys_id,
            comp_id,
            mark is None,
        )
        assert summary["max_altitude_m"] == pytest.approx(truth["apogee_m"], rel=0.05)
        assert got.get(level + "link"), f"{level}link"
    assert not [t for t in got if t.startswith("apogee/pad/") and t.count("/") == 3 and "-" not in t]
    rows = {r["topic"]: r for r in status["vehicles"]}
    assert set(rows) == {"apogee/pad/1-1/", "apogee/pad/2-1/"} and rows["apogee/pad/1-1/"]["primary"]
    for row in sent["vehicles"]:
        assert row["states"] == len(got[row["topic"] + "state"]), "every state sent was received"
        # newest wins: a loaded machine may drop a few (counted), never many (2 of 500 in a CI run)
        assert row["published"] > row["states"] and row["dropped"] <= max(5, 0.02 * row["published"]), row
    assert status["published"] == sum(r["published"] for r in rows.values())
    # the view of the second vehicle: the booster's states only, each one the broker carried
    booster_states = {f["time_s"]: f for f in got["apogee/pad/2-1/state"]}
    assert len(view_states) > 50, f"the view of 2-1 served {len(view_states)} states"
    for f in view_states:
        assert f["vehicle"] is None, "the followed vehicle is the view's own (the dashboard shows it)"
        assert f | {"vehicle": booster_states[f["time_s"]]["vehicle"]} == booster_states[f["time_s"]]
    assert max(f["altitude_m"] for f in view_states) == pytest.approx(booster["apogee_m"], rel=0.05)
    second, first = (s["mqtt"] for s in view_status)
    assert second["vehicle"] == "2-1" and view_status[0]["vehicle"]["system_id"] == 2
    assert first["vehicle"] == "1-1", "without --vehicle the view follows the station's primary"
    for seen, followed in ((second, "2-1"), (first, "1-1")):
        listed = {v["vehicle"]: v for v in seen["vehicles"]}
        assert set(listed) >= {"1-1", "2-1"}, seen["vehicles"]
        assert listed["1-1"]["primary"] is True and listed["2-1"]["primary"] is False
        assert [v for v, row in listed.items() if row["followed"]] == [followed]


@pytest.mark.slow
def test_a_vehicle_heard_later_live_is_published_too(tmp_path, broker, fleet) -> None:
    """Live, the booster (2-1) is adopted by the station after the publisher started: its own
    topics get its states and its events, as the primary's get the sustainer's."""
    sustainer, booster = fleet.flights[(1, 1)].truth.events, fleet.flights[(2, 1)].truth.events
    watcher = Subscribers(broker.url, "apogee/pad/#", 1)
    watcher.wait_connected()
    try:
        live = StationConfig(sources=("udpin:127.0.0.1:0",), flights_dir=tmp_path / "flights")
        with running_station(live) as gs:
            publisher = publish_station(gs.station, parse_broker(broker.url), name="pad", rate_hz=20.0)
            try:
                wait_until(publisher.connected.is_set, 10, "the publisher to connect")
                sender = send_tlog(fleet.tlog, gs.station.sources[1].address[1], speed=5.0)
                assert sender.wait(120) == 0
                wait_until(
                    lambda: (
                        (2, 1) in gs.station.others
                        and gs.station.others[(2, 1)].publisher.events.get("landing_s")
                    ),
                    60,
                    "the booster's landing",
                )
                time.sleep(1.0)
            finally:
                publisher.stop()
        time.sleep(0.5)
    finally:
        watcher.close()
    got = by_topic(watcher)
    for level, truth in (("1-1", sustainer), ("2-1", booster)):
        states = got.get(f"apogee/pad/{level}/state", [])
        assert len(states) > 50, f"{level}: {len(states)} states"
        times = [f["time_s"] for f in states]
        assert times == sorted(set(times)), f"{level}: out of order or repeated"
        # (not the states' maximum: a vehicle adopted late catches up, and its states published at
        # 20/s then skip seconds of its flight; its events have the apogee whatever the states skip)
        events = got[f"apogee/pad/{level}/events"][-1]["events"]
        assert events["apogee_m"] == pytest.approx(truth["apogee_m"], rel=0.05), level
    assert {f["vehicle"]["system_id"] for f in got["apogee/pad/2-1/state"]} == {2}


def test_credentials_are_required_and_used(tmp_path) -> None:
    require_mosquitto()
    passwords = tmp_path / "passwd"
    subprocess.run(["mosquitto_passwd", "-b", "-c", str(passwords), "crew", "s3cret"], check=True)
    with Mosquitto(tmp_path / "broker", password_file=passwords) as b:
        secret = tmp_path / "secret"
        secret.write_text("s3cret\n")
        good = parse_broker(f"mqtt://127.0.0.1:{b.port}", username="crew", password_file=secret)
        bad = parse_broker(f"mqtt://crew:wrong@127.0.0.1:{b.port}")
        results = {}
        for name, target in (("good", good), ("bad", bad)):
            client = make_client(target, f"cred-{name}")
            codes = []
            client.on_connect = lambda c, u, f, rc, p, codes=codes: codes.append(rc)
            client.connect(target.host, target.port)
            deadline = time.monotonic() + 5
            while not codes and time.monotonic() < deadline:
                client.loop(0.1)
            results[name] = codes[0] if codes else None
            client.disconnect()
    assert results["good"] is not None and not results["good"].is_failure
    assert results["bad"] is not None and results["bad"].is_failure


def test_tls_with_the_brokers_ca(tmp_path) -> None:
    """mqtts:// with --mqtt-ca: the publisher connects and a state arrives; without the CA it is refused."""
    require_mosquitto()
    cert, key = tmp_path / "cert.pem", tmp_path / "key.pem"
    subprocess.run(
        ["openssl", "req", "-x509", "-newkey", "rsa:2048", "-nodes", "-days", "1", "-subj", "/CN=127.0.0.1"]
        + ["-addext", "subjectAltName=IP:127.0.0.1", "-keyout", str(key), "-out", str(cert)],
        check=True,
        capture_output=True,
    )
    tlog = tmp_path / "flight.tlog"
    write_tlog(tlog, boost_stream(3.0))
    with Mosquitto(tmp_path / "broker", tls=(cert, key)) as b:
        url = f"mqtts://127.0.0.1:{b.port}"
        trusted, untrusted = parse_broker(url, ca_file=cert), parse_broker(url)
        watcher = Subscribers(trusted, "apogee/pad/+/state", 1)
        watcher.wait_connected()
        with running_station(replay_config(tmp_path, tlog)) as gs:
            good = publish_station(gs.station, trusted, name="pad")
            bad = publish_station(gs.station, untrusted, name="pad")
            try:
                wait_until(lambda: watcher.counts[0] > 5, 15, "states over TLS")
                good_status, bad_status = good.status(), bad.status()
            finally:
                good.stop()
                bad.stop()
        watcher.close()
    assert good_status["connected"] and good_status["published"] > 5
    assert (
        not bad_status["connected"]
        and bad_status["connects"] == 0
        and "cannot connect" in bad_status["last_error"]
    )


@pytest.mark.parametrize(
    ("url", "message"),
    [
        ("http://host", "expected mqtt://HOST"),
        ("mqtt://host:99999", "port"),
        ("mqtt://host/a/+/b", "prefix"),
        ("mqtt://host --vehicle 2/1", "expected SYSID-COMPID"),
    ],
)
def test_a_bad_broker_address_is_one_line(url, message) -> None:
    apogee = [sys.executable, "-m", "server.cli.main"]
    r = subprocess.run([*apogee, "view", "--mqtt", *url.split()], capture_output=True, text=True, timeout=60)
    assert r.returncode == 1 and message in r.stderr and len(r.stderr.strip().splitlines()) == 1, r.stderr


def test_broker_address_parts() -> None:
    b = parse_broker("mqtts://pad%40club:pa%3Ass@broker.example:8884/club/rockets")
    assert (b.host, b.port, b.prefix, b.tls, b.username, b.password) == (
        "broker.example",
        8884,
        "club/rockets",
        True,
        "pad@club",
        "pa:ss",
    )
    assert b.url == "mqtts://pad@club@broker.example:8884/club/rockets", "the password is never shown"
    plain = parse_broker("mqtt://10.0.0.5")
    assert (plain.port, plain.prefix, plain.tls, plain.username) == (1883, "apogee", False, None)
