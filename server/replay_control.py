"""Replay control: a tlog decoded once, released at the replay clock's pace, and the events to jump to.

A replay is the live station with a :class:`ReplayFeeder` in place of the sources: the tlog is
decoded once at start (:class:`ReplayData`), its samples feed the estimator worker as the shared
:class:`~replay.clock.ReplayClock` passes them, and its raw packets go through the dispatcher at
the same pace (link counters, vehicle attitude, GPS status behave as live).
:class:`ReplayControl` owns the clock (one cursor shared by every browser: play, pause, seek,
speed, jump), the feeder, and the events of the headless estimate of the whole file
(:class:`~server.headless_events.HeadlessEvents`, a spawned process).
"""

from __future__ import annotations

import bisect
import math
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from estimator.samples import ImuSample
from replay.clock import ReplayClock
from replay.mavio.decode import IMU_TYPES, Decoder
from replay.mavio.sanity import SampleScreen
from replay.mavio.tlog import FileTooBig, TlogStats, read_tlog, why_not_a_file
from server.framing import Packet, PacketParser
from server.headless_events import HeadlessEvents
from server.ingest import MAX_VEHICLES
from server.worker import SampleHistory

KEEP_FREE_BYTES = 256 * 1024 * 1024
"""Memory a replay's loading leaves the machine (:meth:`ReplayData.load`)."""


def available_memory_bytes() -> int | None:
    """The machine's memory available to new allocations (Linux ``MemAvailable``), None where unknown."""
    try:
        with open("/proc/meminfo") as f:
            for line in f:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except (OSError, ValueError, IndexError):
        return None
    return None


def _check_memory(path: Path, held: int, keep_free_bytes: int) -> None:
    free = available_memory_bytes()
    if free is not None and free < keep_free_bytes:
        raise FileTooBig(
            path,
            path.stat().st_size,
            f"replaying holds every packet: {held:,} held, {free / 1e6:.0f} MB of memory left; "
            "'apogee estimate' reads a file of any size",
        )


@dataclass(slots=True)
class ReplayData:
    """A tlog decoded for replay: raw packets with their vehicle time, and the vehicle's samples."""

    path: Path
    raws: list[bytes]
    packet_time_s: list[float]
    """Vehicle time of each packet: the latest IMU time at or before it (non-decreasing)."""
    samples: list[Any]
    """The vehicle's samples the screen let through (:class:`~replay.mavio.sanity.SampleScreen`)."""
    sample_time_s: list[float]
    stats: TlogStats
    screen: SampleScreen
    others: dict[tuple[int, int], tuple[list[Any], list[float]]] = field(default_factory=dict)
    """The other vehicles that send IMU (≤ ``MAX_VEHICLES`` − 1, in the order first heard): their
    screened samples and, for each, the replay clock's time (the primary's newest IMU time) where
    it lies in the file — what the clock releases them by."""

    @staticmethod
    def load(path: Path, *, keep_free_bytes: int = KEEP_FREE_BYTES) -> ReplayData:
        """Read a tlog for replay: every packet and sample is held (seeks go anywhere).

        Raises:
            FileTooBig: holding it would leave the machine less than ``keep_free_bytes`` of memory
                (checked as it is read, every 65,536 packets: one line, before the kernel's
                out-of-memory killer picks a process), or an allocation failed.
        """
        path = Path(path)
        if (why := why_not_a_file(path)) is not None:
            raise ValueError(f"replay file {path}: {why}")
        stats = TlogStats()
        decoder = Decoder()
        screen = SampleScreen()
        raws: list[bytes] = []
        ptimes: list[float] = []
        samples: list[Any] = []
        stimes: list[float] = []
        t_imu = -math.inf
        others: dict[tuple[int, int], tuple[Decoder, SampleScreen, list, list]] = {}
        try:  # (every packet is held for seeks: a file of tens of millions of them may not fit)
            for record in read_tlog(path, stats=stats):
                msg = record.msg
                sample = decoder.decode(msg)
                raws.append(record.raw)
                if not len(raws) & 0xFFFF:
                    _check_memory(path, len(raws), keep_free_bytes)
                for s in () if sample is None else screen.admit(sample):
                    if isinstance(s, ImuSample):  # (a forged time is never the replay clock's)
                        t_imu = max(t_imu, s.time_s)
                    samples.append(s)
                    stimes.append(t_imu)
                ptimes.append(t_imu)
                sender = (msg.get_srcSystem(), msg.get_srcComponent())
                if decoder.vehicle is not None and sender != decoder.vehicle:
                    other = others.get(sender)
                    if other is None and msg.get_type() in _IMU and 1 + len(others) < MAX_VEHICLES:
                        other = others[sender] = (
                            Decoder(system_id=sender[0], component_id=sender[1]),
                            SampleScreen(),
                            [],
                            [],
                        )
                    if other is not None:
                        decoded = other[0].decode(msg)
                        for s in () if decoded is None else other[1].admit(decoded):
                            other[2].append(s)
                            other[3].append(t_imu)
        except MemoryError as exc:
            raise FileTooBig(path, path.stat().st_size, str(exc) or "out of memory") from None
        if not math.isfinite(t_imu):
            raise ValueError(
                f"replay file {path}: no IMU messages of a vehicle ({stats.messages} messages read)"
            )
        first = next(t for t in ptimes if math.isfinite(t))
        ptimes = [first if not math.isfinite(t) else t for t in ptimes]
        stimes = [first if not math.isfinite(t) else t for t in stimes]
        other_samples = {
            key: (o[2], [first if not math.isfinite(t) else t for t in o[3]])
            for key, o in others.items()
            if o[2]
        }
        return ReplayData(path, raws, ptimes, samples, stimes, stats, screen, other_samples)


