"""Keep the newest value, cap the rate: the one mechanism every publisher of states uses.

A producer offers values faster than a consumer may take them (the estimator makes 400 states a
second; a websocket client takes 60, the viser scene draws 60). Nothing is queued: an offer
replaces the value not yet taken, so what is released is always the newest, and it is released
at most once per period. As viser's ``infra/_async_message_buffer.py`` drops a message made
outdated by a newer one with the same key, :class:`LatestByKey` keeps one value per key.

Used by the estimator worker's state emission (``server.worker``), each websocket client of the
hub (``server.hub``) and the 3D scene's draws (``web.scene``). Not thread-safe by itself: each
user offers and takes under its own lock, or on one thread or event loop.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from typing import Generic, TypeVar

K = TypeVar("K")
V = TypeVar("V")


class RateCap(Generic[V]):
    """The newest value offered, released at most once per ``period_s`` (older values dropped).

    Args:
        period_s: shortest time between two releases (s, same clock as the ``now_s`` passed in;
            0 = no cap). A call may pass its own period (the worker's depends on whether it is
            behind).
    """

    __slots__ = ("_value", "last_s", "offered", "period_s", "released")

    def __init__(self, period_s: float = 0.0) -> None:
        if not period_s >= 0:
            raise ValueError(f"RateCap: period_s must be >= 0 s, got {period_s}")
        self.period_s = float(period_s)
        self._value: V | None = None
        self.last_s = -math.inf
        """When the last value was released."""
        self.offered = 0
        self.released = 0

    def offer(self, value: V) -> None:
        """Make ``value`` the one to release next (it replaces one not yet taken). Not None."""
        self._value = value
        self.offered += 1

    def clear(self) -> None:
        """Drop the value not yet taken (after a seek it is stale)."""
        self._value = None

    @property
    def pending(self) -> bool:
        return self._value is not None

    def wait_s(self, now_s: float, period_s: float | None = None) -> float | None:
        """Seconds until the pending value may be released (0: now); None when nothing is pending."""
        if self._value is None:
            return None
        period = self.period_s if period_s is None else period_s
        return max(0.0, self.last_s + period - now_s)

    def take(self, now_s: float, period_s: float | None = None) -> V | None:
        """The pending value if its period since the last release is up (it is released), else None."""
        wait = self.wait_s(now_s, period_s)
        if wait is None or wait > 0:
            return None
        return self.take_now(now_s)

    def take_now(self, now_s: float) -> V | None:
        """The pending value whatever the period (a phase change, a flush); None if there is none."""
        value, self._value = self._value, None
        if value is not None:
            self.last_s = now_s
            self.released += 1
        return value


class LatestByKey(Generic[K, V]):
    """One :class:`RateCap` per key: the newest value of each kind, each kind at its own rate.

    Args:
        periods_s: the period of each known key (s); their order is the order :meth:`take_due`
            releases them in. Keys not listed are accepted after the listed ones, each with the
            period ``default_period_s(key)`` gives (uncapped without it).
    """

    __slots__ = ("_caps", "_default")

    def __init__(
        self,
        periods_s: Mapping[K, float] | None = None,
        *,
        default_period_s: Callable[[K], float] | None = None,
    ) -> None:
        self._caps: dict[K, RateCap[V]] = {k: RateCap(p) for k, p in (periods_s or {}).items()}
        self._default = default_period_s

    def offer(self, key: K, value: V) -> None:
        cap = self._caps.get(key)
        if cap is None:
            cap = self._caps[key] = RateCap(0.0 if self._default is None else self._default(key))
        cap.offer(value)

    def clear(self, key: K) -> None:
        cap = self._caps.get(key)
        if cap is not None:
            cap.clear()

    def wait_s(self, now_s: float) -> float | None:
        """Seconds until the next pending value may be released; None when nothing is pending."""
        waits = [w for cap in self._caps.values() if (w := cap.wait_s(now_s)) is not None]
        return min(waits) if waits else None

    def take_due(self, now_s: float) -> list[tuple[K, V]]:
        """Every value whose period is up, in key order (each released)."""
        out = []
        for key, cap in self._caps.items():
            value = cap.take(now_s)
            if value is not None:
                out.append((key, value))
        return out
