"""A replay's estimator checkpoints over the whole file, made ahead of the cursor, for fast seeks.

The estimator worker (:mod:`server.worker`) checkpoints only where it has been: a seek forward
into a part of the flight it has not run yet had to run the estimator over every sample from its
position to the new cursor (a 5-minute 400 Hz flight: up to 120,000 samples, 3–12 s on this
2-core machine) before the page saw a state there. The runner is the same worker loop
(:func:`~server.worker.worker_main`, the same estimator, calibration and samples, so the same
checkpoints to the bit) in a second spawned process, niced a little below the station and its
worker, fed the replay's whole :class:`~server.worker.SampleHistory` at once (the pipe's
backpressure paces it) and emitting nothing but a checkpoint every ``checkpoint_every`` samples.
Each one goes into the worker's store (``on_checkpoint``); a seek then loads the newest
checkpoint at or before the cursor and runs at most ``checkpoint_every`` samples
(:meth:`~server.worker.EstimatorWorker.seek`).

It runs once, from the start of the file, and ends when it has reached the end; it dies with the
station. If it fails (an estimator that cannot pickle, a crash) seeks are as slow as before,
never wrong: a checkpoint is only ever a state the worker would have reached itself.
"""

from __future__ import annotations

import contextlib
import multiprocessing as mp
import os
import queue
import threading
from collections.abc import Callable
from typing import Any

from server.worker import DEFAULT_FACTORY, PipeQueue, SampleHistory, worker_main

CHECKPOINT_EVERY = 500
"""Samples between the runner's checkpoints: a seek runs at most this many (about 1 s of a
400 Hz flight with its GPS and barometer: ~10 ms of estimator time on an idle core, 0.1–0.3 s on
this machine kept busy by other programs). Each checkpoint is ~47 kB (the real estimator): a
5-minute 400 Hz flight keeps ~250 of them, 12 MB."""
_BATCH = 2000


NICE = 2
"""The runner's niceness: a little below the station and its worker. Not more: on a machine kept
busy by other programs a process at nice 10 gets a tenth of a core's share and would take minutes."""


def runner_main(*args: Any) -> None:
    """The child: niced (:data:`NICE`) below the station's threads and its estimator worker, then the
    worker loop."""
    with contextlib.suppress(OSError, AttributeError):  # (no os.nice on Windows)
        os.nice(NICE)
    worker_main(*args)


class CheckpointRunner:
    """Runs the estimator over the whole ``history`` in a niced process, handing each checkpoint to
    ``on_checkpoint(index, blob)`` (index = the last sample it includes; blob as the worker's).

    :attr:`reached` is how many samples its newest checkpoint covers; :attr:`note` says why it
    stopped early (None when it ran to the end, or is still running).
    """

    def __init__(
        self,
        history: SampleHistory,
        *,
        on_checkpoint: Callable[[int, bytes], None],
        factory: str = DEFAULT_FACTORY,
        config: Any = None,
        calibration: dict | None = None,
        checkpoint_every: int = CHECKPOINT_EVERY,
        start_method: str = "spawn",
    ) -> None:
        self.history = history
        self._on_checkpoint = on_checkpoint
        self._args = (factory, config, 1.0, checkpoint_every, calibration)
        self._ctx = mp.get_context(start_method)
        self._stop = threading.Event()
        self._start_lock = threading.Lock()
        self._proc: mp.process.BaseProcess | None = None
        self._in_q: PipeQueue | None = None
        self._out_q: PipeQueue | None = None
        self.checkpoints = 0
        self.reached = 0
        self.done = False
        self.note: str | None = None
        self._feeder = threading.Thread(target=self._feed, name="checkpoint-feeder", daemon=True)
        self._receiver = threading.Thread(target=self._receive, name="checkpoint-receiver", daemon=True)

    def start(self) -> CheckpointRunner:
        """Spawn the process and feed it (once; nothing after :meth:`stop`)."""
        with self._start_lock:
            if self._proc is not None or self._stop.is_set():
                return self
            self._spawn()
        return self

    def _spawn(self) -> None:
        in_read, in_write = self._ctx.Pipe(duplex=False)
        out_read, out_write = self._ctx.Pipe(duplex=False)
        self._in_q, self._out_q = PipeQueue(in_write), PipeQueue(out_read)
        factory, config, emit_s, every, calibration = self._args
        self._proc = self._ctx.Process(
            target=runner_main,
            args=(in_read, out_write, factory, config, emit_s, every, calibration),
            name="apogee-checkpoints",
            daemon=True,
        )
        self._proc.start()
        in_read.close()
        out_write.close()
        self._receiver.start()
        self._feeder.start()

    @property
    def pid(self) -> int | None:
        return None if self._proc is None else self._proc.pid

    def _feed(self) -> None:
        """Every sample of the history, in batches, marked not to be emitted; then ``stop``."""
        total = len(self.history)
        first = 0
        try:
            while first < total and not self._stop.is_set():
                end = min(total, first + _BATCH)
                self._in_q.put(("samples", 0, first, self.history.slice(first, end), False))
                first = end
            self._in_q.put(("stop",))
        except (
            OSError,
            ValueError,
            EOFError,
            IndexError,
            TypeError,
        ) as exc:  # TypeError: closed under a write
            if not self._stop.is_set():
                self.note = self.note or f"feeding stopped: {type(exc).__name__}: {exc}"

    def _receive(self) -> None:
        while not self._stop.is_set():
            try:
                msg = self._out_q.get(timeout=0.5)
            except queue.Empty:
                continue
            except (EOFError, OSError):
                break  # the child ended (after the last sample) or died
            kind = msg[0]
            if kind == "checkpoint":
                self.checkpoints += 1
                self.reached = msg[1] + 1
                self._on_checkpoint(msg[1], msg[2])
            elif kind in ("no_checkpoint", "fatal"):
                self.note = str(msg[-1]).strip().splitlines()[-1]
                break
        stopped = self._stop.is_set()
        if self.note is None and not stopped and self.reached < len(self.history) - self._args[3]:
            self.note = f"the process ended at sample {self.reached} of {len(self.history)}"
        self.done = True
        self._close()

    def status(self) -> dict:
        return {
            "checkpoints": self.checkpoints,
            "reached": self.reached,
            "done": self.done,
            "note": self.note,
        }

    def stop(self) -> None:
        with self._start_lock:
            self._stop.set()
        proc = self._proc
        if proc is not None and proc.is_alive():
            proc.kill()
            proc.join(2.0)
        for t in (self._feeder, self._receiver):
            if t.is_alive():
                t.join(2.0)
        self._close()

    def _close(self) -> None:
        for q in (self._in_q, self._out_q):
            if q is not None:
                q.close()
