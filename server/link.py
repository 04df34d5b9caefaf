"""Link quality: sequence-gap loss per sender, duplicate suppression across receivers, radio status.

Everything here is plain bookkeeping on packet headers, called from one thread (the dispatcher),
read by others (status API) as a snapshot dict.
"""

from __future__ import annotations

import collections
import time
from dataclasses import dataclass, field


@dataclass(slots=True)
class SequenceTracker:
    """Packets received and lost for one (system_id, component_id), from the 8-bit MAVLink seq.

    Implements: lost += (seq − last − 1) mod 256 when that is < 128 (a forward gap); a larger
    value is a packet arriving late or repeated (counted as ``reordered``, not as loss) — unless
    the next packet follows on from it: then the sender's sequence jumped (it rebooted) and the
    count goes on from there (``restarts``). :meth:`resync` forgets the last seq (a replay seek).
    """

    received: int = 0
    lost: int = 0
    reordered: int = 0
    restarts: int = 0
    last_seq: int = -1
    _jumped_to: int = -1

    def observe(self, seq: int) -> None:
        self.received += 1
        if self.last_seq >= 0:
            gap = (seq - self.last_seq - 1) & 0xFF
            if gap >= 128:
                if self._jumped_to >= 0 and seq == (self._jumped_to + 1) & 0xFF:
                    self.reordered -= 1  # that one was not late: the sequence starts anew there
                    self.restarts += 1
                    self._jumped_to = -1
                    self.last_seq = seq
                    return
                self.reordered += 1
                self._jumped_to = seq
                return
            self.lost += gap
        self._jumped_to = -1
        self.last_seq = seq

    def resync(self) -> None:
        """The next packet starts the count afresh (a discontinuity that is not loss)."""
        self.last_seq = -1
        self._jumped_to = -1

    @property
    def loss_pct(self) -> float:
        total = self.received + self.lost
        return 100.0 * self.lost / total if total else 0.0


class DuplicateFilter:
    """Drops a packet heard again within ``window_s`` (two receivers hearing one rocket).

    The key is (system_id, component_id, seq, msg_id, hash of the packet bytes), so two different
    packets that happen to share a sequence number are both kept.
    """

    def __init__(self, *, window_s: float = 2.0, max_keys: int = 65536) -> None:
        self.window_s = window_s
        self.max_keys = max_keys
        self._seen: dict[tuple, float] = {}
        self._order: collections.deque[tuple[float, tuple]] = collections.deque()
        self.duplicates = 0

    def is_new(self, key: tuple, now_s: float) -> bool:
        order = self._order
        seen = self._seen
        while order and (now_s - order[0][0] > self.window_s or len(order) > self.max_keys):
            t, old = order.popleft()
            if seen.get(old) == t:
                del seen[old]
        if key in seen:
            self.duplicates += 1
            return False
        seen[key] = now_s
        order.append((now_s, key))
        return True


@dataclass(slots=True)
class RadioStatus:
    """The last RADIO_STATUS heard (SiK radios: 0–254 scaled RSSI, noise, error counters)."""

    rssi: int | None = None
    remrssi: int | None = None
    noise: int | None = None
    remnoise: int | None = None
    rxerrors: int | None = None
    fixed: int | None = None
    txbuf: int | None = None
    time_s: float | None = None

    def update(self, msg, now_s: float) -> None:
        self.rssi = int(msg.rssi)
        self.remrssi = int(msg.remrssi)
        self.noise = int(msg.noise)
        self.remnoise = int(msg.remnoise)
        self.rxerrors = int(msg.rxerrors)
        self.fixed = int(msg.fixed)
        self.txbuf = int(msg.txbuf)
        self.time_s = now_s


@dataclass(slots=True)
class LinkQuality:
    """Link quality of the merged (de-duplicated) stream, per sender and in total."""

    senders: dict[tuple[int, int], SequenceTracker] = field(default_factory=dict)
    radio: RadioStatus = field(default_factory=RadioStatus)
    packets: int = 0
    bytes: int = 0
    last_packet_s: float | None = None

    def observe(self, system_id: int, component_id: int, seq: int, nbytes: int, now_s: float) -> None:
        tracker = self.senders.get((system_id, component_id))
        if tracker is None:
            tracker = self.senders[(system_id, component_id)] = SequenceTracker()
        tracker.observe(seq)
        self.packets += 1
        self.bytes += nbytes
        self.last_packet_s = now_s

    def resync(self) -> None:
        """Every sender's next packet starts its count afresh (after a replay seek)."""
        for tracker in list(self.senders.values()):
            tracker.resync()

    def snapshot(self, *, vehicle: tuple[int, int] | None, now_s: float | None = None) -> dict:
        """JSON-ready summary; ``loss_pct`` is the vehicle's (all senders' when none is chosen)."""
        now_s = time.time() if now_s is None else now_s
        senders = dict(self.senders)  # a copy made under the GIL: the dispatcher may add a sender meanwhile
        if vehicle is not None and vehicle in senders:
            trackers = [senders[vehicle]]
        else:
            trackers = list(senders.values())
        received = sum(t.received for t in trackers)
        lost = sum(t.lost for t in trackers)
        return {
            "packets": self.packets,
            "bytes": self.bytes,
            "lost": lost,
            "loss_pct": round(100.0 * lost / (received + lost), 3) if received + lost else 0.0,
            "rssi": self.radio.rssi,
            "remrssi": self.radio.remrssi,
            "noise": self.radio.noise,
            "rxerrors": self.radio.rxerrors,
            "last_packet_age_s": None if self.last_packet_s is None else round(now_s - self.last_packet_s, 3),
            "senders": [
                {
                    "system_id": s,
                    "component_id": c,
                    "received": t.received,
                    "lost": t.lost,
                    "reordered": t.reordered,
                    "restarts": t.restarts,
                    "loss_pct": round(t.loss_pct, 3),
                }
                for (s, c), t in sorted(senders.items())
            ],
        }
