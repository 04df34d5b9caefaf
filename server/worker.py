"""The estimator in its own process, fed samples through a pipe, returning flight states.

Why a process: the estimator is a tight per-sample loop; in the main process it would take the GIL
from the receive threads, the websocket and viser. The main process keeps every sample of the
session in a :class:`SampleHistory`; a feeder thread sends them to the worker in order (batches,
each tagged with its first index and a *generation*), the worker returns

* ``state``: the newest :class:`~estimator.state.FlightState` as soon as the worker has caught up
  with its input (no more samples waiting in the pipe), at most one per ``min_emit_period_s``;
  while it is behind (a catch-up, a replay as fast as possible) one per ``emit_period_s`` and the
  states in between are decimated away; always sent when the phase changes. Live at 400 Hz that
  is every state, each sent the moment it is made: nothing is held back for a timer (the hub
  decimates per client, and builds a frame only for the states it sends),
* ``plot``: after each batch, its states at least ``flight_history.MIN_DT_S`` of flight time
  apart — the whole-flight plots' points, complete however many live states were decimated away
  (a catch-up, a slow machine),
* ``events``: the estimator's flight events whenever they change,
* ``checkpoint``: the pickled estimator every ``checkpoint_every`` samples,
* ``alive``: every ``_ALIVE_S`` from a thread of its own — the station's heartbeat. It goes on
  while the estimator computes, numba's compile included (llvmlite releases the GIL), so a long
  first compile is never taken for a hang; a stopped process (``kill -STOP``) or one whose GIL is
  held for good sends nothing, and after ``stall_s`` of silence it is killed and restarted from
  the newest checkpoint.

Checkpoints make two things cheap and exact: a *seek* in a replay (load the latest checkpoint at or
before the target, re-run the samples from there to the target without emitting, then go on —
never a stale state; a replay's checkpoint runner, server/checkpoint_runner.py, makes them over
the whole file ahead of the cursor, so that a seek anywhere runs at most a few hundred samples),
and a *restart* after the worker died (same thing up to the newest sample; ingest and recording
never noticed, they do not depend on the worker).
"""

from __future__ import annotations

import bisect
import contextlib
import dataclasses
import gc
import importlib
import math
import multiprocessing as mp
import os
import pickle
import queue
import signal
import sys
import threading
import time
import traceback
from collections.abc import Callable, Sequence
from multiprocessing.connection import Connection
from typing import TYPE_CHECKING, Any, Protocol, runtime_checkable

from server.flight_history import MIN_DT_S as PLOT_DT_S
from web.latest import RateCap

if TYPE_CHECKING:
    from estimator.state import FlightState

DEFAULT_FACTORY = "estimator.filter:Estimator"
_PARENT_CHECK_S = 0.5
_ALIVE_S = 0.5
"""The worker's heartbeat period (s)."""


@runtime_checkable
class WorkerEstimator(Protocol):
    """What the worker needs from an estimator: ``estimator.filter.Estimator`` is one,
    ``tests/integration/toy_estimator.py`` a second.

    It is made by a factory named ``module:name``, called with the station's estimator config
    (or with nothing when there is none), and must pickle: checkpoints are the pickled estimator.
    """

    def step(self, sample: Any) -> FlightState | None:
        """Take the next sample (IMU, GPS, baro, … in time order); the state after it, or None."""
        ...

    @property
    def events(self) -> Any:
        """The flight events so far: an object with ``to_dict()``, a dataclass or a dict (None: none)."""
        ...

    @property
    def rocket_axis_b(self) -> Any:
        """The nose direction in the IMU frame (3 numbers), None while it is not known."""
        ...


def make_estimator(factory: Callable[..., Any], config: Any) -> WorkerEstimator:
    """``factory()`` or ``factory(config)``; TypeError naming what is missing if it is no WorkerEstimator."""
    est = factory() if config is None else factory(config)
    if not isinstance(est, WorkerEstimator):
        missing = [n for n in ("step", "events", "rocket_axis_b") if not hasattr(est, n)]
        raise TypeError(
            f"{type(est).__name__} is not an estimator the worker can run: no {', '.join(missing)}"
        )
    return est


