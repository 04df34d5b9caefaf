"""A simulated flight through the whole station with the real estimator: UDP at 10× and a real-time cut.

Sender process → UDP → station (receive, record, decode, estimator process) → websocket. Checked
against the simulator's truth: every packet recorded byte-identical, the phases in flight order,
liftoff/apogee within a fraction of a second, apogee height within a few percent.
"""

from __future__ import annotations

import os
import struct

import httpx
import pytest
from mavtools import read_tlog_raw
from stationkit import FrameReader, running_station, send_tlog, ws_url

from server.station import StationConfig

ORDER = ["pad", "boost", "coast", "apogee", "drogue", "main", "landed"]


@pytest.fixture(scope="module")
def simulated(tmp_path_factory):
    from replay.mavio.encode import write_sensor_log
    from replay.sim.simulate import simulate

    flight = simulate("model", seed=3, pad_time_s=5.0, imu_rate_hz=400.0)
    folder = tmp_path_factory.mktemp("flight")
    path = folder / "model.tlog"
    write_sensor_log(flight.log, path)
    return flight, path


def phases_in_order(states: list[dict]) -> list[str]:
    seen: list[str] = []
    for f in states:
        if not seen or seen[-1] != f["phase"]:
            seen.append(f["phase"])
    return seen


def cut_tlog(src, dst, *, until_s: float) -> int:
    """The records of ``src`` up to ``until_s`` after the first one (a short real-time cut)."""
    records = read_tlog_raw(src)
    t0 = records[0][0]
    keep = [(ts, raw) for ts, raw in records if ts - t0 <= until_s * 1e6]
    with open(dst, "wb") as f:
        for ts, raw in keep:
            f.write(struct.pack(">Q", ts) + raw)
    return len(keep)


def live(tmp_path) -> StationConfig:
    return StationConfig(sources=("udpin:127.0.0.1:0",), flights_dir=tmp_path / "flights")


@pytest.mark.slow
def test_simulated_flight_over_udp_at_10x(tmp_path, simulated) -> None:
    flight, tlog = simulated
    truth = flight.truth.events
    sent = [raw for _, raw in read_tlog_raw(tlog)]
    last_t = float(flight.log.imu_time_s[-1])
    with running_station(live(tmp_path), viser=True) as gs:
        reader = FrameReader(ws_url(gs))
        sender = send_tlog(tlog, gs.station.sources[1].address[1], speed=10.0)
        # Under the drogue, the estimator process dies: it must come back and catch up, unnoticed by ingest.
        reader.wait_for(lambda f: f["type"] == "state" and f["time_s"] > truth["drogue_s"] + 5, timeout_s=60)
        gs.station.worker.kill_for_test()
        assert sender.wait(60) == 0
        final = reader.wait_for(lambda f: f["type"] == "state" and f["time_s"] >= last_t - 1e-6, timeout_s=60)
        events = reader.wait_for(lambda f: f["type"] == "events" and f["events"]["landing_s"] is not None)
        status = httpx.get(gs.url + "api/status").json()
        recording = gs.station.recorder.path
        scene_updates = gs.scene.updates
        viser_port, http_port = gs.settings.viser_port, gs.port
        flight_id = gs.station.flight_id
        reader.close()
    back = [raw for _, raw in read_tlog_raw(recording)]
    first_bad = next(
        (i for i, (a, b) in enumerate(zip(back, sent, strict=False)) if a != b), min(len(back), len(sent))
    )
    assert back == sent, (
        f"every packet recorded byte-identical: {len(back)} recorded of {len(sent)}, the first difference at "
        f"{first_bad}; recording {status['recording']}; link {status['link']}; sources {status['sources']}"
    )
    phases = phases_in_order(reader.states())
    assert phases[0] == "pad" and phases[-1] == "landed", phases
    assert [p for p in ORDER if p in phases] == phases, f"phases out of flight order: {phases}"
    assert {"boost", "coast", "drogue"} <= set(phases), phases
    ev = events["events"]
    assert abs(ev["liftoff_s"] - truth["liftoff_s"]) < 0.2, (ev["liftoff_s"], truth["liftoff_s"])
    assert abs(ev["apogee_s"] - truth["apogee_s"]) < 0.5, (ev["apogee_s"], truth["apogee_s"])
    assert ev["apogee_m"] == pytest.approx(truth["apogee_m"], rel=0.05), (ev["apogee_m"], truth["apogee_m"])
    assert final["max_altitude_m"] == pytest.approx(truth["apogee_m"], rel=0.05)
    assert final["time_since_liftoff_s"] == pytest.approx(last_t - ev["liftoff_s"], abs=0.01)
    assert status["phase"] == "landed" and status["link"]["loss_pct"] == 0.0
    assert status["worker"]["restarts"] == 1 and status["worker"]["errors"] == 0
    assert status["worker"]["checkpoints"] > 0, "the real estimator is checkpointed (pickled)"
    assert scene_updates > 20, f"the viser scene was fed ({scene_updates} updates; its rate: bench latency)"
    assert status["viser_port"] == viser_port and viser_port >= http_port + 1
    from server.library import FlightLibrary

    row = FlightLibrary(tmp_path / "flights").get(flight_id)
    assert row["status"] == "complete" and row["packets"] == len(sent)
    assert row["max_altitude_m"] == pytest.approx(truth["apogee_m"], rel=0.05)


