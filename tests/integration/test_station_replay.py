"""Replay through the station: one shared cursor, pause/seek/speed, and no stale state after a seek."""

from __future__ import annotations

import os
import time

import httpx
import pytest
from mavtools import read_tlog_raw, write_tlog
from stationkit import TOY, FrameReader, running_station, wait_until, ws_url
from test_station_live import boost_stream

from estimator.samples import ImuSample
from replay.mavio.decode import read_sensor_log
from server.headless_events import HeadlessEvents
from server.station import StationConfig


def toy_state_at(tlog, time_s: float):
    """The toy estimator run straight through every sample up to ``time_s`` (the truth for a seek)."""
    from toy_estimator import ToyEstimator

    est = ToyEstimator()
    last = None
    for s in read_sensor_log(tlog).samples():
        if s.time_s > time_s:
            break
        last = est.step(s) or last
    return last


@pytest.fixture(scope="module")
def flight(tmp_path_factory):
    path = tmp_path_factory.mktemp("replay") / "flight.tlog"
    write_tlog(path, boost_stream(12.0))
    return path


def replay_config(tmp_path, tlog, **kwargs) -> StationConfig:
    return StationConfig(
        replay_file=tlog,
        flights_dir=tmp_path / "flights",
        estimator_factory=TOY,
        hindsight_events=False,
        **kwargs,
    )


def test_seek_back_and_forth_gives_the_straight_run_state_and_one_shared_cursor(tmp_path, flight) -> None:
    with running_station(replay_config(tmp_path, flight, start_paused=True)) as gs:
        c = httpx.Client(base_url=gs.url)
        a, b = FrameReader(ws_url(gs)), FrameReader(ws_url(gs))
        status = c.get("/api/status").json()
        assert status["mode"] == "replay" and status["replay"]["paused"] is True
        assert status["replay"]["start_s"] == 0.0 and status["replay"]["end_s"] == pytest.approx(11.9975)
        for target in (6.0, 2.5, 9.0, 0.75):
            r = c.post("/api/replay/seek", json={"time_s": target})
            assert r.status_code == 200 and r.json()["cursor_s"] == target
            truth = toy_state_at(flight, target)
            for reader in (a, b):
                frame = reader.wait_for(
                    lambda f, t=truth: f["type"] == "state" and abs(f["time_s"] - t.time_s) < 1e-6
                )
                assert frame["altitude_m"] == pytest.approx(-truth.pos_ned_m[2], abs=1e-3), (
                    f"seek to {target}: altitude {frame['altitude_m']} vs straight run {-truth.pos_ned_m[2]}"
                )
                assert frame["vertical_speed_mps"] == pytest.approx(-truth.vel_ned_mps[2], abs=1e-3)
                replay = reader.wait_for(lambda f, t=target: f["type"] == "replay" and f["cursor_s"] == t)
                assert replay["paused"] is True
        time.sleep(0.3)
        assert a.states()[-1]["time_s"] == pytest.approx(toy_state_at(flight, 0.75).time_s), (
            "paused: no newer state"
        )
        a.close()
        b.close()


def test_a_seek_forward_resumes_from_the_checkpoint_runners_nearest_checkpoint(tmp_path, flight) -> None:
    """The checkpoint runner estimates the whole file ahead of the cursor: a seek far forward loads
    its newest checkpoint before the target and runs at most its spacing of samples — the state is
    the straight run's all the same."""
    from server.checkpoint_runner import CHECKPOINT_EVERY

    with running_station(replay_config(tmp_path, flight, start_paused=True)) as gs:
        c = httpx.Client(base_url=gs.url)
        reader = FrameReader(ws_url(gs))
        runner = lambda: c.get("/api/status").json()["worker"]["checkpoint_runner"]  # noqa: E731
        wait_until(lambda: runner()["done"], timeout_s=60, what="the checkpoint runner at the end")
        samples = c.get("/api/status").json()["samples"]
        assert runner()["checkpoints"] == samples // CHECKPOINT_EVERY and runner()["note"] is None
        imu_times = [s.time_s for s in read_sensor_log(flight).samples() if isinstance(s, ImuSample)]
        for target in (11.5, 3.2, 9.9):
            seen = len(reader.frames)
            assert c.post("/api/replay/seek", json={"time_s": target}).status_code == 200
            truth = toy_state_at(flight, target)
            frame = reader.wait_for(
                lambda f, t=truth: f["type"] == "state" and abs(f["time_s"] - t.time_s) < 1e-6
            )
            assert frame["altitude_m"] == pytest.approx(-truth.pos_ned_m[2], abs=1e-3)
            assert frame["vertical_speed_mps"] == pytest.approx(-truth.vel_ned_mps[2], abs=1e-3)
            count = sum(1 for t in imu_times if t <= target)
            wait_until(
                lambda n=seen, k=count: any(
                    f["type"] == "events" and f["events"]["samples"] == k for _, f in reader.frames[n:]
                ),
                what=f"the events after the seek to {target}",
            )
            events = next(
                f["events"]
                for _, f in reader.frames[seen:]
                if f["type"] == "events" and f["events"]["samples"] == count
            )
            assert events["stepped_here"] <= CHECKPOINT_EVERY, (
                f"seek to {target}: the worker ran {events['stepped_here']} IMU samples after loading"
            )
        reader.close()


