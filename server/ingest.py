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
"""

from __future__ import annotations

import queue
import threading
import time

from estimator.samples import GpsSample, ImuSample
from replay.importers import decode_reference_message
from replay.mavio.decode import Decoder
from replay.mavio.sanity import SampleScreen
from replay.recovery import is_good_fix
from server.calibration_live import LiveCalibration
from server.framing import Packet
from server.link import DuplicateFilter, LinkQuality
from server.onboard import OnboardTrack
from server.recorder import Recorder
from server.sources import Forwarder, Source, open_source, parse_conn
from server.worker import SampleHistory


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
        self.decoder = Decoder()
        self.screen = SampleScreen()
        self.onboard = OnboardTrack()
        self.calibration_live = LiveCalibration()
        self.sources: dict[int, Source] = {}
        self.gps: dict | None = None
        """The newest GPS fix (fix type, satellites, position) for the frames and the status."""
        self.first_fix: dict | None = None
        """The first good (3D) fix: the pad until the estimator has its own origin."""
        self.dispatched = 0
        self._queue: queue.Queue[list[Packet]] = queue.Queue(maxsize=queue_reads)
        self._next_source_id = 1
        self._sources_lock = threading.Lock()
        self._stopping = threading.Event()
        self._thread = threading.Thread(target=self._dispatch_loop, name="dispatcher", daemon=True)
        self._replay_next_record = 0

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
        """After a replay seek: the decoder's per-stream time order and the onboard track start over."""
        self.decoder = Decoder()
        self.screen.restart()
        self.onboard.reset()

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
            if not self.dedup.is_new(key, now):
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
        if mtype == "NAMED_VALUE_FLOAT":
            self._onboard_value(msg)
        sample = self.decoder.decode(msg, recv_time_s=now)
        if sample is None:
            return
        for s in self.screen.admit(sample):
            self._use(s)

    def _use(self, sample) -> None:
        """A decoded sample the screen let through: the GPS shown, the history, the calibration."""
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
        if self.history is not None:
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
