"""The ground station: ingest → estimator worker → publishers, with replay control, as one object.

:class:`Station` is a thin composition of parts each with one job:

* :class:`~server.ingest.Ingest` — sources, the dispatcher (duplicate filter, link counters,
  recorder, forwarder, decoder → samples into a :class:`~server.worker.SampleHistory`);
* :class:`~server.worker.EstimatorWorker` — the estimator in its own process;
* :class:`~server.publish.Publisher` — its states and events to the websocket hub and the scene;
* :class:`~server.replay_control.ReplayControl` (replays only) — the tlog, the replay clock and
  its feeder in place of the sources, the events of the headless estimate to jump to;
* the flight library row, the active calibration, and a housekeeping thread (link summary,
  replay frames at 5 Hz, the library row at 1 Hz);
* the other vehicles (:class:`~server.vehicles.OtherVehicles`): each vehicle after the first that
  sends IMU, with its own worker and publisher (``docs/vehicles.md``).

``start()``, then the HTTP API (``server/api``) drives it through the methods below; ``stop()``
closes everything.
"""

from __future__ import annotations

import contextlib
import threading
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from server.checkpoint_runner import CheckpointRunner
from server.frames import replay_frame
from server.ingest import Ingest
from server.library import FlightLibrary, utc_now
from server.publish import Publisher
from server.recorder import Recorder, default_flights_dir, session_path
from server.replay_control import ReplayControl, ReplayData
from server.sources import Forwarder, parse_conn
from server.vehicles import OtherVehicles, vehicle_limit, vehicle_status
from server.worker import DEFAULT_FACTORY, EstimatorWorker, SampleHistory

__all__ = ["ReplayData", "Station", "StationConfig", "load_calibration"]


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
    """Replay: the headless estimate's events of the whole file, as jump targets (a spawned process)."""


