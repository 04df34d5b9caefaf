"""Ingest: packets from the sources (or a replay) → de-duplicated, counted, recorded, forwarded, decoded.

The station's receive side, threads of the main process each with one job:

* one receive thread per live source: read, parse, queue (``server.sources``);
* the dispatcher thread (:class:`Ingest`): duplicate suppression, link counters, recording (a
  queue to the recorder thread), forwarding, decoding into samples, screened
  (:class:`replay.mavio.sanity.SampleScreen`: a time far ahead of the vehicle's clock, a value no
  sensor gives — counted, never passed on) and appended to the
  :class:`~server.worker.SampleHistory` the estimator worker is fed from. It also keeps what the
  publishers show beside the estimate: the newest GPS fix, the vehicle's own attitude
  (``decoder.vehicle_q_nb``), the flight computer's own estimate (:class:`~server.onboard.OnboardTrack`),
  and the raw IMU samples of the guided calibration (:class:`~server.calibration_live.LiveCalibration`).

In a replay the raw packets come from :class:`server.replay_control.ReplayFeeder` at the replay
clock's pace (no duplicate check: a seek re-sends packets; the history is the file's, decoded once).

Vehicles: each (system, component) that sends IMU is one :class:`VehicleFeed` (its decoder, screen,
GPS fix, onboard track, :class:`~replay.mavio.input_check.InputCheck` and, live, its sample
history). The *primary* vehicle is the first to send IMU — the one vehicle of every contract that
names no vehicle (``/api/status`` ``vehicle``, state frames without a ``vehicle`` field); up to
:data:`MAX_VEHICLES` − 1 others get feeds of their own (:attr:`Ingest.others`), the rest are
counted in :attr:`Ingest.refused`.
"""

from __future__ import annotations

import queue
import threading
import time

from estimator.samples import GpsSample, ImuSample
from replay.importers import decode_reference_message
from replay.mavio.decode import IMU_TYPES, Decoder
from replay.mavio.input_check import InputCheck
from replay.mavio.sanity import SampleScreen
from replay.recovery import is_good_fix
from server.calibration_live import LiveCalibration
from server.framing import Packet
from server.link import DuplicateFilter, LinkQuality
from server.onboard import OnboardTrack
from server.recorder import Recorder
from server.sources import Forwarder, Source, open_source, parse_conn
from server.worker import SampleHistory

MAX_VEHICLES = 4
"""Vehicles estimated at once (the primary and up to three others): one estimator process each."""
_IMU = frozenset(IMU_TYPES)


class VehicleFeed:
    """One vehicle's side of the dispatcher: decoded, screened, its newest GPS fix and input check.

    Args:
        decoder: the vehicle's decoder (the primary's picks the first sender of IMU).
        history: where its samples go (live); None in a replay (the file's history is fed).
    """

    def __init__(self, decoder: Decoder, history: SampleHistory | None) -> None:
        self.decoder = decoder
        self.history = history
        self.screen = SampleScreen()
        self.onboard = OnboardTrack()
        self.check = InputCheck()
        self.gps: dict | None = None
        """The newest GPS fix (fix type, satellites, position) for the frames and the status."""
        self.first_fix: dict | None = None
        """The first good (3D) fix: the pad until the estimator has its own origin."""
        self.on_imu = None
        """Called with each IMU sample that reaches the history (the primary's live calibration)."""

    @property
    def key(self) -> tuple[int, int] | None:
        """(system id, component id), once known."""
        return self.decoder.vehicle

    def take(self, msg, mtype: str, sender: tuple[int, int], sample) -> None:
        """A message of this vehicle, ``sample`` what its decoder made of it (or None)."""
        if mtype == "HEARTBEAT" and sender == self.decoder.vehicle:
            self.check.heartbeat(msg.type, msg.autopilot)
        if sample is None:
            return
        for s in self.screen.admit(sample):
            self._use(s)

    def onboard_value(self, msg) -> None:
        """The flight computer's own estimate (replay.importers' reference stream) into :attr:`onboard`."""
        ref = decode_reference_message(msg)
        if ref is not None:
            self.onboard.add(*ref)

    def _use(self, sample) -> None:
        """A decoded sample the screen let through: the GPS shown, the input check, the history."""
        if isinstance(sample, GpsSample):
            self.gps = {
                "fix_type": sample.fix_type,
                "satellites": sample.satellites,
                "lat_deg": sample.lat_deg,
                "lon_deg": sample.lon_deg,
                "alt_m": sample.alt_m,
                "time_s": sample.time_s,
            }
            if self.first_fix is None and is_good_fix(self.gps):
                self.first_fix = self.gps
        elif isinstance(sample, ImuSample):
            self.check.imu(sample.time_s)
        if self.history is not None:
            self.history.append(sample)
            if self.on_imu is not None and isinstance(sample, ImuSample):
                self.on_imu(sample)

    def restart(self) -> None:
        """After a replay seek: time order, screen and onboard track start over, on the same vehicle."""
        vehicle = self.decoder.vehicle
        self.decoder = (
            Decoder() if vehicle is None else Decoder(system_id=vehicle[0], component_id=vehicle[1])
        )
        self.screen.restart()
        self.onboard.reset()
        self.check.restart()


