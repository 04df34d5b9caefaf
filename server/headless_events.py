"""The replayed file's flight events from the headless estimate, computed in a spawned process.

A replay can jump to an event the live estimator has not reached yet: the headless estimate of
the whole file (:func:`estimator.run.run`, with its hindsight pass) knows them all. It runs in
its own process for the reason the estimator worker does (``server.worker``): its numba kernels
hold the GIL for long stretches, and on a thread of the station they would delay the receive
threads, the dispatcher and the websocket. The same pass gives the page's plots the whole flight
(:func:`server.flight_history.plot_columns_of_estimate`, decimated in the child) and the flight
summary (:func:`replay.flight_summary.flight_summary`). The process is
spawned (no fork of a threaded process), dies with the station (``PR_SET_PDEATHSIG``), and sends
one message back: the events dict, the plot columns and the summary, or the one-line reason there
are none.
"""

from __future__ import annotations

import contextlib
import multiprocessing as mp
import threading
from multiprocessing.connection import Connection
from pathlib import Path


def headless_events_main(path: str, conn: Connection) -> None:
    """The child: estimate ``path`` headless, send ``("events", (events, plot columns, summary))``
    or ``("error", reason)``."""
    from server.worker import die_with_parent

    die_with_parent()
    try:
        from estimator.run import run
        from replay.flight_summary import flight_summary
        from replay.mavio.decode import read_sensor_log
        from replay.mavio.sanity import screen_log
        from server.flight_history import plot_columns_of_estimate

        log, _ = screen_log(read_sensor_log(Path(path)))
        estimate = run(log)
        events = estimate.events
        events = events.to_dict() if hasattr(events, "to_dict") else dict(events)
        conn.send(("events", (events, plot_columns_of_estimate(estimate), flight_summary(estimate))))
    except Exception as exc:  # the live events still work; say why these are missing
        conn.send(("error", f"{type(exc).__name__}: {exc}"))
    finally:
        conn.close()


class HeadlessEvents:
    """Starts the child, waits for its answer on a thread (a pipe read: no GIL held), ends it on stop.

    :attr:`events`, :attr:`plot_columns` and :attr:`summary` are None until the answer came (or for ever, with
    :attr:`note` saying why); ``on_ready()`` is called on this thread once they are set.
    """

    def __init__(self, path: Path, *, start_method: str = "spawn", on_ready=None) -> None:
        self.path = Path(path)
        self.events: dict | None = None
        self.plot_columns: dict | None = None
        self.summary: dict | None = None
        self._on_ready = on_ready
        self.note: str | None = None
        self._ctx = mp.get_context(start_method)
        self._proc: mp.process.BaseProcess | None = None
        self._conn: Connection | None = None
        self._thread = threading.Thread(target=self._wait, name="headless-events", daemon=True)

    def start(self) -> HeadlessEvents:
        reader, writer = self._ctx.Pipe(duplex=False)
        self._proc = self._ctx.Process(
            target=headless_events_main, args=(str(self.path), writer), name="apogee-headless", daemon=True
        )
        self._proc.start()
        writer.close()  # the child's end: closed here, so the read sees EOF if the child dies
        self._conn = reader
        self._thread.start()
        return self

    @property
    def pid(self) -> int | None:
        return None if self._proc is None else self._proc.pid

    def _wait(self) -> None:
        try:
            kind, value = self._conn.recv()
        except (EOFError, OSError):
            if self.note is None:
                code = None if self._proc is None else self._proc.exitcode
                self.note = f"the headless estimate's process ended without an answer (exit code {code})"
            return
        if kind == "events":
            self.events, self.plot_columns, self.summary = value
            if self._on_ready is not None:
                self._on_ready()
        else:
            self.note = value

    def stop(self) -> None:
        proc = self._proc
        if proc is not None and proc.is_alive():
            self.note = self.note or "stopped before it finished"
            proc.kill()
            proc.join(2.0)
        if self._thread.is_alive():
            self._thread.join(2.0)  # the child gone, its read ends (EOF)
        if self._conn is not None:
            with contextlib.suppress(OSError):
                self._conn.close()