def load_calibration(path: Path) -> dict:
    """Read and check cal.json (:meth:`estimator.calibration.fit.Calibration.read_json`)."""
    from estimator.calibration.fit import Calibration

    return Calibration.read_json(path)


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
        # A live station may start without a source: the page connects one (the radio, POST /api/sources).
        self.config = config
        self.mode = "replay" if replay_file is not None else "live"
        self.replay_file = None if replay_file is None else Path(replay_file)
        self._live_conns = sources
        self._recorded_conns: list[str] = list(sources)
        self.flights_dir = Path(config.flights_dir) if config.flights_dir else default_flights_dir()
        self.calibration = None if config.calibration is None else load_calibration(config.calibration)
        self.calibration_path: Path | None = None if config.calibration is None else Path(config.calibration)
        self.ingest = Ingest(
            live=self.mode == "live",
            history=SampleHistory() if self.mode == "live" else None,
            forwarder=None if config.forward is None else Forwarder(config.forward),
            queue_reads=config.ingest_queue_reads,
        )
        self.replay: ReplayControl | None = None
        self.publisher = Publisher(self.ingest, None, rocket_axis_b=config.rocket_axis_b)
        self.library: FlightLibrary | None = None
        self.flight_id: int | None = None
        self.started_utc = utc_now()
        self.worker: EstimatorWorker | None = None
        self.checkpoints: CheckpointRunner | None = None
        self.other_checkpoints: list[CheckpointRunner] = []
        """The other vehicles' checkpoint runners (a replay's: fast seeks for each vehicle)."""
        """A replay's checkpoints over the whole file, made ahead of the cursor (fast seeks)."""
        self.viser_port: int | None = None
        self._stopping = threading.Event()
        self._switching = threading.Lock()
        """Held while :meth:`open_replay` swaps the parts (the housekeeping waits)."""
        self._housekeeping: threading.Thread | None = None
        self._started = False
        self.others = OtherVehicles(
            self._other_worker, lambda: self.publisher.pad, rocket_axis_b=config.rocket_axis_b
        )
        """The vehicles after the first (primary) that send IMU, each estimated on its own."""

    # -- wiring ----------------------------------------------------------------------------------
    def attach_hub(self, hub) -> None:
        self.publisher.attach_hub(hub)
        self.others.attach_hub(hub)

    def attach_scene(self, scene) -> None:
        self.publisher.scene = scene
        self.others.attach_scene(scene)

    def add_output(self, output) -> None:
        """One more output of every vehicle's frames beside the hub (``server.mqtt.MqttPublisher``):
        the primary's, the other vehicles' now and those heard later."""
        self.publisher.outputs.append(output)
        self.others.add_output(output)

    # -- the parts, by the names the API and the tests use ----------------------------------------
    @property
    def sources(self):
        return self.ingest.sources

    @property
    def recorder(self) -> Recorder | None:
        return self.ingest.recorder

    @property
    def calibration_live(self):
        return self.ingest.calibration_live

    @property
    def dispatched(self) -> int:
        return self.ingest.dispatched

    @property
    def history(self) -> SampleHistory:
        return self.replay.history if self.replay is not None else self.ingest.history

    @property
    def latest_state(self):
        return self.publisher.latest_state

    # -- lifecycle ---------------------------------------------------------------------------------
    def start(self) -> Station:
        if self._started:
            return self
        self._started = True
        config = self.config
        self.library = FlightLibrary(self.flights_dir)
        if self.mode == "replay":
            data = ReplayData.load(self.replay_file)
            self._make_replay(data, speed=config.speed, paused=config.start_paused)
        elif config.record:
            path = session_path(self.flights_dir, self.started_utc)
            self.ingest.recorder = Recorder(path)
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
        self.ingest.start()
        self._housekeeping = threading.Thread(
            target=self._housekeeping_loop, name="housekeeping", daemon=True
        )
        self._housekeeping.start()
        self._start_worker()
        self.others.start_workers()
        return self

    def _make_replay(self, data: ReplayData, *, speed: float | str, paused: bool) -> None:
        self.replay = ReplayControl(
            data,
            speed=speed,
            paused=paused,
            sink=self.ingest.sink_blocking,
            on_seek=self._after_seek,
            headless_events=self.config.hindsight_events,
            on_headless=self._headless_ready,
        )
        self.publisher.replay = self.replay
        self.others.from_replay(self.ingest, self.replay)

    def _start_worker(self) -> None:
        """The estimator worker over the station's samples (and, replaying, the replay started)."""
        config = self.config
        replay = self.replay
        self.worker = EstimatorWorker(
            self.history,
            on_state=self.publisher.on_state,
            on_events=self.publisher.on_events,
            on_reset=self.publisher.on_reset,
            on_ready=(lambda: None) if replay is None else self._estimator_ready,
            on_plot=self.publisher.on_plot,
            factory=config.estimator_factory,
            config=config.estimator_config,
            calibration=self.calibration,
            limit=None if replay is None else replay.worker_limit,
            wait=None if replay is None else replay.worker_wait,
            keep_history=replay is not None,
            start_method=config.worker_start_method,
            emit_period_s=config.worker_emit_period_s,
            min_emit_period_s=config.worker_min_emit_period_s,
        ).start()
        if replay is not None:
            self.checkpoints = CheckpointRunner(
                self.history,
                on_checkpoint=self.worker.store_checkpoint,
                factory=config.estimator_factory,
                config=config.estimator_config,
                calibration=self.calibration,
                start_method=config.worker_start_method,
            )
            replay.start()

    def _estimator_ready(self) -> None:
        """A replay's worker is ready: the clock goes, and the checkpoint runner starts (once; not
        before, so that its start-up does not slow the worker's, which the page is waiting for)."""
        self.replay.clock.release()
        if self.checkpoints is not None:
            self.checkpoints.start()

    def open_replay(self, path: Path) -> dict:
        """Replay another file (the library's "Replay"): the replay clock, the estimator, the
        decoder and everything derived from the old file start over; paused at the new start.

        Raises:
            LookupError: this station is live.
            ValueError: the file cannot be replayed (the old replay goes on).
        """
        self._require_replay()
        data = ReplayData.load(path)  # a bad file fails here, before anything stops
        with self._switching:
            self.replay.stop()
            self._stop_runners()
            self.worker.stop()
            self.ingest.stop(drain_s=0.0)
            self.others.stop()
            self.replay_file = Path(path)
            self.ingest = Ingest(
                live=False,
                history=None,
                forwarder=self.ingest.forwarder,
                queue_reads=self.config.ingest_queue_reads,
            )
            self.publisher.start_flight(self.ingest)
            self._make_replay(data, speed=1.0, paused=True)
            self.ingest.start()
            self._start_worker()
            self.others.start_workers()
        return self._after_control()

    def _stop_runners(self) -> None:
        for runner in [self.checkpoints, *self.other_checkpoints]:
            if runner is not None:
                runner.stop()
        self.other_checkpoints = []

    def set_calibration(self, path: Path) -> None:
        """Make cal.json at ``path`` the active calibration (the estimator restarts with it)."""
        data = load_calibration(path)
        self.calibration, self.calibration_path = data, Path(path)
        if self.worker is not None:
            self.worker.set_calibration(data)

    def stop(self) -> None:
        """Stop sources, drain the dispatcher, close the recording, stop the worker. Idempotent."""
        if self._stopping.is_set():
            return
        self.ingest.stop_sources()
        if self.replay is not None:
            self.replay.stop()
        self.ingest.stop()
        self._stopping.set()
        if self._housekeeping is not None:
            self._housekeeping.join(2.0)
        recorder = self.ingest.recorder
        if recorder is not None:
            recorder.close()
            if self.library is not None and self.flight_id is not None:
                if recorder.packets == 0:  # nothing was heard: no flight to keep
                    self.library.delete(self.flight_id)
                    recorder.path.unlink(missing_ok=True)
                else:
                    self._update_library(status="complete")
        self._stop_runners()
        if self.worker is not None:
            self.worker.stop()
        if self.ingest.forwarder is not None:
            self.ingest.forwarder.close()
        self.others.stop()
        if self.library is not None:
            self.library.close()

    # -- sources -----------------------------------------------------------------------------------
    def add_source(self, conn: str) -> dict:
        """Open a live source (POST /api/sources). ValueError/OSError with the reason."""
        added = self.ingest.add_source(conn)
        if self.library is not None and self.flight_id is not None and conn not in self._recorded_conns:
            self._recorded_conns.append(conn)  # the recording's library row names every source it had
            self.library.update(self.flight_id, source=", ".join(self._recorded_conns))
        return added

    def remove_source(self, source_id: int) -> bool:
        return self.ingest.remove_source(source_id)

    def _source_statuses(self) -> list[dict]:
        if self.replay is not None:
            return [self.replay.feeder.status()]
        return self.ingest.source_statuses()

    # -- housekeeping ------------------------------------------------------------------------------
    def _housekeeping_loop(self) -> None:
        last_library = 0.0
        while not self._stopping.wait(0.2):
            with self._switching:
                self.publisher.link_brief = self.ingest.link_summary(self._source_statuses())
                if self.worker is not None:
                    self.others.housekeeping(self.ingest, self.publisher.link_brief)
                if self.replay is not None and self.publisher.hub is not None:
                    self.replay.check_clock()
                    self.publisher.hub.publish(replay_frame(self.replay.snapshot()))
            now = time.monotonic()
            if self.ingest.recorder is not None and now - last_library >= 1.0:
                last_library = now
                with contextlib.suppress(Exception):
                    self._update_library()

    def _update_library(self, status: str | None = None) -> None:
        duration = (utc_now() - self.started_utc).total_seconds()
        self.library.update(
            self.flight_id,
            duration_s=duration,
            max_altitude_m=self.publisher.max_altitude_m,
            packets=self.ingest.recorder.packets,
            status=status,
        )

    # -- replay control ----------------------------------------------------------------------------
    def _require_replay(self) -> ReplayControl:
        if self.replay is None:
            raise LookupError("this station is live; replay control needs 'apogee replay' or a .tlog source")
        return self.replay

    def _after_seek(self, samples_before_cursor: int) -> None:
        self.ingest.restart_decoding()
        self.others.seek(self.replay.clock.cursor_s)
        if self.worker is not None:
            self.worker.seek(samples_before_cursor)
        if self.publisher.history.source != "headless":  # the whole file's: the same after a seek
            self.publisher.publish_history()

    def _headless_ready(self) -> None:
        columns = self.replay.headless.plot_columns
        if columns:
            self.publisher.on_headless(columns)

    def _after_control(self) -> dict:
        self.replay.check_clock()
        snap = self.replay.snapshot()
        if self.publisher.hub is not None:
            self.publisher.hub.publish(replay_frame(snap))
        return snap

    def play(self) -> dict:
        self._require_replay().play()
        return self._after_control()

    def pause(self) -> dict:
        self._require_replay().pause()
        return self._after_control()

    def seek(self, time_s: float) -> dict:
        self._require_replay().seek(time_s)
        return self._after_control()

    def set_speed(self, speed: float | str) -> dict:
        self._require_replay().set_speed(speed)
        return self._after_control()

    def jump(self, event: str, *, lead_s: float = 0.0) -> dict:
        self._require_replay().jump(event, self.publisher.known_events, lead_s=lead_s)
        return self._after_control()

    def jump_events(self) -> dict:
        """Events to jump to: the headless estimate's for the whole file, else what was seen live."""
        replay = self.replay
        seen = self.publisher.known_events
        return dict(seen) if replay is None else replay.jump_events(seen)

    def replay_summary(self) -> dict | None:
        """The replayed file's flight summary (its headless estimate), None until it is ready."""
        headless = None if self.replay is None else self.replay.headless
        return None if headless is None else headless.summary

    def replay_snapshot(self) -> dict | None:
        return None if self.replay is None else self.replay.snapshot()

    # -- status ------------------------------------------------------------------------------------
    def status(self) -> dict:
        ingest = self.ingest
        vehicle = ingest.decoder.vehicle
        state = self.publisher.latest_state
        statuses = self._source_statuses()
        link = ingest.link.snapshot(vehicle=vehicle)
        return {
            "mode": self.mode,
            "sources": statuses,
            "link": link | ingest.link_summary(statuses),
            "vehicle": {
                "system_id": None if vehicle is None else vehicle[0],
                "component_id": None if vehicle is None else vehicle[1],
                # from the link's capped table (32 senders, the rest in one total), not the decoder's
                "others": [
                    {"system_id": sys_id, "component_id": comp_id, "messages": s["received"]}
                    for s in link["senders"]
                    if (sys_id := s["system_id"], comp_id := s["component_id"]) != vehicle
                ],
                "others_total": link["others"],
            },
            "vehicles": self._vehicle_rows(),
            "vehicle_limit": vehicle_limit(ingest),
            "input_check": ingest.check.verdict(),
            "sanity": ingest.screen.counts.to_dict() | {"held": ingest.screen.held()},
            "phase": None if state is None else str(state.phase),
            "time_s": None if state is None else state.time_s,
            "viser_port": self.viser_port,
            "calibration": None if self.calibration_path is None else str(self.calibration_path),
            "replay": self.replay_snapshot(),
            "events": self.publisher.events,
            "recording": None
            if ingest.recorder is None
            else ingest.recorder.status() | {"flight_id": self.flight_id},
            "forward": None if ingest.forwarder is None else ingest.forwarder.status(),
            "worker": None
            if self.worker is None
            else self.worker.status()
            | {"checkpoint_runner": None if self.checkpoints is None else self.checkpoints.status()},
            "samples": len(self.history),
            "gps": ingest.gps,
            "pad": self.publisher.pad,
            "max_altitude_m": self.publisher.max_altitude_m,
            "mqtt": self.publisher.output_status("mqtt"),
        }

    def _vehicle_rows(self) -> list[dict]:
        """``/api/status`` ``vehicles[]``: the primary (once known), then the others."""
        ingest = self.ingest
        key = ingest.decoder.vehicle
        primary = (
            []
            if key is None
            else [
                vehicle_status(
                    key,
                    primary=True,
                    feed=ingest,
                    publisher=self.publisher,
                    worker=self.worker,
                    samples=len(self.history),
                )
            ]
        )
        return primary + self.others.rows()

    def _other_worker(self, history: SampleHistory, publisher: Publisher, limit, wait) -> EstimatorWorker:
        """Another vehicle's estimator worker: the primary's settings, no calibration (a cal.json is
        the primary's IMU's), fed by ``limit``/``wait`` (a replay's clock; None live)."""
        config = self.config
        runner: list[CheckpointRunner] = []  # a replay's (the whole file known): fast seeks
        worker = EstimatorWorker(
            history,
            on_state=publisher.on_state,
            on_events=publisher.on_events,
            on_reset=publisher.on_reset,
            on_ready=lambda: [r.start() for r in runner],
            on_plot=publisher.on_plot,
            factory=config.estimator_factory,
            config=config.estimator_config,
            limit=limit,
            wait=wait,
            keep_history=limit is not None,
            start_method=config.worker_start_method,
            emit_period_s=config.worker_emit_period_s,
            min_emit_period_s=config.worker_min_emit_period_s,
        )
        if limit is not None:
            runner.append(
                CheckpointRunner(
                    history,
                    on_checkpoint=worker.store_checkpoint,
                    factory=config.estimator_factory,
                    config=config.estimator_config,
                    start_method=config.worker_start_method,
                )
            )
            self.other_checkpoints.extend(runner)
        return worker.start()
