"""The ground station: sources → dispatcher → (recorder, forwarder, decoder → worker) → publishers.

Threads of the main process, each with one job, none waiting on a slower one:

* one receive thread per source: read, parse, queue (``server.sources``);
* the dispatcher: duplicate suppression, link counters, recording (a queue to the recorder thread),
  forwarding, decoding into samples appended to the :class:`~server.worker.SampleHistory`;
* the estimator worker's feeder and receiver (``server.worker``; the estimator is a process);
* the scene thread: the newest state into the viser :class:`web.scene.RocketScene` (≤ 60 Hz);
* the housekeeping thread: link summary, replay frames (5 Hz), flight-library row (1 Hz).

A replay is the same station with a :class:`ReplayFeeder` in place of the sources: the tlog is
decoded once at start, its samples feed the worker as the shared :class:`~replay.clock.ReplayClock`
passes them, and its raw packets go through the dispatcher at the same pace (link counters,
vehicle attitude, GPS status behave as live).
"""

from __future__ import annotations

import bisect
import contextlib
import functools
import json
import math
import queue
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from estimator.samples import GpsSample, ImuSample
from replay.clock import ReplayClock
from replay.importers import decode_reference_message
from replay.mavio.decode import Decoder
from replay.mavio.tlog import TlogStats, read_tlog
from server.calibration_live import LiveCalibration
from server.frames import events_frame, replay_frame, state_frame
from server.framing import Packet, PacketParser
from server.library import FlightLibrary, utc_now
from server.link import DuplicateFilter, LinkQuality
from server.onboard import OnboardTrack
from server.recorder import Recorder, default_flights_dir, session_path
from server.sources import Forwarder, Source, open_source, parse_conn
from server.worker import DEFAULT_FACTORY, EstimatorWorker, SampleHistory


@dataclass(frozen=True, slots=True)
class StationConfig:
    """How to run a station. Live: ``sources``; replay: ``replay_file``."""

    sources: tuple[str, ...] = ()
    replay_file: Path | None = None
    flights_dir: Path | None = None
    """Flight library and recordings (default ``$XDG_DATA_HOME/apogee/flights``)."""
    record: bool = True
    """Live sessions only: write every packet into a session tlog in ``flights_dir``."""
    forward: str | None = None
    calibration: Path | None = None
    estimator_factory: str = DEFAULT_FACTORY
    estimator_config: Any = None
    speed: float | str = 1.0
    start_paused: bool = False
    rocket_axis_b: tuple[float, float, float] | None = None
    """Nose direction in the IMU frame for the frames and the scene; None = the estimator's."""
    ingest_queue_reads: int = 100_000
    worker_start_method: str = "spawn"
    worker_emit_period_s: float = 0.01
    """While the estimator is behind (catch-up, replay as fast as possible): one state per period."""
    worker_min_emit_period_s: float = 0.002
    """Caught up, it sends each state the moment it is made, at most one per this (the websocket
    decimates per client to ≤ 60 Hz and builds frames only for what it sends)."""
    hindsight_events: bool = True
    """Replay: compute the flight's events headless in the background (jump targets for the whole file)."""


def load_calibration(path: Path) -> dict:
    """Read and check cal.json (estimator.calibration.fit.Calibration); ValueError naming the file."""
    from estimator.calibration.fit import Calibration

    try:
        data = json.loads(Path(path).read_text())
    except json.JSONDecodeError as exc:
        raise ValueError(f"{path}: not JSON ({exc})") from None
    Calibration.from_dict(data, source=str(path))
    return data


@dataclass(slots=True)
class ReplayData:
    """A tlog decoded for replay: raw packets with their vehicle time, and the vehicle's samples."""

    path: Path
    raws: list[bytes]
    packet_time_s: list[float]
    """Vehicle time of each packet: the latest IMU time at or before it (non-decreasing)."""
    samples: list[Any]
    sample_time_s: list[float]
    stats: TlogStats

    @staticmethod
    def load(path: Path) -> ReplayData:
        path = Path(path)
        if not path.is_file():
            raise ValueError(f"replay file {path}: no such file")
        stats = TlogStats()
        decoder = Decoder()
        raws: list[bytes] = []
        ptimes: list[float] = []
        samples: list[Any] = []
        stimes: list[float] = []
        t_imu = -math.inf
        for record in read_tlog(path, stats=stats):
            sample = decoder.decode(record.msg)
            if isinstance(sample, ImuSample):
                t_imu = max(t_imu, sample.time_s)
            raws.append(record.raw)
            ptimes.append(t_imu)
            if sample is not None:
                samples.append(sample)
                stimes.append(t_imu)
        if not math.isfinite(t_imu):
            raise ValueError(
                f"replay file {path}: no IMU messages of a vehicle ({stats.messages} messages read)"
            )
        first = next(t for t in ptimes if math.isfinite(t))
        ptimes = [first if not math.isfinite(t) else t for t in ptimes]
        stimes = [first if not math.isfinite(t) else t for t in stimes]
        return ReplayData(path, raws, ptimes, samples, stimes, stats)


