"""The flight computer's own estimate as it arrives, for the state frames' ``onboard`` field.

The importers (``replay.importers``) send the onboard estimate as NAMED_VALUE_FLOAT from
component 191 of the vehicle's system (decoded by
:func:`replay.importers.decode_reference_message`). The dispatcher adds each value here; each
state frame asks for the values at its own vehicle time, so "onboard" is shown beside our
estimate of the same instant (not the newest packet, which runs ahead of the estimator).
"""

from __future__ import annotations

import math
import threading
from collections import deque

FRAME_KEYS = {
    "height_m": "altitude_m",
    "vertical_speed_mps": "vertical_speed_mps",
    "tilt_deg": "tilt_deg",
    "accel_mps2": "accel_mps2",
    "state": "state",
}
"""OnboardReference column → key of the frame's ``onboard`` object."""


class OnboardTrack:
    """Per-column (vehicle time, value) queues; :meth:`at` gives the latest values at or before a time.

    Thread-safe (the dispatcher adds, the worker's receiver asks). Lookups are expected in time
    order: what a lookup has passed is dropped (memory stays bounded in a long live session);
    :meth:`reset` after a replay seek.
    """

    def __init__(self) -> None:
        self._cols: dict[str, deque[tuple[float, float | str]]] = {c: deque() for c in FRAME_KEYS}
        self._lock = threading.Lock()
        self.values = 0
        """Values added since the start (through resets)."""

    def add(self, column: str, time_s: float, value: float | str) -> None:
        """One decoded reference value (``column`` is an OnboardReference field name)."""
        q = self._cols.get(column)
        if q is None or not math.isfinite(time_s):
            return
        if isinstance(value, float) and not math.isfinite(value):
            return
        with self._lock:
            if q and time_s < q[-1][0]:
                q.clear()  # the vehicle clock went back (a seek that was not reset, a reboot)
            q.append((time_s, value))
            self.values += 1

    def reset(self) -> None:
        with self._lock:
            for q in self._cols.values():
                q.clear()

    def at(self, time_s: float) -> dict | None:
        """``{"altitude_m", "vertical_speed_mps", "tilt_deg", "accel_mps2", "state", "time_s"}`` at
        ``time_s``: each the newest value reported at or before it (None where none was), ``time_s``
        the newest of their times; None when the flight computer has reported nothing yet."""
        out: dict = {}
        newest = -math.inf
        with self._lock:
            for column, q in self._cols.items():
                while len(q) >= 2 and q[1][0] <= time_s:
                    q.popleft()
                if q and q[0][0] <= time_s:
                    out[FRAME_KEYS[column]] = q[0][1]
                    newest = max(newest, q[0][0])
                else:
                    out[FRAME_KEYS[column]] = None
        if not math.isfinite(newest):
            return None
        out["time_s"] = newest
        return out