class Ingest:
    """The dispatcher and what it feeds. Live: ``history`` gets every decoded sample; replay: None.

    Args:
        live: a live session (duplicate check, sources may be added) or a replay (neither).
        history: where decoded samples go (live); None in a replay (the file's history is fed).
        recorder: the session tlog (live, when recording), or None.
        forwarder: ``--out`` (raw packets unchanged), or None.
        queue_reads: bound of the receive queue, in reads (a read is a list of packets).
    """

    def __init__(
        self,
        *,
        live: bool,
        history: SampleHistory | None,
        recorder: Recorder | None = None,
        forwarder: Forwarder | None = None,
        queue_reads: int = 100_000,
    ) -> None:
        self.live = live
        self.history = history
        self.recorder = recorder
        self.forwarder = forwarder
        self.link = LinkQuality()
        self.dedup = DuplicateFilter()
        self.calibration_live = LiveCalibration()
        self.primary = VehicleFeed(Decoder(), history)
        """The first vehicle to send IMU (``decoder``, ``gps``, … below are its)."""
        self.primary.on_imu = self.calibration_live.add  # raw, before any calibration correction
        self.others: dict[tuple[int, int], VehicleFeed] = {}
        """The other vehicles that send IMU, in the order they were first heard (≤ MAX_VEHICLES − 1)."""
        self.refused: dict[tuple[int, int], int] = {}
        """Senders of IMU beyond :data:`MAX_VEHICLES`: their messages, not estimated."""
        self._heartbeats: dict[tuple[int, int], tuple[int, int]] = {}
        """The newest HEARTBEAT (type, autopilot) of each sender (≤ 64): a vehicle's first one may
        come before its first IMU message, when it is not yet known to be a vehicle."""
        self.sources: dict[int, Source] = {}
        self.dispatched = 0
        self._queue: queue.Queue[list[Packet]] = queue.Queue(maxsize=queue_reads)
        self._next_source_id = 1
        self._sources_lock = threading.Lock()
        self._stopping = threading.Event()
        self._thread = threading.Thread(target=self._dispatch_loop, name="dispatcher", daemon=True)
        self._replay_next_record = 0

    # -- the primary vehicle's feed, by the names the publishers and the status use -----------------
    @property
    def decoder(self) -> Decoder:
        return self.primary.decoder

    @property
    def screen(self) -> SampleScreen:
        return self.primary.screen

    @property
    def onboard(self) -> OnboardTrack:
        return self.primary.onboard

    @property
    def check(self) -> InputCheck:
        return self.primary.check

    @property
    def gps(self) -> dict | None:
        return self.primary.gps

    @property
    def first_fix(self) -> dict | None:
        return self.primary.first_fix

    def feeds(self) -> list[VehicleFeed]:
        """Every vehicle's feed, the primary first."""
        return [self.primary, *list(self.others.values())]

    def add_vehicle(self, key: tuple[int, int]) -> VehicleFeed | None:
        """The feed of another vehicle (made now if new; a replay makes those of its file up front);
        None beyond :data:`MAX_VEHICLES` or for the primary."""
        feed = self.others.get(key)
        if feed is not None or key == self.primary.key:
            return feed
        if 1 + len(self.others) >= MAX_VEHICLES:
            self.refused[key] = self.refused.get(key, 0) + 1
            return None
        history = SampleHistory() if self.history is not None else None
        feed = VehicleFeed(Decoder(system_id=key[0], component_id=key[1]), history)
        if key in self._heartbeats:
            feed.check.heartbeat(*self._heartbeats[key])
        self.others = {**self.others, key: feed}  # replaced whole: readers iterate without a lock
        return feed

    # -- lifecycle ---------------------------------------------------------------------------------
    def start(self) -> Ingest:
        self._thread.start()
        return self

    def stop_sources(self) -> None:
        with self._sources_lock:
            sources = list(self.sources.values())
        for src in sources:
            src.stop()

    def stop(self, drain_s: float = 3.0) -> None:
        """Let the dispatcher write what was received (≤ ``drain_s``), then stop it (sources first)."""
        deadline = time.monotonic() + drain_s
        while not self._queue.empty() and time.monotonic() < deadline and self._thread.is_alive():
            time.sleep(0.01)
        self._stopping.set()
        if self._thread.is_alive():
            self._thread.join(2.0)

    # -- sources -----------------------------------------------------------------------------------
    def sink(self, packets: list[Packet]) -> bool:
        """A receive thread's read (never blocks: False when the queue is full, counted as a drop)."""
        try:
            self._queue.put_nowait(packets)
            return True
        except queue.Full:
            return False

    def sink_blocking(self, packets: list[Packet]) -> None:
        """The replay feeder's read (waits for room: a replay loses nothing)."""
        while not self._stopping.is_set():
            try:
                self._queue.put(packets, timeout=0.2)
                return
            except queue.Full:
                continue

    def add_source(self, conn: str) -> dict:
        """Open a live source (POST /api/sources). ValueError/OSError with the reason."""
        if not self.live:
            raise ValueError("this station is replaying a recording; live sources cannot be added")
        spec = parse_conn(conn)
        if spec.kind == "tlog":
            raise ValueError(f"source '{conn}': a .tlog is replayed with 'apogee replay', not added live")
        with self._sources_lock:
            source_id = self._next_source_id
            self._next_source_id += 1
        src = open_source(spec, source_id=source_id, sink=self.sink)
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

    def source_statuses(self) -> list[dict]:
        with self._sources_lock:
            sources = list(self.sources.values())
        return [s.status() for s in sources]

    def restart_decoding(self) -> None:
        """After a replay seek: each vehicle's per-stream time order and onboard track start over."""
        for feed in self.feeds():
            feed.restart()

    # -- dispatcher --------------------------------------------------------------------------------
    def _dispatch_loop(self) -> None:
        get = self._queue.get
        while not (self._stopping.is_set() and self._queue.empty()):
            try:
                packets = get(timeout=0.1)
            except queue.Empty:
                continue
            for p in packets:
                self._dispatch(p)

    def _dispatch(self, p: Packet) -> None:
        now = p.recv_time_s
        if self.live:  # (a replay re-sends packets after a seek: no duplicate check there)
            key = (p.system_id, p.component_id, p.seq, p.msg_id, hash(p.raw))
            if not self.dedup.is_new(key, now, p.source_id):
                return
        else:
            # A seek (or a record the file lost, already counted as bad bytes): the sequence
            # jumps there, which is not radio loss.
            if p.record_index != self._replay_next_record:
                self.link.resync()
            self._replay_next_record = p.record_index + 1
        self.dispatched += 1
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
        sender = (p.system_id, p.component_id)
        if mtype == "HEARTBEAT" and (sender in self._heartbeats or len(self._heartbeats) < 64):
            self._heartbeats[sender] = (msg.type, msg.autopilot)
        if mtype == "NAMED_VALUE_FLOAT":
            feed = self._feed_of_system(sender[0])
            if feed is not None:
                feed.onboard_value(msg)
        primary = self.primary
        sample = primary.decoder.decode(msg, recv_time_s=now)  # (it counts the other senders)
        vehicle = primary.decoder.vehicle
        if vehicle is None or sender == vehicle:
            if vehicle is not None and primary.check.mav_type is None and vehicle in self._heartbeats:
                primary.check.heartbeat(*self._heartbeats[vehicle])  # heard before it sent IMU
            primary.take(msg, mtype, sender, sample)
            return
        feed = self.others.get(sender)
        if feed is None:
            if sender in self.refused:
                self.refused[sender] += 1
                return
            if mtype not in _IMU:
                return
            feed = self.add_vehicle(sender)  # (None beyond MAX_VEHICLES: counted in refused)
            if feed is None:
                return
        feed.take(msg, mtype, sender, feed.decoder.decode(msg, recv_time_s=now))

    def _feed_of_system(self, system_id: int) -> VehicleFeed | None:
        """Whose onboard estimate a reference stream of ``system_id`` is: the primary's while it is
        not known or of that system, else the first other vehicle of that system."""
        vehicle = self.primary.decoder.vehicle
        if vehicle is None or vehicle[0] == system_id:
            return self.primary
        return next((f for k, f in self.others.items() if k[0] == system_id), None)

    # -- link --------------------------------------------------------------------------------------
    def link_summary(self, statuses: list[dict]) -> dict:
        """The link counters the state frames carry (``statuses``: the sources', or the replay feeder's)."""
        snap = self.link.snapshot(vehicle=self.decoder.vehicle)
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