class ReplayFeeder:
    """Releases a replay's raw packets to the dispatcher as the clock passes them."""

    def __init__(self, data: ReplayData, clock: ReplayClock, sink: Callable[[list[Packet]], None]) -> None:
        self.data = data
        self.clock = clock
        self._sink = sink
        self.parser = PacketParser(source_id=0)
        self.released = 0
        self._pos = 0
        self._gen = clock.generation
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name="replay-feeder", daemon=True)

    def start(self) -> ReplayFeeder:
        self._thread.start()
        return self

    def stop(self) -> None:
        self._stop.set()
        self._thread.join(2.0)

    def _run(self) -> None:
        times = self.data.packet_time_s
        while not self._stop.is_set():
            clock = self.clock
            cursor = clock.cursor_s
            if clock.generation != self._gen:
                self._gen = clock.generation
                self._pos = bisect.bisect_right(times, cursor)
                continue
            end = min(bisect.bisect_right(times, cursor), self._pos + 500)
            if self._pos < end:
                packets: list[Packet] = []
                now = time.time()
                for i in range(self._pos, end):
                    for p in self.parser.feed(self.data.raws[i], now):
                        packets.append(_with_index(p, i))
                self._pos = end
                self.released += len(packets)
                self._sink(packets)
                continue
            if self._pos >= len(times):
                clock.wait_for_change(0.1)
            else:
                clock.wait_for_change(min(0.02, max(0.001, clock.wall_time_until(times[self._pos]))))

    def status(self) -> dict:
        c = self.parser.counts
        return {
            "id": 0,
            "conn": str(self.data.path),
            "kind": "tlog",
            "connected": True,
            "alive": self._thread.is_alive(),
            "packets": c.packets,
            "bytes": c.bytes,
            "bad_bytes": c.bad_bytes + self.data.stats.bad_bytes,
            "bad_crc": c.bad_crc + self.data.stats.bad_crc,
            "drops": 0,
            "last_error": None,
        }


def _with_index(p: Packet, index: int) -> Packet:
    return Packet(
        p.raw, p.msg, p.recv_time_s, p.source_id, p.system_id, p.component_id, p.seq, p.msg_id, index
    )