_IMU = frozenset(IMU_TYPES)


class ReplayFeeder:
    """Releases a replay's raw packets to the dispatcher as the clock passes them."""

    def __init__(self, data: ReplayData, clock: ReplayClock, sink: Callable[[list[Packet]], None]) -> None:
        self.data = data
        self.clock = clock
        self._sink = sink
        self.parser = PacketParser(source_id=0, datagrams=True)  # each tlog record is one packet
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
        if self._thread.is_alive():  # (a station whose start failed stops a feeder never started)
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


class ReplayControl:
    """The replay's clock, feeder and jump targets.

    Args:
        data: the decoded file.
        speed, paused: how the replay starts.
        sink: where the feeder releases raw packets (the dispatcher's blocking sink).
        on_seek: called with the number of samples before the new cursor after a seek (or a play
            from the end): derived state is rebuilt there (decoder, onboard track, estimator).
        headless_events: estimate the whole file headless in a spawned process (jump targets,
            the plots' whole flight).
        on_headless: called (on the headless estimate's thread) once its events and plot columns
            are there.
    """

    def __init__(
        self,
        data: ReplayData,
        *,
        speed: float | str = 1.0,
        paused: bool = False,
        sink: Callable[[list[Packet]], None],
        on_seek: Callable[[int], None],
        headless_events: bool = True,
        on_headless: Callable[[], None] | None = None,
    ) -> None:
        self.data = data
        self.history = SampleHistory(data.samples, data.sample_time_s)
        self.other_histories = {key: SampleHistory(*pair) for key, pair in data.others.items()}
        """The other vehicles' samples, on the replay clock's time axis."""
        times = data.packet_time_s
        # Held at the start until the estimator worker is ready (its kernels loaded): the flight
        # is not played to a page that would see only a catch-up blur of its first seconds.
        self.clock = ReplayClock(times[0], times[-1], speed=speed, paused=paused, held=True)
        self.feeder = ReplayFeeder(data, self.clock, sink)
        self.headless = HeadlessEvents(data.path, on_ready=on_headless) if headless_events else None
        self._on_seek = on_seek
        self._generation = self.clock.generation
        self._lock = threading.Lock()

    def start(self) -> ReplayControl:
        self.feeder.start()
        if self.headless is not None:
            self.headless.start()
        return self

    def stop(self) -> None:
        self.feeder.stop()
        if self.headless is not None:
            self.headless.stop()

    # -- what the estimator worker may be fed ------------------------------------------------------
    def worker_limit(self, history: SampleHistory | None = None) -> int:
        """How many samples the worker may have: up to the cursor (all, as fast as possible).

        ``history``: another vehicle's (:attr:`other_histories`); None = the primary's."""
        history = self.history if history is None else history
        clock = self.clock
        if clock.as_fast_as_possible and not clock.paused:
            return len(history)
        return history.count_until(clock.cursor_s)

    def worker_wait(self, next_index: int, history: SampleHistory | None = None) -> None:
        """Sleep until sample ``next_index`` may be fed (or the clock changed)."""
        history = self.history if history is None else history
        clock = self.clock
        if next_index >= len(history):
            clock.wait_for_change(0.1)
            return
        wait_s = clock.wall_time_until(history.time_of(next_index))
        clock.wait_for_change(min(0.02, max(0.001, wait_s)))

    def state_made(self, time_s: float) -> None:
        """As fast as possible, the cursor is where the estimator is."""
        if self.clock.as_fast_as_possible:
            self.clock.advance_to(time_s)

    def sample_age_s(self) -> float | None:
        """How far the newest sample released lies behind the cursor (vehicle time; a gap in the
        recording shows as a growing age, as it would have live)."""
        cursor = self.clock.cursor_s
        n = self.history.count_until(cursor)
        return None if n <= self.history.base else max(0.0, cursor - self.history.time_of(n - 1))

    # -- control -----------------------------------------------------------------------------------
    def check_clock(self) -> None:
        """After a seek (or play from the end): derived state is rebuilt for the new cursor."""
        with self._lock:
            gen = self.clock.generation
            if gen == self._generation:
                return
            self._generation = gen
            self._on_seek(self.history.count_until(self.clock.cursor_s))

    def play(self) -> None:
        self.clock.play()

    def pause(self) -> None:
        self.clock.pause()

    def seek(self, time_s: float) -> None:
        self.clock.seek(time_s)

    def set_speed(self, speed: float | str) -> None:
        self.clock.set_speed(speed)

    def jump(self, event: str, seen: dict, *, lead_s: float = 0.0) -> None:
        self.clock.jump(event, self.jump_events(seen), lead_s=lead_s)

    def jump_events(self, seen: dict) -> dict:
        """Events to jump to: the headless estimate's for the whole file, else those ``seen`` live."""
        merged = dict(seen)
        headless = None if self.headless is None else self.headless.events
        if headless:
            merged.update({k: v for k, v in headless.items() if v not in (None, [])})
        return merged

    def snapshot(self) -> dict:
        snap = self.clock.snapshot()
        snap["file"] = str(self.data.path)
        return snap