class PipeQueue:
    """One direction of a ``multiprocessing.Pipe`` with the Queue calls the worker uses.

    Why not ``multiprocessing.Queue``: its ``put`` hands the message to a background thread that
    pickles and writes it later, one more thread (and GIL hand-over) between a sample and its
    state; here ``put`` writes at once from the calling thread. The pipe's own buffer is the
    bound (a full pipe blocks the writer: backpressure, as ``maxsize`` did). ``put`` may be called
    from several threads (the writes are serialised); ``timeout`` bounds the wait for another
    writer, then :class:`queue.Full`.
    """

    def __init__(self, conn: Any) -> None:
        self.conn = conn
        self._lock = threading.Lock()

    def put(self, msg: Any, timeout: float | None = None) -> None:
        if not self._lock.acquire(timeout=-1 if timeout is None else timeout):
            raise queue.Full
        try:
            self.conn.send(msg)
        finally:
            self._lock.release()

    def waiting(self) -> bool:
        """True when a message can be read at once."""
        return self.conn.poll(0)

    def get(self, timeout: float | None = None) -> Any:
        """The next message; :class:`queue.Empty` after ``timeout``; EOFError when the writer is gone."""
        if not self.conn.poll(timeout):
            raise queue.Empty
        return self.conn.recv()

    def close(self) -> None:
        with contextlib.suppress(OSError):
            self.conn.close()

    def cancel_join_thread(self) -> None:
        """(No background thread to join: kept for the Queue interface.)"""


# ---------------------------------------------------------------------------------------------------
# The worker process
# ---------------------------------------------------------------------------------------------------
def _load_factory(spec: str) -> Callable[..., Any]:
    module, _, name = spec.partition(":")
    return getattr(importlib.import_module(module), name)


def _events_dict(events: Any) -> dict | None:
    if events is None:
        return None
    if hasattr(events, "to_dict"):
        return dict(events.to_dict())
    if dataclasses.is_dataclass(events):
        return dataclasses.asdict(events)
    if isinstance(events, dict):
        return dict(events)
    return None


def imu_corrector(calibration: dict | None) -> Callable[[Any], Any] | None:
    """The live correction of each sample by a cal.json object: :meth:`Calibration.correct_sample
    <estimator.calibration.fit.Calibration.correct_sample>`, the function the headless estimate's
    ``Calibration.apply_to`` goes through too (the same bits)."""
    if calibration is None:
        return None
    from estimator.calibration.fit import Calibration

    return Calibration.from_dict(calibration).correct_sample


def _freeze_after_full_collection(phase: str, info: dict) -> None:
    """After each full collection, move the survivors out of the collector's sight.

    The estimator compiles its numba kernels lazily, on the first samples and at the first use of
    each code path; the tens of thousands of objects that makes would otherwise be rescanned by
    every later full collection — a 15–35 ms pause of the estimator every few seconds, measured.
    Survivors of a full pass are long-lived by then; refcounting still frees them if dropped.
    """
    if phase == "stop" and info.get("generation") == 2:
        gc.freeze()


def die_with_parent() -> None:
    """Linux: have the kernel kill this process when the station dies (even by kill -9)."""
    if sys.platform.startswith("linux"):
        try:
            import ctypes

            libc = ctypes.CDLL(None, use_errno=True)
            libc.prctl(1, signal.SIGKILL)  # PR_SET_PDEATHSIG
        except (OSError, AttributeError):
            pass  # the getppid() check in the loop still ends an orphan


def _axis(est: WorkerEstimator) -> list[float] | None:
    axis = est.rocket_axis_b
    if axis is None:
        return None
    try:
        return [float(v) for v in axis]
    except (TypeError, ValueError):
        return None


def _heartbeat(out_q: PipeQueue) -> None:
    """The worker's heartbeat thread: ``("alive",)`` every ``_ALIVE_S`` until the pipe closes."""
    while True:
        time.sleep(_ALIVE_S)
        try:
            out_q.put(("alive",), timeout=_ALIVE_S)
        except queue.Full:
            continue  # the pipe is full (the station is slow to read): it hears the states anyway
        except (OSError, ValueError, EOFError):
            return