class Station:
    """One ground station (live or replay). ``start()``, then the API drives it; ``stop()`` closes all."""

    def __init__(self, config: StationConfig) -> None:
        sources = list(config.sources)
        replay_file = config.replay_file
        tlogs = [c for c in sources if parse_conn(c).kind == "tlog"]
        if tlogs:
            if replay_file is not None or len(tlogs) > 1 or len(sources) > 1:
                raise ValueError(
                    f"a .tlog source ({tlogs[0]}) is replayed on its own; "
                    "it cannot be combined with live sources or another replay"
                )
            replay_file, sources = Path(tlogs[0]), []
        for conn in sources:
            parse_conn(conn)  # fail early with the connection string in the message
        if replay_file is None and not sources:
            raise ValueError("a station needs at least one --source (or a .tlog to replay)")
        self.config = config
        self.mode = "replay" if replay_file is not None else "live"
        self.replay_file = None if replay_file is None else Path(replay_file)
        self._live_conns = sources
        self.flights_dir = Path(config.flights_dir) if config.flights_dir else default_flights_dir()
        self.calibration = None if config.calibration is None else load_calibration(config.calibration)
        self.calibration_path: Path | None = None if config.calibration is None else Path(config.calibration)
        self.calibration_live = LiveCalibration()
        self.forwarder = None if config.forward is None else Forwarder(config.forward)
        self.link = LinkQuality()
        self.dedup = DuplicateFilter()
        self.decoder = Decoder()
        self.onboard = OnboardTrack()
        self.history = SampleHistory()
        self.sources: dict[int, Source] = {}
        self.library: FlightLibrary | None = None
        self.recorder: Recorder | None = None
        self.flight_id: int | None = None
        self.started_utc = utc_now()
        self.replay: ReplayData | None = None
        self.clock: ReplayClock | None = None
        self.feeder: ReplayFeeder | None = None
        self.worker: EstimatorWorker | None = None
        self.viser_port: int | None = None
        self.hub = None
        self.scene = None
        self._ingest: queue.Queue[list[Packet]] = queue.Queue(maxsize=config.ingest_queue_reads)
        self._next_source_id = 1
        self._sources_lock = threading.Lock()
        self._stopping = threading.Event()
        self._threads: list[threading.Thread] = []
        self._latest: tuple[Any, float, dict] | None = None
        self._axis_b: tuple[float, ...] | None = config.rocket_axis_b
        self._scene_axis_b: tuple[float, ...] | None = config.rocket_axis_b
        """The axis the scene draws along (it was created with the configured one, or +x)."""
        self.events: dict = {}
        self.known_events: dict = {}
        self.hindsight: dict | None = None
        self.hindsight_note: str | None = None
        self._gps: dict | None = None
        self._link_brief: dict = {}
        self._scene_slot: tuple[Any, Any] | None = None
        self._scene_wake = threading.Event()
        self.scene_errors = 0
        self.dispatched = 0
        self._replay_next_record = 0
        self.max_altitude_m: float | None = None
        self._clock_gen = 0
        self._clock_lock = threading.Lock()
        self._started = False

    # -- wiring ----------------------------------------------------------------------------------
    def attach_hub(self, hub) -> None:
        self.hub = hub

    def attach_scene(self, scene) -> None:
        self.scene = scene

    # -- lifecycle ---------------------------------------------------------------------------------
    def start(self) -> Station:
        if self._started:
            return self
        self._started = True
        self.library = FlightLibrary(self.flights_dir)
        if self.mode == "replay":
            self.replay = ReplayData.load(self.replay_file)
            self.history = SampleHistory(self.replay.samples, self.replay.sample_time_s)
            times = self.replay.packet_time_s
            self.clock = ReplayClock(
                times[0], times[-1], speed=self.config.speed, paused=self.config.start_paused
            )
            self._clock_gen = self.clock.generation
        elif self.config.record:
            path = session_path(self.flights_dir, self.started_utc)
            self.recorder = Recorder(path)
            self.flight_id = self.library.add(
                file=path,
                source=", ".join(self._live_conns),
                status="recording",
                started_utc=self.started_utc,
            )
        try:
            for conn in self._live_conns:
                self.add_source(conn)
        except Exception:
            self.stop()
            raise
        self._spawn_thread(self._dispatch_loop, "dispatcher")
        self._spawn_thread(self._scene_loop, "scene")
        self._spawn_thread(self._housekeeping_loop, "housekeeping")
        replay = self.mode == "replay"
        self.worker = EstimatorWorker(
            self.history,
            on_state=self._on_state,
            on_events=self._on_events,
            on_reset=self._on_reset,
            factory=self.config.estimator_factory,
            config=self.config.estimator_config,
            calibration=self.calibration,
            limit=self._replay_limit if replay else None,
            wait=self._replay_wait if replay else None,
            keep_history=replay,
            start_method=self.config.worker_start_method,
            emit_period_s=self.config.worker_emit_period_s,
            min_emit_period_s=self.config.worker_min_emit_period_s,
        ).start()
        if replay:
            self.feeder = ReplayFeeder(self.replay, self.clock, self._replay_sink).start()
            if self.config.hindsight_events:
                self._spawn_thread(self._hindsight, "hindsight-events")
        return self

    def set_calibration(self, path: Path) -> None:
        """Make cal.json at ``path`` the active calibration (the estimator restarts with it)."""
        data = load_calibration(path)
        self.calibration, self.calibration_path = data, Path(path)
        if self.worker is not None:
            self.worker.set_calibration(data)

    def _spawn_thread(self, target: Callable[[], None], name: str) -> None:
        t = threading.Thread(target=target, name=name, daemon=True)
        t.start()
        self._threads.append(t)

    def stop(self) -> None:
        """Stop sources, drain the dispatcher, close the recording, stop the worker. Idempotent."""
        if self._stopping.is_set():
            return
        with self._sources_lock:
            sources = list(self.sources.values())
        for src in sources:
            src.stop()
        if self.feeder is not None:
            self.feeder.stop()
        deadline = time.monotonic() + 3.0
        while not self._ingest.empty() and time.monotonic() < deadline and self._threads:
            time.sleep(0.01)  # let the dispatcher write what was received
        self._stopping.set()
        self._scene_wake.set()
        for t in self._threads:
            t.join(2.0)
        if self.recorder is not None:
            self.recorder.close()
            if self.library is not None and self.flight_id is not None:
                if self.recorder.packets == 0:  # nothing was heard: no flight to keep
                    self.library.delete(self.flight_id)
                    self.recorder.path.unlink(missing_ok=True)
                else:
                    self._update_library(status="complete")
        if self.worker is not None:
            self.worker.stop()
        if self.forwarder is not None:
            self.forwarder.close()
        if self.library is not None:
            self.library.close()

    # -- sources -----------------------------------------------------------------------------------
    def _sink(self, packets: list[Packet]) -> bool:
        try:
            self._ingest.put_nowait(packets)
            return True
        except queue.Full:
            return False

    def _replay_sink(self, packets: list[Packet]) -> None:
        while not self._stopping.is_set():
            try:
                self._ingest.put(packets, timeout=0.2)
                return
            except queue.Full:
                continue

    def add_source(self, conn: str) -> dict:
        """Open a live source (POST /api/sources). ValueError/OSError with the reason."""
        if self.mode == "replay":
            raise ValueError("this station is replaying a recording; live sources cannot be added")
        spec = parse_conn(conn)
        if spec.kind == "tlog":
            raise ValueError(f"source '{conn}': a .tlog is replayed with 'apogee replay', not added live")
        with self._sources_lock:
            source_id = self._next_source_id
            self._next_source_id += 1
        src = open_source(spec, source_id=source_id, sink=self._sink)
        with self._sources_lock:
            self.sources[source_id] = src
        return src.status()

    def remove_source(self, source_id: int) -> bool:
        with self._sources_lock:
            src = self.sources.pop(source_id, None)
        if src is None:
            return False
        src.stop()
        return True

    # -- dispatcher --------------------------------------------------------------------------------
    def _dispatch_loop(self) -> None:
        get = self._ingest.get
        while not (self._stopping.is_set() and self._ingest.empty()):
            try:
                packets = get(timeout=0.1)
            except queue.Empty:
                continue
            for p in packets:
                self._dispatch(p)

    def _dispatch(self, p: Packet) -> None:
        now = p.recv_time_s
        if self.mode == "live":  # (a replay re-sends packets after a seek: no duplicate check there)
            key = (p.system_id, p.component_id, p.seq, p.msg_id, hash(p.raw))
            if not self.dedup.is_new(key, now):
                return
        self.dispatched += 1
        if self.mode == "replay":
            # A seek (or a record the file lost, already counted as bad bytes): the sequence
            # jumps there, which is not radio loss.
            if p.record_index != self._replay_next_record:
                self.link.resync()
            self._replay_next_record = p.record_index + 1
        self.link.observe(p.system_id, p.component_id, p.seq, len(p.raw), now)
        if self.recorder is not None:
            self.recorder.put(p.raw, now)
        if self.forwarder is not None:
            self.forwarder.send(p.raw)
        msg = p.msg
        mtype = msg.get_type()
        if mtype == "RADIO_STATUS":
            self.link.radio.update(msg, now)
            return
        if mtype == "NAMED_VALUE_FLOAT":
            self._onboard_value(msg)
        sample = self.decoder.decode(msg, recv_time_s=now)
        if sample is None:
            return
        if isinstance(sample, GpsSample):
            self._gps = {
                "fix_type": sample.fix_type,
                "satellites": sample.satellites,
                "lat_deg": sample.lat_deg,
                "lon_deg": sample.lon_deg,
                "alt_m": sample.alt_m,
            }
        if self.mode == "live":
            self.history.append(sample)
            if isinstance(sample, ImuSample):
                self.calibration_live.add(sample)  # raw, before any calibration correction

    def _onboard_value(self, msg) -> None:
        """The flight computer's own estimate (replay.importers' reference stream) into :attr:`onboard`."""
        vehicle = self.decoder.vehicle
        if vehicle is not None and msg.get_srcSystem() != vehicle[0]:
            return
        ref = decode_reference_message(msg)
        if ref is not None:
            self.onboard.add(*ref)

    # -- worker callbacks --------------------------------------------------------------------------
    def _on_state(self, state, recv_time_s: float, extras: dict) -> None:
        self._latest = (state, recv_time_s, extras)
        clock = self.clock
        if clock is not None and clock.as_fast_as_possible:
            clock.advance_to(state.time_s)
        detected = extras.get("rocket_axis_b")
        if self.config.rocket_axis_b is None and detected is not None and math.hypot(*detected) > 0.5:
            self._axis_b = tuple(detected)  # the estimator's, once it has found it on the pad
        max_alt = extras.get("max_altitude_m")
        if max_alt is not None and math.isfinite(max_alt):
            self.max_altitude_m = (
                max_alt if self.max_altitude_m is None else max(self.max_altitude_m, max_alt)
            )
        vehicle_q = self.decoder.vehicle_q_nb
        if self.hub is not None:
            age = self._sample_age_s(recv_time_s)
            liftoff = self.events.get("liftoff_s")
            frame = functools.partial(  # built only if a client sends it (most are decimated away)
                state_frame,
                state,
                rocket_axis_b=self._axis_b or (1.0, 0.0, 0.0),
                max_altitude_m=max_alt if max_alt is not None and math.isfinite(max_alt) else None,
                liftoff_s=liftoff if liftoff is not None and liftoff <= state.time_s else None,
                gps=self._gps,
                link=self._link_brief,
                sample_age_s=age,
                vehicle_q_nb=vehicle_q,
                onboard=self.onboard.at(state.time_s),
            )
            self.hub.publish_lazy("state", frame)
        if self.scene is not None:
            self._scene_slot = (state, vehicle_q)
            self._scene_wake.set()

    def _sample_age_s(self, recv_time_s: float) -> float | None:
        """Age of the newest sample: live, since it was received (wall clock); in replay, how far the
        newest sample released lies behind the replay cursor (vehicle time; a gap in the recording
        shows as a growing age, as it would have live)."""
        clock = self.clock
        if clock is None:
            return time.time() - recv_time_s if math.isfinite(recv_time_s) else None
        cursor = clock.cursor_s
        n = self.history.count_until(cursor)
        return None if n <= self.history.base else max(0.0, cursor - self.history.time_of(n - 1))

    def _on_events(self, events: dict) -> None:
        self.events = events
        for k, v in events.items():
            if v not in (None, []) and self.known_events.get(k) in (None, []):
                self.known_events[k] = v
        if self.hub is not None:
            self.hub.publish(events_frame(events))

    def _on_reset(self) -> None:
        self._latest = None
        self.events = {}
        if self.hub is not None:
            self.hub.clear("state")
        if self.scene is not None:
            self._scene_slot = None
            try:
                self.scene.reset()
            except Exception:
                self.scene_errors += 1

    # -- publishers --------------------------------------------------------------------------------
    def _scene_loop(self) -> None:
        period = 1 / 60
        while not self._stopping.is_set():
            self._scene_wake.wait(0.5)
            self._scene_wake.clear()
            item, self._scene_slot = self._scene_slot, None
            if item is None or self.scene is None:
                continue
            t0 = time.monotonic()
            try:
                axis = self._axis_b
                if axis is not None and axis != self._scene_axis_b:
                    self._scene_axis_b = axis
                    self.scene.set_rocket_axis(axis)
                self.scene.update(item[0], vehicle_q_nb=item[1])
            except Exception:
                self.scene_errors += 1
            time.sleep(max(0.0, period - (time.monotonic() - t0)))

    def _housekeeping_loop(self) -> None:
        last_library = 0.0
        while not self._stopping.wait(0.2):
            self._link_brief = self._link_summary()
            if self.clock is not None and self.hub is not None:
                self._check_clock()
                self.hub.publish(replay_frame(self.replay_snapshot()))
            now = time.monotonic()
            if self.recorder is not None and now - last_library >= 1.0:
                last_library = now
                with contextlib.suppress(Exception):
                    self._update_library()

    def _update_library(self, status: str | None = None) -> None:
        duration = (utc_now() - self.started_utc).total_seconds()
        self.library.update(
            self.flight_id,
            duration_s=duration,
            max_altitude_m=self.max_altitude_m,
            packets=self.recorder.packets,
            status=status,
        )

    def _link_summary(self) -> dict:
        snap = self.link.snapshot(vehicle=self.decoder.vehicle)
        statuses = self._source_statuses()
        return {
            "packets": snap["packets"],
            "loss_pct": snap["loss_pct"],
            "lost": snap["lost"],
            "bad_bytes": sum(s["bad_bytes"] for s in statuses),
            "bad_crc": sum(s["bad_crc"] for s in statuses),
            "drops": sum(s["drops"] for s in statuses),
            "duplicates": self.dedup.duplicates,
            "rssi": snap["rssi"],
            "remrssi": snap["remrssi"],
            "last_packet_age_s": snap["last_packet_age_s"],
        }

    # -- replay control ----------------------------------------------------------------------------
    def _require_clock(self) -> ReplayClock:
        if self.clock is None:
            raise LookupError("this station is live; replay control needs 'apogee replay' or a .tlog source")
        return self.clock

    def _replay_limit(self) -> int:
        clock = self.clock
        if clock.as_fast_as_possible and not clock.paused:
            return len(self.history)
        return self.history.count_until(clock.cursor_s)

    def _replay_wait(self, next_index: int) -> None:
        clock = self.clock
        if next_index >= len(self.history):
            clock.wait_for_change(0.1)
            return
        wait_s = clock.wall_time_until(self.history.time_of(next_index))
        clock.wait_for_change(min(0.02, max(0.001, wait_s)))

    def _check_clock(self) -> None:
        """After a seek (or play from the end): derived state is rebuilt for the new cursor."""
        clock = self.clock
        with self._clock_lock:
            gen = clock.generation
            if gen == self._clock_gen:
                return
            self._clock_gen = gen
            self.decoder = Decoder()  # its per-stream time order starts over at the new cursor
            self.onboard.reset()
            if self.worker is not None:
                self.worker.seek(self.history.count_until(clock.cursor_s))

    def _after_control(self) -> dict:
        self._check_clock()
        snap = self.replay_snapshot()
        if self.hub is not None:
            self.hub.publish(replay_frame(snap))
        return snap

    def play(self) -> dict:
        self._require_clock().play()
        return self._after_control()

    def pause(self) -> dict:
        self._require_clock().pause()
        return self._after_control()

    def seek(self, time_s: float) -> dict:
        self._require_clock().seek(time_s)
        return self._after_control()

    def set_speed(self, speed: float | str) -> dict:
        self._require_clock().set_speed(speed)
        return self._after_control()

    def jump(self, event: str, *, lead_s: float = 0.0) -> dict:
        self._require_clock().jump(event, self.jump_events(), lead_s=lead_s)
        return self._after_control()

    def jump_events(self) -> dict:
        """Events to jump to: the headless estimate's for the whole file, else what was seen live."""
        merged = dict(self.known_events)
        if self.hindsight:
            merged.update({k: v for k, v in self.hindsight.items() if v not in (None, [])})
        return merged

    def replay_snapshot(self) -> dict | None:
        if self.clock is None:
            return None
        snap = self.clock.snapshot()
        snap["file"] = str(self.replay_file)
        return snap

    def _hindsight(self) -> None:
        try:
            from estimator.run import run
            from replay.mavio.decode import read_sensor_log

            estimate = run(read_sensor_log(self.replay_file))
            events = estimate.events
            self.hindsight = events.to_dict() if hasattr(events, "to_dict") else dict(events)
        except Exception as exc:  # the live events still work; say why these are missing
            self.hindsight_note = f"{type(exc).__name__}: {exc}"

    # -- status ------------------------------------------------------------------------------------
    def _source_statuses(self) -> list[dict]:
        if self.feeder is not None:
            return [self.feeder.status()]
        with self._sources_lock:
            sources = list(self.sources.values())
        return [s.status() for s in sources]

    @property
    def latest_state(self):
        return None if self._latest is None else self._latest[0]

    def status(self) -> dict:
        vehicle = self.decoder.vehicle
        state = self.latest_state
        others = dict(self.decoder.stats.others)  # copied at once: the dispatcher may add to it
        return {
            "mode": self.mode,
            "sources": self._source_statuses(),
            "link": self.link.snapshot(vehicle=vehicle) | self._link_summary(),
            "vehicle": {
                "system_id": None if vehicle is None else vehicle[0],
                "component_id": None if vehicle is None else vehicle[1],
                "others": [
                    {"system_id": s, "component_id": c, "messages": n} for (s, c), n in sorted(others.items())
                ],
            },
            "phase": None if state is None else str(state.phase),
            "time_s": None if state is None else state.time_s,
            "viser_port": self.viser_port,
            "calibration": None if self.calibration_path is None else str(self.calibration_path),
            "replay": self.replay_snapshot(),
            "events": self.events,
            "recording": None
            if self.recorder is None
            else self.recorder.status() | {"flight_id": self.flight_id},
            "forward": None if self.forwarder is None else self.forwarder.status(),
            "worker": None if self.worker is None else self.worker.status(),
            "samples": len(self.history),
            "gps": self._gps,
            "max_altitude_m": self.max_altitude_m,
        }
