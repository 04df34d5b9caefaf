"""The replay clock: one cursor in vehicle time over a recorded flight, shared by every viewer.

The cursor moves with the wall clock times the speed (0.1×–20×), or — "as fast as possible" —
as fast as the consumer gets through the data (it then reports its progress with
:meth:`ReplayClock.advance_to`). Pause, seek and jump-to-event move it; every seek increments
:attr:`ReplayClock.generation` so that consumers know their derived state (the estimator, the
3D trail) must be rebuilt for the new position instead of carried over.

Implements: cursor(t_wall) = clamp(cursor₀ + speed · (t_wall − t_wall₀), start, end), with
(cursor₀, t_wall₀) re-anchored at every play, pause, seek and speed change.
"""

from __future__ import annotations

import math
import threading
import time
from collections.abc import Callable, Mapping

MIN_SPEED = 0.1
MAX_SPEED = 20.0
AS_FAST_AS_POSSIBLE = math.inf

EVENT_KEYS = {
    "liftoff": "liftoff_s",
    "burnout": "burnout_s",
    "apogee": "apogee_s",
    "drogue": "drogue_s",
    "main": "main_s",
    "landing": "landing_s",
}
"""Event names accepted by :meth:`ReplayClock.jump` → the est.events.json key holding the time."""


def check_speed(speed: float | str) -> float:
    """A valid speed: 0.1–20, or ``"max"``/``inf``/``0`` for as fast as possible; ValueError otherwise."""
    if isinstance(speed, str):
        if speed.strip().lower() in ("max", "inf", "fastest"):
            return AS_FAST_AS_POSSIBLE
        try:
            speed = float(speed)
        except ValueError:
            raise ValueError(f"replay speed '{speed}': not a number; allowed 0.1-20 or 'max'") from None
    speed = float(speed)
    if speed == 0 or math.isinf(speed) and speed > 0:
        return AS_FAST_AS_POSSIBLE
    if not MIN_SPEED <= speed <= MAX_SPEED:
        raise ValueError(f"replay speed {speed:g} is outside {MIN_SPEED:g}-{MAX_SPEED:g} (or 'max')")
    return speed


def event_time_s(events: Mapping[str, object], name: str) -> float:
    """The time of event ``name`` (liftoff, burnout, apogee, drogue, main, landing) in ``events``.

    ``events`` has est.events.json's keys; ``burnout_s`` is a list (the first burnout is used).
    ValueError when the name is unknown or the event has not happened (is null).
    """
    key = EVENT_KEYS.get(name)
    if key is None:
        raise ValueError(f"event '{name}' is not one of {', '.join(EVENT_KEYS)}")
    value = events.get(key)
    if isinstance(value, list | tuple):
        value = value[0] if value else None
    if value is None or not math.isfinite(float(value)):
        raise ValueError(f"event '{name}' has not been detected in this flight")
    return float(value)