def test_play_pause_speed_and_as_fast_as_possible(tmp_path, flight) -> None:
    with running_station(replay_config(tmp_path, flight, start_paused=True)) as gs:
        c = httpx.Client(base_url=gs.url)
        reader = FrameReader(ws_url(gs))
        wait_until(
            lambda: not c.get("/api/replay").json()["waiting_for_estimator"], what="the estimator ready"
        )
        assert c.post("/api/replay/speed", json={"speed": 10}).json()["speed"] == 10
        t0 = time.monotonic()
        c.post("/api/replay/play")
        time.sleep(0.5)
        cursor = c.post("/api/replay/pause").json()["cursor_s"]
        elapsed = time.monotonic() - t0
        assert cursor == pytest.approx(10 * elapsed, abs=1.5), f"10× for {elapsed:.2f} s → {cursor:.2f} s"
        held = c.get("/api/replay").json()["cursor_s"]
        time.sleep(0.2)
        assert c.get("/api/replay").json()["cursor_s"] == held == cursor
        for bad in (0.05, 50, "fast"):
            r = c.post("/api/replay/speed", json={"speed": bad})
            assert r.status_code == 422, (bad, r.text)
        assert c.post("/api/replay/speed", json={"speed": "max"}).json()["as_fast_as_possible"] is True
        c.post("/api/replay/play")
        end = toy_state_at(flight, 12.0)
        frame = reader.wait_for(
            lambda f: f["type"] == "state" and abs(f["time_s"] - end.time_s) < 1e-6, timeout_s=20
        )
        assert frame["altitude_m"] == pytest.approx(-end.pos_ned_m[2], abs=1e-3)
        wait_until(
            lambda: c.get("/api/replay").json()["cursor_s"] == pytest.approx(11.9975), what="cursor at end"
        )
        n = len(read_tlog_raw(flight))
        wait_until(
            lambda: c.get("/api/status").json()["link"]["packets"] == n, what="every packet replayed once"
        )
        status = c.get("/api/status").json()
        assert status["sources"][0]["kind"] == "tlog" and status["sources"][0]["packets"] == n
        r = c.post("/api/replay/jump", json={"event": "apogee"})
        assert r.status_code == 422 and "has not been detected" in r.json()["detail"]
        r = c.post("/api/replay/jump", json={"event": "ejection"})
        assert r.status_code == 422 and "liftoff" in r.json()["detail"]
        reader.close()


def test_seeks_while_playing_are_not_counted_as_radio_loss(tmp_path, flight) -> None:
    """The recording has no sequence gap; a seek makes the sequence jump, which is not a lost packet."""
    with running_station(replay_config(tmp_path, flight, speed=4.0)) as gs:
        c = httpx.Client(base_url=gs.url)
        for target in (8.0, 2.0, 6.5, 1.0):
            before = c.get("/api/status").json()["link"]["packets"]
            assert c.post("/api/replay/seek", json={"time_s": target}).status_code == 200
            wait_until(lambda b=before: c.get("/api/status").json()["link"]["packets"] > b + 200)
        link = c.get("/api/status").json()["link"]
    assert link["lost"] == 0 and link["loss_pct"] == 0.0, link
    assert all(s["lost"] == 0 and s["reordered"] == 0 for s in link["senders"]), link["senders"]