def worker_main(
    in_q: Connection | PipeQueue,
    out_q: Connection | PipeQueue,
    factory_spec: str,
    config: Any,
    emit_period_s: float,
    checkpoint_every: int,
    calibration: dict | None = None,
    min_emit_period_s: float = 0.002,
) -> None:
    """The worker process: ``load``/``samples``/``stop`` in, ``state``/``events``/``checkpoint`` out.

    ``calibration`` (a cal.json object) corrects every IMU sample before the estimator sees it:
    a = G⁻¹ (a_m − b), ω = ω_m − b_g (estimator.calibration.fit.Calibration).
    """
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl-C is the main process's to handle
    if isinstance(in_q, Connection):
        in_q = PipeQueue(in_q)  # the pipe ends the station passes (see PipeQueue)
    if isinstance(out_q, Connection):
        out_q = PipeQueue(out_q)
    die_with_parent()
    try:
        factory = _load_factory(factory_spec)
        est = make_estimator(factory, config)
        correct = imu_corrector(calibration)
        warm_up = getattr(factory, "warm_up", None)
        if callable(warm_up):  # every kernel loaded (or compiled) before the first real sample
            warm_up(config)
    except Exception:
        out_q.put(("fatal", traceback.format_exc()))
        return
    gc.collect()
    gc.freeze()  # imports and the estimator live as long as the process: out of the collector's passes
    gc.callbacks.append(_freeze_after_full_collection)
    out_q.put(("ready", os.getpid()))
    threading.Thread(target=_heartbeat, args=(out_q,), name="heartbeat", daemon=True).start()
    gen = 0
    processed = -1
    max_altitude_m = -math.inf
    latest: RateCap[tuple] = RateCap(min_emit_period_s)  # (idx, state, recv_time_s, extras) not yet sent
    last_phase = None
    last_events: dict | None = None
    may_emit = True
    plot_states: list = []  # this batch's states at least PLOT_DT_S of flight time apart
    plot_last_s = -math.inf
    can_checkpoint = checkpoint_every > 0
    errors = 0
    parent = os.getppid()
    while True:
        timeout = _PARENT_CHECK_S
        if may_emit and latest.pending:  # held only by the rate cap: sent when it has passed
            timeout = min(timeout, latest.wait_s(time.monotonic()))
        try:
            msg = in_q.get(timeout=timeout)
        except (EOFError, OSError):
            return  # the station closed its end: it stopped or was killed
        except queue.Empty:
            if os.getppid() != parent:
                return  # the station was killed (kill -9): do not linger as an orphan
            pending = latest.take(time.monotonic()) if may_emit else None
            if pending is not None:
                out_q.put(("state", gen, *pending))
            continue
        kind = msg[0]
        if kind == "stop":
            break
        if kind == "load":
            _, gen, idx, blob = msg
            est, max_altitude_m = (
                pickle.loads(blob) if blob is not None else (make_estimator(factory, config), -math.inf)
            )
            processed = idx
            plot_last_s = -math.inf
            latest.clear()
            last_phase = None
            last_events = None
            continue
        if kind != "samples":
            continue
        _, batch_gen, first, samples, may_emit = msg
        if batch_gen != gen:
            continue
        if first != processed + 1:
            out_q.put(("gap", gen, processed, first))
            continue
        phase_changed = False
        for sample in samples:
            processed += 1
            try:
                state = est.step(correct(sample) if correct is not None else sample)
            except Exception:
                errors += 1
                if errors <= 3:
                    out_q.put(("error", gen, processed, traceback.format_exc()))
                state = None
            if state is not None:
                if not 0.0 <= state.time_s - plot_last_s < PLOT_DT_S:  # a time backwards is kept too
                    plot_states.append(state)
                    plot_last_s = state.time_s
                altitude_m = -float(state.pos_ned_m[2])
                if altitude_m > max_altitude_m:
                    max_altitude_m = altitude_m
                extras = {
                    "max_altitude_m": max_altitude_m,
                    "rocket_axis_b": _axis(est),
                    "origin_deg": getattr(est, "origin_deg", None),  # the pad (not every estimator has one)
                }
                latest.offer((processed, state, getattr(sample, "recv_time_s", math.nan), extras))
                if state.phase != last_phase:
                    phase_changed = last_phase is not None or phase_changed
                    last_phase = state.phase
            if can_checkpoint and (processed + 1) % checkpoint_every == 0:
                try:
                    blob = pickle.dumps((est, max_altitude_m), protocol=pickle.HIGHEST_PROTOCOL)
                    out_q.put(("checkpoint", processed, blob))
                except Exception as exc:
                    can_checkpoint = False
                    out_q.put(("no_checkpoint", f"{type(exc).__name__}: {exc}"))
        if plot_states:  # the plots' points, whatever the live states' decimation dropped
            out_q.put(("plot", gen, plot_states))
            plot_states = []
        try:
            events = _events_dict(est.events)
        except Exception:
            events = None
        if events is not None and events != last_events:
            last_events = events
            out_q.put(("events", gen, events))
        if not may_emit or not latest.pending:
            continue
        # Behind (more input waiting): one state per emit_period_s; caught up: at once, capped at
        # min_emit_period_s; a phase change: at once.
        period_s = min_emit_period_s if not in_q.waiting() else emit_period_s
        now = time.monotonic()
        pending = latest.take_now(now) if phase_changed else latest.take(now, min(period_s, emit_period_s))
        if pending is not None:
            out_q.put(("state", gen, *pending))