@pytest.mark.slow
def test_real_time_cut_of_the_flight(tmp_path, simulated) -> None:
    flight, tlog = simulated
    truth = flight.truth.events
    cut = tmp_path / "cut.tlog"
    n = cut_tlog(tlog, cut, until_s=truth["liftoff_s"] + 3.0)  # pad, liftoff, boost, into coast
    with running_station(live(tmp_path)) as gs:
        reader = FrameReader(ws_url(gs))
        sender = send_tlog(cut, gs.station.sources[1].address[1], speed=1.0)
        assert sender.wait(60) == 0
        reader.wait_for(lambda f: f["type"] == "state" and f["time_s"] >= truth["liftoff_s"] + 2.9)
        recording = gs.station.recorder.path
        reader.close()
    assert len(read_tlog_raw(recording)) == n
    states = reader.states()
    phases = phases_in_order(states)
    assert phases[:3] == ["pad", "boost", "coast"], phases
    ages = sorted(f["sample_age_s"] for f in states if f["sample_age_s"] is not None)
    assert ages[len(ages) // 2] < 0.05, f"median sample age {ages[len(ages) // 2]:.3f} s at real time"


@pytest.mark.slow
def test_replay_jumps_to_apogee_and_the_library_exports_the_flight(tmp_path, simulated) -> None:
    from stationkit import wait_until

    flight, tlog = simulated
    truth = flight.truth.events
    config = StationConfig(replay_file=tlog, flights_dir=tmp_path / "flights", start_paused=True)
    with running_station(config) as gs:
        c = httpx.Client(base_url=gs.url, timeout=60)
        headless = gs.station.replay.headless
        wait_until(lambda: headless.events is not None, 60, "the headless events")
        assert headless.pid not in (None, os.getpid()), "the headless estimate runs in its own process"
        events = c.get("/api/replay").json()["events"]
        assert abs(events["apogee_s"] - truth["apogee_s"]) < 0.5, (events, truth)
        reader = FrameReader(ws_url(gs))
        cursor = c.post("/api/replay/jump", json={"event": "apogee"}).json()["cursor_s"]
        assert cursor == events["apogee_s"]
        state = reader.wait_for(
            lambda f: f["type"] == "state" and abs(f["time_s"] - cursor) < 0.01, timeout_s=30
        )
        assert state["altitude_m"] == pytest.approx(truth["apogee_m"], rel=0.05), (state["altitude_m"], truth)
        assert state["phase"] in ("coast", "apogee", "drogue")
        reader.close()

        row = c.post("/api/flights?name=model.tlog", content=tlog.read_bytes()).json()
        csv = c.get(row["urls"]["csv"])
        assert csv.status_code == 200, csv.text
        lines = csv.text.splitlines()
        header = (
            "time_s,qw,qx,qy,qz,tilt_deg,roll_deg,pitch_deg,yaw_deg,"
            "north_m,east_m,down_m,vn_mps,ve_mps,vd_mps,phase"
        )
        assert lines[0].startswith(header) and len(lines) > 10_000
        kml = c.get(row["urls"]["kml"])
        assert kml.status_code == 200 and kml.text.count("\n") > 100


@pytest.mark.slow
def test_apogee_demo_serves_the_bundled_flight(tmp_path) -> None:
    import os
    import signal
    import subprocess
    import sys

    from stationkit import REPO

    exe = [sys.executable, "-m", "server.cli.main"]
    env = {**os.environ, "APOGEE_CACHE_DIR": str(tmp_path / "cache"), "XDG_DATA_HOME": str(tmp_path)}
    proc = subprocess.Popen(
        [*exe, "demo", "--port", "0", "--no-viser"], stdout=subprocess.PIPE, text=True, cwd=REPO, env=env
    )
    try:
        url = proc.stdout.readline().strip()
        assert url.startswith("http://127.0.0.1:") and url.endswith("/"), url
        status = httpx.get(url + "api/status", timeout=10).json()
        assert status["mode"] == "replay" and "demo" in status["replay"]["file"]
        proc.send_signal(signal.SIGTERM)
        assert proc.wait(30) == 0
    finally:
        if proc.poll() is None:
            proc.kill()