def test_jump_to_a_known_event(tmp_path, flight) -> None:
    with running_station(replay_config(tmp_path, flight, start_paused=True)) as gs:
        known = HeadlessEvents(flight)  # not started: its answer given here
        known.events = {"liftoff_s": 1.0, "apogee_s": 7.5, "burnout_s": [3.0]}
        gs.station.replay.headless = known
        c = httpx.Client(base_url=gs.url)
        assert c.post("/api/replay/jump", json={"event": "apogee"}).json()["cursor_s"] == 7.5
        assert c.post("/api/replay/jump", json={"event": "burnout", "lead_s": 0.5}).json()["cursor_s"] == 2.5
        reader = FrameReader(ws_url(gs))
        truth = toy_state_at(flight, 2.5)
        reader.wait_for(lambda f: f["type"] == "state" and abs(f["time_s"] - truth.time_s) < 1e-6)
        assert c.get("/api/replay").json()["events"]["apogee_s"] == 7.5
        reader.close()


def test_replay_refuses_live_sources_and_bad_files(tmp_path, flight) -> None:
    with running_station(replay_config(tmp_path, flight)) as gs:
        r = httpx.post(gs.url + "api/sources", json={"conn": "udpin:127.0.0.1:0"})
        assert r.status_code == 409
    from server.station import Station

    with pytest.raises(ValueError, match="cannot be combined"):
        Station(StationConfig(sources=(str(flight), "udpin:127.0.0.1:0")))
    from server.station import Station

    assert Station(StationConfig(sources=(str(flight),), flights_dir=tmp_path)).mode == "replay"
    junk = tmp_path / "junk.tlog"
    junk.write_bytes(b"\x00" * 1000)
    from server.station import ReplayData

    with pytest.raises(ValueError, match="no IMU messages"):
        ReplayData.load(junk)
    with pytest.raises(ValueError, match="no such file"):
        ReplayData.load(tmp_path / "missing.tlog")


def test_headless_events_run_in_a_spawned_process_and_say_why_they_failed(tmp_path) -> None:
    """The headless estimate (numba kernels, the GIL held for seconds) never runs in the station's process."""
    headless = HeadlessEvents(tmp_path / "missing.tlog").start()
    try:
        assert headless.pid not in (None, os.getpid())
        wait_until(lambda: headless.note is not None or headless.events is not None, 60, "the child's answer")
    finally:
        headless.stop()
    assert headless.events is None
    assert "missing.tlog" in headless.note and "\n" not in headless.note, headless.note


def test_the_replay_clock_waits_for_the_estimator_to_warm_up(tmp_path, flight) -> None:
    """An estimator that takes 3 s to load its kernels: the replay is held at its start meanwhile
    (the page says so), then plays from the start with states from the first seconds on."""
    config = replay_config(tmp_path, flight, estimator_config={"warm_up_s": 3.0})
    with running_station(config) as gs:
        reader = FrameReader(ws_url(gs))
        c = httpx.Client(base_url=gs.url)
        time.sleep(1.5)
        held = c.get("/api/status").json()["replay"]
        wait_until(lambda: reader.states(), timeout_s=30, what="a state once the estimator is ready")
        time.sleep(0.5)
        running = c.get("/api/status").json()["replay"]
        reader.close()
    assert held["waiting_for_estimator"] is True and held["cursor_s"] == held["start_s"], held
    assert running["waiting_for_estimator"] is False and running["cursor_s"] > running["start_s"]
    first = reader.states()[0]["time_s"]
    assert first < 1.0, f"the first state is at {first} s: the start was played before the estimator"


def test_a_replay_too_big_for_the_machines_memory_stops_in_one_line(tmp_path) -> None:
    """A replay holds every packet (seeks go anywhere); loading checks the machine's memory as it
    goes (every 65,536 packets) and stops with one line naming the file when less than it must
    leave would remain — here, asked to leave 1 PB free, at the first check (main: read on until
    the kernel's out-of-memory killer ends a process)."""
    from test_station_live import boost_stream

    from replay.mavio.tlog import FileTooBig
    from server.replay_control import ReplayData, available_memory_bytes

    flight = tmp_path / "long.tlog"
    write_tlog(flight, boost_stream(150.0))  # ~70k packets
    assert available_memory_bytes() is not None, "Linux's /proc/meminfo"
    with pytest.raises(FileTooBig) as caught:
        ReplayData.load(flight, keep_free_bytes=1 << 50)
    text = str(caught.value)
    assert str(flight) in text and "65,536 held" in text and "\n" not in text, text
    assert len(ReplayData.load(flight).raws) > 65_536, "the default leaves 256 MB: it loads"