# ---------------------------------------------------------------------------------------------------
# The main-process side
# ---------------------------------------------------------------------------------------------------
class SampleHistory:
    """Every sample of the session, in order, addressed by an absolute index (thread-safe).

    In a live session the history may be trimmed below the older of the last two checkpoints
    (``trim_before``); in a replay it holds the whole file, so any time can be sought.
    """

    def __init__(self, samples: Sequence[Any] = (), times_s: Sequence[float] | None = None) -> None:
        self._items: list[Any] = list(samples)
        self._times: list[float] = [s.time_s for s in self._items] if times_s is None else list(times_s)
        if len(self._times) != len(self._items):
            raise ValueError(f"SampleHistory: {len(self._times)} times for {len(self._items)} samples")
        self._base = 0
        self._cond = threading.Condition()

    def append(self, sample: Any) -> None:
        with self._cond:
            self._items.append(sample)
            self._times.append(sample.time_s)
            self._cond.notify_all()

    def __len__(self) -> int:
        return self._base + len(self._items)

    @property
    def base(self) -> int:
        return self._base

    def slice(self, start: int, stop: int) -> list[Any]:
        with self._cond:
            if start < self._base:
                raise IndexError(f"sample {start} was trimmed (history starts at {self._base})")
            return self._items[start - self._base : stop - self._base]

    def time_of(self, idx: int) -> float:
        return self._times[idx - self._base]

    def count_until(self, time_s: float) -> int:
        """Absolute end index of the samples with ``time_s`` ≤ the given time (sorted histories)."""
        return self._base + bisect.bisect_right(self._times, time_s)

    def trim_before(self, idx: int) -> None:
        with self._cond:
            n = max(0, min(idx - self._base, len(self._items)))
            if n:
                del self._items[:n]
                del self._times[:n]
                self._base += n

    def wait_for(self, count: int, timeout_s: float) -> None:
        """Block until the history holds more than ``count`` samples, or ``timeout_s`` passes."""
        with self._cond:
            if len(self) <= count:
                self._cond.wait(timeout_s)

    def kick(self) -> None:
        with self._cond:
            self._cond.notify_all()


@dataclasses.dataclass(slots=True)
class WorkerStats:
    started: int = 0
    restarts: int = 0
    states: int = 0
    errors: int = 0
    last_error: str | None = None
    checkpoints: int = 0
    checkpoint_note: str | None = None
    gaps: int = 0
    stalls: int = 0
    """Workers killed by the heartbeat (silent with samples waiting), then restarted."""


