"""Noise a bad radio link makes, for the fuzz tests and ``bench fuzz``: seeded, reproducible."""

from __future__ import annotations

import random

MARKERS = (0xFD, 0xFE)


def random_datagram(rng: random.Random, max_len: int = 300) -> bytes:
    """Uniform random bytes of a random length (1..max_len): what a radio hears between packets."""
    return rng.randbytes(rng.randint(1, max_len))


def framelike_datagram(rng: random.Random) -> bytes:
    """Random bytes that start like a frame: a marker, a payload length that fits or nearly fits,
    MAVLink 2 flags 0 (the shape that passed as a packet before issue 14)."""
    marker = rng.choice(MARKERS)
    payload = rng.randint(0, 255)
    total = (12 if marker == 0xFD else 8) + payload + rng.choice((0, 0, 0, -1, 1, 5))
    head = bytes([marker, payload]) + (b"\x00\x00" if marker == 0xFD else b"")
    return head + rng.randbytes(max(0, total - len(head)))


def noisy_datagram(rng: random.Random) -> bytes:
    """One noise datagram from the mix a bench or test sends: random, or frame-like."""
    return random_datagram(rng) if rng.random() < 0.5 else framelike_datagram(rng)


def noise_before(rng: random.Random, packet: bytes, max_len: int = 64) -> bytes:
    """``packet`` with random bytes in front (a start marker among them half the time)."""
    junk = bytearray(rng.randbytes(rng.randint(1, max_len)))
    if rng.random() < 0.5:
        junk[rng.randrange(len(junk))] = rng.choice(MARKERS)
    return bytes(junk) + packet
