"""The ring of past states that delayed measurements are compared with (PX4 ``RingBuffer``).

A GNSS fix is valid ``gps_delay_s`` before its stamp, a barometer reading ``baro_delay_s``: each is
fused against the state *of then*, interpolated from this ring of ``(time, p_ned, v_ned)`` rows
that every IMU step appends to. A reset or a heading rotation moves the past with the present
(:func:`history_shift`, :func:`history_rotate_about_down`), so that a later measurement's "then"
is the corrected one.

The ring is a (:data:`HISTORY_LEN`, :data:`HISTORY_COLS`) array; its head (``hist_i``) and fill
(``hist_n``) are fields of the filter memory (:mod:`estimator.eskf.memory`).
"""

from __future__ import annotations

import numpy as np

from estimator.eskf.memory import HISTORY_COLS, HISTORY_LEN
from estimator.eskf.state_layout import P_I, V_I
from estimator.jit import njit

HIST_T = 0
"""Column of the time (s)."""
HIST_P = 1
"""First of the three columns of p_ned (m)."""
HIST_V = 4
"""First of the three columns of v_ned (m/s)."""
assert HIST_V + 3 == HISTORY_COLS


def new_history() -> np.ndarray:
    """An empty ring (its head and fill are in the memory record)."""
    return np.zeros((HISTORY_LEN, HISTORY_COLS))


@njit(cache=True)
def history_push(hist: np.ndarray, mem: np.ndarray, t: float, x: np.ndarray) -> None:
    """Append (t, p, v) of the nominal state ``x`` to the ring."""
    m = mem[0]
    i = m.hist_i
    hist[i, HIST_T] = t
    for k in range(3):
        hist[i, HIST_P + k] = x[P_I + k]
        hist[i, HIST_V + k] = x[V_I + k]
    m.hist_i = (i + 1) % hist.shape[0]
    if m.hist_n < hist.shape[0]:
        m.hist_n += 1


@njit(cache=True)
def history_state(hist: np.ndarray, mem: np.ndarray, t: float, x: np.ndarray, out: np.ndarray) -> None:
    """out = (p, v) at time ``t`` from the ring, interpolated; the current state if ``t`` is newer.

    Implements: out = s_j + a (s_{j+1} − s_j), a = (t − t_j) / (t_{j+1} − t_j), for the newest row j
    with t_j <= t; older than the whole ring: its oldest row.
    """
    m = mem[0]
    n = m.hist_n
    size = hist.shape[0]
    newest = (m.hist_i - 1) % size
    if n == 0 or t >= hist[newest, HIST_T]:
        for k in range(3):
            out[k] = x[P_I + k]
            out[3 + k] = x[V_I + k]
        return
    later = newest
    for back in range(1, n):
        j = (newest - back) % size
        if hist[j, HIST_T] <= t:
            t0 = hist[j, HIST_T]
            t1 = hist[later, HIST_T]
            a = (t - t0) / (t1 - t0) if t1 > t0 else 0.0
            for k in range(6):
                out[k] = hist[j, HIST_P + k] + a * (hist[later, HIST_P + k] - hist[j, HIST_P + k])
            return
        later = j
    for k in range(6):  # older than the whole ring: the oldest we have
        out[k] = hist[later, HIST_P + k]


@njit(cache=True)
def history_shift(hist: np.ndarray, mem: np.ndarray, col: int, delta: float) -> None:
    """Add ``delta`` to column ``col`` of every row held (a reset of that component)."""
    for j in range(mem[0].hist_n):
        hist[j, col] += delta


@njit(cache=True)
def history_rotate_about_down(hist: np.ndarray, mem: np.ndarray, c: float, s: float) -> None:
    """Turn the horizontal position and velocity of every row held by the angle with cos ``c``, sin ``s``
    about NED down: (n, e) ← (c n − s e, s n + c e)."""
    for j in range(mem[0].hist_n):
        for col in (HIST_P, HIST_V):
            n_ = hist[j, col]
            e_ = hist[j, col + 1]
            hist[j, col] = c * n_ - s * e_
            hist[j, col + 1] = s * n_ + c * e_