class ReplayClock:
    """A thread-safe replay cursor over ``[start_s, end_s]`` of vehicle time."""

    def __init__(
        self,
        start_s: float,
        end_s: float,
        *,
        speed: float | str = 1.0,
        paused: bool = False,
        held: bool = False,
        wall_clock: Callable[[], float] = time.monotonic,
    ) -> None:
        if not (math.isfinite(start_s) and math.isfinite(end_s)) or end_s < start_s:
            raise ValueError(f"replay clock: end {end_s!r} s must be finite and ≥ start {start_s!r} s")
        self.start_s = float(start_s)
        self.end_s = float(end_s)
        self._now = wall_clock
        self._lock = threading.Lock()
        self._speed = check_speed(speed)
        self._paused = paused
        self._held = held
        self._anchor_cursor_s = self.start_s
        self._anchor_wall_s = self._now()
        self._generation = 0
        self._changed = threading.Condition(self._lock)

    # -- reading ---------------------------------------------------------------------------------
    @property
    def cursor_s(self) -> float:
        with self._lock:
            return self._cursor_locked()

    def _cursor_locked(self) -> float:
        if self._paused or self._held or math.isinf(self._speed):
            return self._anchor_cursor_s
        t = self._anchor_cursor_s + self._speed * (self._now() - self._anchor_wall_s)
        return min(max(t, self.start_s), self.end_s)

    @property
    def speed(self) -> float:
        return self._speed

    @property
    def as_fast_as_possible(self) -> bool:
        return math.isinf(self._speed)

    @property
    def paused(self) -> bool:
        return self._paused

    @property
    def held(self) -> bool:
        """Held at its start until :meth:`release` (the estimator is warming up): not a pause
        the user asked for, and not undone by :meth:`play`."""
        return self._held

    @property
    def generation(self) -> int:
        """Incremented at every seek: state derived before it is stale."""
        return self._generation

    @property
    def at_end(self) -> bool:
        return self.cursor_s >= self.end_s

    def wall_time_until(self, time_s: float) -> float:
        """Wall seconds until the cursor reaches ``time_s`` (0 if passed, inf while paused/as-fast)."""
        with self._lock:
            now_cursor = self._cursor_locked()
            if time_s <= now_cursor:
                return 0.0
            if self._paused or self._held or math.isinf(self._speed):
                return math.inf
            return (time_s - now_cursor) / self._speed

    def snapshot(self) -> dict:
        """The ``{"type": "replay"}`` frame's fields (speed ``null`` when as fast as possible)."""
        with self._lock:
            return {
                "cursor_s": self._cursor_locked(),
                "start_s": self.start_s,
                "end_s": self.end_s,
                "speed": None if math.isinf(self._speed) else self._speed,
                "as_fast_as_possible": math.isinf(self._speed),
                "paused": self._paused,
                "waiting_for_estimator": self._held,
                "generation": self._generation,
            }

    # -- control ---------------------------------------------------------------------------------
    def _reanchor_locked(self) -> None:
        self._anchor_cursor_s = self._cursor_locked()
        self._anchor_wall_s = self._now()

    def play(self) -> None:
        with self._lock:
            self._reanchor_locked()
            if self._anchor_cursor_s >= self.end_s:  # play at the end starts over
                self._anchor_cursor_s = self.start_s
                self._generation += 1
            self._paused = False
            self._changed.notify_all()

    def release(self) -> None:
        """End the hold: the cursor runs from where it is (once; later calls do nothing)."""
        with self._lock:
            if not self._held:
                return
            self._reanchor_locked()
            self._held = False
            self._changed.notify_all()

    def pause(self) -> None:
        with self._lock:
            self._reanchor_locked()
            self._paused = True
            self._changed.notify_all()

    def set_speed(self, speed: float | str) -> float:
        value = check_speed(speed)
        with self._lock:
            self._reanchor_locked()
            self._speed = value
            self._changed.notify_all()
        return value

    def seek(self, time_s: float) -> float:
        """Move the cursor to ``time_s`` (clamped to the flight); returns where it went."""
        time_s = float(time_s)
        if not math.isfinite(time_s):
            raise ValueError(f"seek time {time_s!r} s is not a finite number")
        with self._lock:
            self._anchor_cursor_s = min(max(time_s, self.start_s), self.end_s)
            self._anchor_wall_s = self._now()
            self._generation += 1
            self._changed.notify_all()
            return self._anchor_cursor_s

    def jump(self, event: str, events: Mapping[str, object], *, lead_s: float = 0.0) -> float:
        """Seek to ``lead_s`` before an event (liftoff, burnout, apogee, drogue, main, landing)."""
        return self.seek(event_time_s(events, event) - lead_s)

    def advance_to(self, time_s: float) -> None:
        """As fast as possible: the consumer reports how far it got (never moves backwards)."""
        with self._lock:
            if math.isinf(self._speed) and not (self._paused or self._held):
                self._anchor_cursor_s = min(max(self._anchor_cursor_s, float(time_s)), self.end_s)
                self._anchor_wall_s = self._now()

    def wait_for_change(self, timeout_s: float) -> None:
        """Sleep up to ``timeout_s``, waking early on any play/pause/seek/speed change."""
        with self._lock:
            self._changed.wait(timeout_s)
