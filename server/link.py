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
    """Drops a packet heard again (two receivers hearing one rocket).

    The key is (system_id, component_id, seq, msg_id, hash of the packet bytes), so two different
    packets that happen to share a sequence number are both kept. A key heard again within
    ``window_s`` is a copy; heard first by another receiver, within ``copy_window_s`` — a second
    receiver seconds behind (a relay over a slow link, the machine paused between two copies: a
    2 s window alone recorded one copy in 27,497 twice). A sender's seq comes round every 256 of
    its packets, so the same bytes from the same receiver after ``window_s`` are new (a
    heartbeat that did not change).
    """

    def __init__(self, *, window_s: float = 2.0, copy_window_s: float = 10.0, max_keys: int = 65536) -> None:
        self.window_s = window_s
        self.copy_window_s = max(copy_window_s, window_s)
        self.max_keys = max_keys
        self._seen: dict[tuple, tuple[float, int | None]] = {}
        """key -> (when, which source heard it first)"""
        self._order: collections.deque[tuple[float, tuple]] = collections.deque()
        self.duplicates = 0

    def is_new(self, key: tuple, now_s: float, source_id: int | None = None) -> bool:
        order = self._order
        seen = self._seen
        while order and (now_s - order[0][0] > self.copy_window_s or len(order) > self.max_keys):
            t, old = order.popleft()
            if seen.get(old, (None,))[0] == t:
                del seen[old]
        heard = seen.get(key)
        if heard is not None:
            age = now_s - heard[0]
            if age <= self.window_s or (heard[1] != source_id and age <= self.copy_window_s):
                self.duplicates += 1
                return False
        seen[key] = (now_s, source_id)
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


MAX_SENDERS = 32
"""Senders tracked one by one; the rest are an "others" total (a flood of forged sender ids
grew /api/status to 1.9 MB with 7,525 senders, issue 14)."""


@dataclass(slots=True)
class LinkQuality:
    """Link quality of the merged (de-duplicated) stream, per sender and in total.

    At most ``max_senders`` senders have a :class:`SequenceTracker`. Which ones: the Space-Saving
    rule (Metwally, Agrawal & El Abbadi 2005) — a new sender takes the place of the one with the
    smallest weight and starts from that weight + 1, so any sender with more than 1/max_senders
    of the packets (the vehicle) keeps its place however many one-packet senders pass. Packets of
    senders without a place are counted in ``others_packets``.

    The parser (:mod:`server.framing`) only hands over packets with a valid CRC of a known
    message, or unknown-id packets the framing confirmed from a sender already heard with a valid
    CRC, so noise does not make senders here.
    """

    senders: dict[tuple[int, int], SequenceTracker] = field(default_factory=dict)
    radio: RadioStatus = field(default_factory=RadioStatus)
    packets: int = 0
    bytes: int = 0
    last_packet_s: float | None = None
    max_senders: int = MAX_SENDERS
    others_packets: int = 0
    """Packets of senders that lost their place in :attr:`senders` (counted when they lose it)."""
    evicted: int = 0
    """How many times a sender lost its place to a new one."""
    _weight: dict[tuple[int, int], int] = field(default_factory=dict)

    def observe(self, system_id: int, component_id: int, seq: int, nbytes: int, now_s: float) -> None:
        key = (system_id, component_id)
        tracker = self.senders.get(key)
        if tracker is None:
            tracker = self._admit(key)
        tracker.observe(seq)
        self._weight[key] += 1
        self.packets += 1
        self.bytes += nbytes
        self.last_packet_s = now_s

    def _admit(self, key: tuple[int, int]) -> SequenceTracker:
        """A place for a new sender: free, or taken from the lightest one (Space-Saving)."""
        weight = 0
        if len(self.senders) >= self.max_senders:
            lightest = min(self._weight, key=self._weight.__getitem__)
            weight = self._weight.pop(lightest)
            self.others_packets += self.senders.pop(lightest).received
            self.evicted += 1
        self._weight[key] = weight
        tracker = self.senders[key] = SequenceTracker()
        return tracker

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
            "others": {"packets": self.others_packets, "evicted": self.evicted},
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