class EstimatorWorker:
    """Owns the worker process, feeds it from a :class:`SampleHistory` and restarts it when it dies.

    Args:
        history: the samples to feed.
        on_state: called (receiver thread) with ``(state, recv_time_s, extras)`` per state; extras
            holds ``max_altitude_m`` (since the start, through seeks), ``rocket_axis_b`` and
            ``origin_deg`` (the pad: the NED frame's GNSS origin, None before a fix).
        on_events: called with the events dict when it changes.
        on_reset: called after a backwards seek or a restart (derived state must be rebuilt).
        on_ready: called (on the receiver thread) each time a worker process is ready, and when one
            fails to start.
        on_plot: called with the states of each batch at least ``flight_history.MIN_DT_S`` of
            flight time apart — every one, however many live states were decimated away — for
            the whole-flight plots.
        limit: how many samples may be fed now (default: all of the history; a replay passes the
            clock's position); ``wait(next_index)`` sleeps until more may be fed.
        emit_period_s: while the worker is behind its input, one state per this period.
        min_emit_period_s: once caught up, each new state is sent at once, at most one per this.
        keep_history: False (live) lets the history be trimmed below the older kept checkpoint.
        stall_s: no message from the worker (its heartbeat comes every 0.5 s) for this long means
            it is hung (stopped, its GIL held for good): it is killed and restarted from the newest
            checkpoint (``stalls``). Its start-up, until its first message (``ready``: imports and
            the estimator's ``warm_up``, which loads or compiles its kernels), is not watched.
    """

    def __init__(
        self,
        history: SampleHistory,
        *,
        on_state: Callable[[Any, float, dict], None],
        on_events: Callable[[dict], None] = lambda events: None,
        on_reset: Callable[[], None] = lambda: None,
        on_ready: Callable[[], None] = lambda: None,
        on_plot: Callable[[list], None] = lambda states: None,
        factory: str = DEFAULT_FACTORY,
        config: Any = None,
        calibration: dict | None = None,
        limit: Callable[[], int] | None = None,
        wait: Callable[[int], None] | None = None,
        keep_history: bool = True,
        emit_period_s: float = 0.01,
        min_emit_period_s: float = 0.002,
        checkpoint_every: int = 2000,
        batch: int = 256,
        start_method: str = "spawn",
        stall_s: float = 5.0,
    ) -> None:
        self.history = history
        self._on_state = on_state
        self._on_events = on_events
        self._on_reset = on_reset
        self._on_ready = on_ready
        self._on_plot = on_plot
        self.ready = threading.Event()
        """Set once a worker process has warmed its estimator up (``ready``) or failed to start
        (``fatal``): a replay's clock waits for it (server.replay_control)."""
        self._factory = factory
        self._config = config
        self._calibration = calibration
        self._limit = limit or history.__len__
        self._wait = wait or (lambda n: history.wait_for(n, 0.05))
        self._keep_history = keep_history
        self._emit_period_s = emit_period_s
        self._min_emit_period_s = min_emit_period_s
        self._checkpoint_every = checkpoint_every
        self._batch = batch
        self._ctx = mp.get_context(start_method)
        self.stats = WorkerStats()
        self._lock = threading.Lock()
        self._checkpoints: dict[int, bytes] = {}
        self._checkpoint_idx: list[int] = []
        self._gen = 0
        self._gen_lock = threading.Lock()
        """Held while a state is checked for being current and delivered, and while the generation moves."""
        self._next = 0
        self._catchup_until = -1
        self._seek_to: int | None = None
        self._stopping = threading.Event()
        self._proc: mp.process.BaseProcess | None = None
        self._in_q: mp.Queue | None = None
        self._out_q: mp.Queue | None = None
        self._receiver: threading.Thread | None = None
        self._feeder = threading.Thread(target=self._feed_loop, name="estimator-feeder", daemon=True)
        self.fed = 0
        self.last_state_index = -1
        self._spawned_at = 0.0
        self._backoff_s = 0.0
        self._stall_s = stall_s
        self._heard_s = 0.0
        """When the current process last sent anything (monotonic s); 0 = nothing yet (its
        start-up, the imports, is not watched)."""

    # -- public ----------------------------------------------------------------------------------
    def start(self) -> EstimatorWorker:
        self._spawn()
        self._feeder.start()
        return self

    def stop(self, timeout_s: float = 3.0) -> None:
        self._stopping.set()
        self.history.kick()
        if self._feeder.is_alive():
            self._feeder.join(timeout_s)
        proc, in_q = self._proc, self._in_q
        if proc is not None and proc.is_alive():
            with contextlib.suppress(queue.Full, OSError, ValueError):
                in_q.put(("stop",), timeout=0.5)
            proc.join(timeout_s)
            if proc.is_alive():
                proc.kill()
                proc.join(1.0)
        self._close_queues()

    def seek(self, count: int) -> None:
        """After a replay seek: the state wanted is the one after the first ``count`` samples."""
        with self._lock:
            self._seek_to = count
        self.history.kick()

    def set_calibration(self, calibration: dict | None) -> None:
        """A new cal.json object: the worker restarts with it from its newest checkpoint."""
        self._calibration = calibration
        proc = self._proc
        if proc is not None and proc.is_alive():
            proc.kill()  # the feeder sees it gone and restarts it (_restart) with the new calibration

    @property
    def pid(self) -> int | None:
        return None if self._proc is None else self._proc.pid

    @property
    def alive(self) -> bool:
        return self._proc is not None and self._proc.is_alive()

    @property
    def catching_up(self) -> bool:
        return self._next <= self._catchup_until

    def status(self) -> dict:
        s = self.stats
        return {
            "alive": self.alive,
            "pid": self.pid,
            "restarts": s.restarts,
            "states": s.states,
            "fed": self.fed,
            "behind": max(0, self._limit() - self._next),
            "catching_up": self.catching_up,
            "errors": s.errors,
            "last_error": s.last_error,
            "checkpoints": len(self._checkpoint_idx),
            "checkpoint_note": s.checkpoint_note,
            "stalls": s.stalls,
        }

    # -- process management ----------------------------------------------------------------------
    def _spawn(self) -> None:
        self._close_queues()
        in_read, in_write = self._ctx.Pipe(duplex=False)
        out_read, out_write = self._ctx.Pipe(duplex=False)
        self._in_q, self._out_q = PipeQueue(in_write), PipeQueue(out_read)
        self._proc = self._ctx.Process(
            target=worker_main,
            args=(
                in_read,
                out_write,
                self._factory,
                self._config,
                self._emit_period_s,
                self._checkpoint_every,
                self._calibration,
                self._min_emit_period_s,
            ),
            name="apogee-estimator",
            daemon=True,
        )
        self._proc.start()
        in_read.close()  # the worker's ends: closed here, so each side sees EOF when the other goes
        out_write.close()
        self._spawned_at = time.monotonic()
        self._heard_s = 0.0
        self.stats.started += 1
        self._receiver = threading.Thread(
            target=self._receive_loop, args=(self._out_q, self._proc), name="estimator-receiver", daemon=True
        )
        self._receiver.start()

    def _close_queues(self) -> None:
        for q in (self._in_q, self._out_q):
            if q is not None:
                q.cancel_join_thread()
                q.close()

    def _restart(self) -> None:
        """The worker died: start a new one from the newest checkpoint and catch up to now."""
        lived_s = time.monotonic() - self._spawned_at
        if lived_s < 2.0:  # dying at start-up (a broken estimator): back off, don't spin
            self._backoff_s = min(5.0, max(0.25, 2 * self._backoff_s))
            if self._stopping.wait(self._backoff_s):
                return
        else:
            self._backoff_s = 0.0
        self.stats.restarts += 1
        self._spawn()
        self._new_generation()
        self._reload(self._limit() - 1)

    def _newest_checkpoint(self, target: int) -> int:
        """The index of the newest checkpoint at or before sample ``target`` (−1: none). A checkpoint
        runner's (server/checkpoint_runner.py) may lie ahead of the estimator: a seek forward loads
        it rather than running every sample in between."""
        with self._lock:
            i = bisect.bisect_right(self._checkpoint_idx, target) - 1
            return self._checkpoint_idx[i] if i >= 0 else -1

    def _reload(self, target: int) -> None:
        """Load the newest checkpoint at or before sample ``target`` and catch up to it."""
        with self._lock:
            i = bisect.bisect_right(self._checkpoint_idx, target) - 1
            while i >= 0 and self._checkpoint_idx[i] < self.history.base - 1:
                i -= 1  # its samples were trimmed (cannot happen with the trimming rule; be safe)
            idx = self._checkpoint_idx[i] if i >= 0 else -1
            blob = self._checkpoints.get(idx)
        if idx < 0 and self.history.base > 0:
            idx = self.history.base - 1  # nothing to resume from: start fresh on what is kept
            blob = None
        self._put(("load", self._gen, idx, blob))
        self._next = idx + 1
        self._catchup_until = target
        self._on_reset()

    def _new_generation(self) -> None:
        with self._gen_lock:  # after this, no state of the old generation is delivered
            self._gen += 1

    def _check_stall(self) -> bool:
        """The heartbeat (on the receiver thread): kill a worker silent for ``stall_s``; the feeder's
        blocked write then fails and it restarts the worker from the newest checkpoint."""
        heard = self._heard_s
        if not heard or time.monotonic() - heard < self._stall_s:
            return False
        proc = self._proc
        if proc is None or not proc.is_alive():
            return False
        self.stats.stalls += 1
        self.stats.last_error = (
            f"the estimator worker (pid {proc.pid}) was silent for {self._stall_s:g} s "
            f"({max(0, self._limit() - self._next)} samples not yet sent to it): restarted"
        )
        proc.kill()
        proc.join(1.0)
        return True

    def _put(self, msg: tuple) -> bool:
        while not self._stopping.is_set():
            if not self.alive:
                return False
            try:
                self._in_q.put(msg, timeout=0.2)
                return True
            except queue.Full:
                continue
            except (OSError, ValueError):
                return False  # the worker died mid-write; the feeder restarts it
        return False

    # -- feeder thread -----------------------------------------------------------------------------
    def _feed_loop(self) -> None:
        while not self._stopping.is_set():
            if not self.alive:
                self._restart()
                continue
            with self._lock:
                seek_to, self._seek_to = self._seek_to, None
            if seek_to is not None:
                target = seek_to - 1
                ahead = self._newest_checkpoint(target) - (self._next - 1)
                if target >= self._next - 1 and ahead < self._checkpoint_every:
                    self._catchup_until = target  # forward, no checkpoint far ahead: run through
                else:  # backward, or a checkpoint nearer the target than the estimator is
                    self._new_generation()
                    self._reload(target)
            limit = self._limit()
            if self._next < limit:
                end = min(limit, self._next + self._batch)
                try:
                    batch = self.history.slice(self._next, end)
                except IndexError:
                    self._new_generation()
                    self._reload(limit - 1)
                    continue
                emit = end - 1 >= self._catchup_until
                if self._put(("samples", self._gen, self._next, batch, emit)):
                    self._next = end
                    self.fed = end
            else:
                self._wait(self._next)

    # -- receiver thread ---------------------------------------------------------------------------
    def _receive_loop(self, out_q: mp.Queue, proc: mp.process.BaseProcess) -> None:
        while not self._stopping.is_set():
            try:
                msg = out_q.get(timeout=0.2)
            except queue.Empty:
                if not proc.is_alive():
                    return
                if proc is self._proc:
                    self._check_stall()  # here, not on the feeder: its write to a full pipe blocks
                continue
            except (OSError, ValueError, EOFError):
                return
            kind = msg[0]
            if proc is self._proc:
                self._heard_s = time.monotonic()
            if kind == "state":
                _, gen, idx, state, recv_time_s, extras = msg
                with self._gen_lock:
                    if gen == self._gen:
                        self.stats.states += 1
                        self.last_state_index = idx
                        self._on_state(state, recv_time_s, extras)
            elif kind == "plot":
                with self._gen_lock:
                    if msg[1] == self._gen:
                        self._on_plot(msg[2])
            elif kind == "events":
                with self._gen_lock:
                    if msg[1] == self._gen:
                        self._on_events(msg[2])
            elif kind == "checkpoint":
                self.store_checkpoint(msg[1], msg[2])
            elif kind == "no_checkpoint":
                self.stats.checkpoint_note = msg[1]
            elif kind == "ready":
                self.ready.set()
                self._on_ready()
            elif kind in ("error", "fatal"):
                self.stats.errors += 1
                self.stats.last_error = msg[-1].strip().splitlines()[-1]
                if kind == "fatal":
                    self.stats.checkpoint_note = msg[-1]
                    self.ready.set()  # it will not get readier: a replay goes on without states
                    self._on_ready()
            elif kind == "gap":
                self.stats.gaps += 1

    def store_checkpoint(self, idx: int, blob: bytes) -> None:
        """Keep a checkpoint (the pickled estimator after sample ``idx``): the worker's own, or a
        checkpoint runner's over the same samples (any thread)."""
        with self._lock:
            if idx in self._checkpoints:
                return
            self._checkpoints[idx] = blob
            bisect.insort(self._checkpoint_idx, idx)
            self.stats.checkpoints += 1
            if not self._keep_history and len(self._checkpoint_idx) > 2:
                for old in self._checkpoint_idx[:-2]:
                    del self._checkpoints[old]
                del self._checkpoint_idx[:-2]
                trim = self._checkpoint_idx[0] + 1
            else:
                trim = None
        if trim is not None:
            self.history.trim_before(min(trim, self._next))

    def kill_for_test(self) -> None:
        """SIGKILL the worker process (the restart path's test)."""
        if self._proc is not None and self._proc.pid:
            os.kill(self._proc.pid, signal.SIGKILL)
