"""MAVLink payloads → numpy structured arrays, a whole file's messages of a type at once.

The dtype of each message is made from pymavlink's own description of it (its ``struct`` format
and wire-order field names), so every field of the dialect — a magnetometer in HIGHRES_IMU, an
array such as ATTITUDE_QUATERNION's ``repr_offset_q`` — is a column without a line of code here.
MAVLink 2 senders drop the payload's trailing zero bytes and MAVLink 1 frames lack the extension
fields: both are zero-filled, as pymavlink does.
"""

from __future__ import annotations

import functools
import os
import re
from dataclasses import dataclass

import numpy as np
from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from replay.mavio.frames import FrameIndex, TlogStats, frame_windows
from replay.mavio.tlog import FileTooBig

__all__ = [
    "FileColumns",
    "collect_payloads",
    "message_dtype",
    "payload_columns",
    "payloads_by_sender",
    "read_message_columns",
]

_STRUCT_TO_NUMPY = {
    "Q": "<u8",
    "q": "<i8",
    "I": "<u4",
    "i": "<i4",
    "H": "<u2",
    "h": "<i2",
    "B": "u1",
    "b": "i1",
    "f": "<f4",
    "d": "<f8",
}
_NAME_TO_CLASS = {cls.msgname: cls for cls in mavlink2.mavlink_map.values()}


@functools.cache
def message_dtype(name: str) -> np.dtype:
    """The packed payload of message ``name`` as a numpy structured dtype (wire order, no padding).

    Raises:
        ValueError: ``name`` is not a message of the ardupilotmega dialect.
    """
    cls = _NAME_TO_CLASS.get(name)
    if cls is None:
        raise ValueError(f"unknown MAVLink message type {name!r}; use a name such as HIGHRES_IMU")
    fmt = cls.unpacker.format
    fmt = fmt.decode() if isinstance(fmt, bytes) else fmt
    tokens = re.findall(r"(\d*)([a-zA-Z])", fmt)
    fields = []
    for field_name, (count, code) in zip(cls.ordered_fieldnames, tokens, strict=True):
        n = int(count or 1)
        if code in ("c", "s"):
            fields.append((field_name, f"S{n}"))
        elif n > 1:
            fields.append((field_name, _STRUCT_TO_NUMPY[code], (n,)))
        else:
            fields.append((field_name, _STRUCT_TO_NUMPY[code]))
    dtype = np.dtype(fields)
    if dtype.itemsize != cls.unpacker.size:  # pragma: no cover - a format this module misreads
        raise ValueError(f"{name}: dtype of {dtype.itemsize} bytes for a {cls.unpacker.size}-byte payload")
    return dtype


def payload_columns(data: np.ndarray, index: FrameIndex, name: str) -> np.ndarray:
    """The payloads of the frames in ``index`` (all of message ``name``) as one structured array.

    Args:
        data: the file's bytes, or a window of them (uint8 array; ``index``'s offsets into it).
        index: the frames, e.g. ``index_frames(...)`` filtered to one message id.
        name: their message type.
    """
    dtype = message_dtype(name)
    size = dtype.itemsize
    start = index.payload_start
    length = np.minimum(index.payload_end - start, size)
    whole = start + size <= len(data)
    windows = np.lib.stride_tricks.sliding_window_view(data, size) if len(data) >= size else None
    if windows is not None and whole.all():  # one row copy per frame: the `size` bytes at each payload
        raw = windows[start]
    else:
        raw = np.zeros((len(start), size), dtype=np.uint8)
        if np.any(whole):
            raw[whole] = windows[start[whole]]
    for k in np.flatnonzero(~whole).tolist():  # a payload near the end of the file
        raw[k, : length[k]] = data[start[k] : start[k] + length[k]]
    # the bytes after a short payload (MAVLink 2 drops trailing zeros) are its CRC: zero them, one
    # payload length at a time (a few lengths; a mask over all rows was 3 copies of the payloads)
    short = length < size
    if np.any(short):
        for n in np.unique(length[short]).tolist():
            raw[np.flatnonzero(length == n), n:] = 0
    return raw.view(dtype).ravel()


def payloads_by_sender(
    data: np.ndarray, index: FrameIndex, names: set[str] | frozenset[str]
) -> dict[tuple[tuple[int, int], str], tuple[np.ndarray, np.ndarray]]:
    """Group the frames of message types ``names`` by sender, each group decoded to columns.

    Returns:
        ``{((system id, component id), name): (structured array, file-order frame numbers)}``,
        each group in file order.
    """
    ids = {_NAME_TO_CLASS[name].id: name for name in names if name in _NAME_TO_CLASS}
    out = {}
    for msgid, name in ids.items():
        rows = np.flatnonzero(index.msgid == msgid)
        if len(rows) == 0:
            continue
        senders = index.sender[rows]
        for sender in np.unique(senders).tolist():
            mine = rows[senders == sender]
            arr = payload_columns(data, _subset(index, mine), name)
            out[((sender >> 8, sender & 0xFF), name)] = (arr, mine)
    return out


@dataclass(slots=True)
class FileColumns:
    """A tlog's payloads of some message types, grouped by sender, and what the whole file held."""

    groups: dict[tuple[tuple[int, int], str], tuple[np.ndarray, np.ndarray]]
    """``{((system id, component id), name): (structured array, file-order frame numbers)}``."""
    frames: int
    """Intact frames in the file."""
    by_sender: dict[tuple[int, int], int]
    """Frames per sender."""
    first_of: dict[int, tuple[int, tuple[int, int]]]
    """Per message id: (file-order number, sender) of its first frame."""

    def first_sender(self, msgids) -> tuple[int, int] | None:
        """The sender of the first frame (in file order) whose id is one of ``msgids``."""
        hits = [self.first_of[i] for i in msgids if i in self.first_of]
        return min(hits)[1] if hits else None


def collect_payloads(
    path: str | os.PathLike[str],
    names: set[str] | frozenset[str],
    stats: TlogStats | None = None,
    *,
    segment_bytes: int | None = None,
) -> FileColumns:
    """The payloads of message types ``names`` in a tlog, read a window at a time.

    The file is framed window by window (:func:`replay.mavio.frames.frame_windows`: memory bounded
    whatever the file's size, corruption skipped and counted in ``stats``); each window's payloads
    of the wanted types become columns (:func:`payloads_by_sender`) before the next is read, and
    only those columns are kept — what the file holds of the wanted types, not the file.
    """
    try:
        return _collect_payloads(path, names, stats, segment_bytes)
    except MemoryError as exc:  # the wanted columns did not fit: said in one line naming the file
        raise FileTooBig(path, os.stat(path).st_size, str(exc) or "out of memory") from None


def _collect_payloads(path, names, stats, segment_bytes) -> FileColumns:
    kwargs = {} if segment_bytes is None else {"segment_bytes": segment_bytes}
    parts: dict[tuple[tuple[int, int], str], list[tuple[np.ndarray, np.ndarray]]] = {}
    by_sender: dict[tuple[int, int], int] = {}
    first_of: dict[int, tuple[int, tuple[int, int]]] = {}
    frames = 0
    for window, _base, index in frame_windows(path, stats, **kwargs):
        if len(index) == 0:
            continue
        for key, (arr, order) in payloads_by_sender(window, index, names).items():
            parts.setdefault(key, []).append((arr, order + frames))
        senders, counts = np.unique(index.sender, return_counts=True)
        for sender, count in zip(senders.tolist(), counts.tolist(), strict=True):
            key = (sender >> 8, sender & 0xFF)
            by_sender[key] = by_sender.get(key, 0) + count
        ids, first = np.unique(index.msgid, return_index=True)
        for msgid, k in zip(ids.tolist(), first.tolist(), strict=True):
            if msgid not in first_of:
                sender = int(index.sender[k])
                first_of[msgid] = (frames + k, (sender >> 8, sender & 0xFF))
        frames += len(index)
    groups = {}
    for key, chunks in parts.items():
        if len(chunks) == 1:
            groups[key] = chunks[0]
        else:
            groups[key] = (np.concatenate([a for a, _ in chunks]), np.concatenate([o for _, o in chunks]))
        chunks.clear()
    return FileColumns(groups, frames, by_sender, first_of)


def read_message_columns(
    path: str | os.PathLike[str], names: set[str], *, stats: TlogStats | None = None
) -> dict[str, np.ndarray]:
    """The messages of types ``names`` in a tlog, every sender's, as one structured array per type.

    The file is read a window at a time (:func:`collect_payloads`, corruption skipped and counted
    in ``stats``); each array is in file order. A type absent from the file has an empty array.
    """
    for name in names:
        message_dtype(name)  # a clear error for a name outside the dialect
    groups = collect_payloads(path, names, stats).groups
    out = {}
    for name in names:
        parts = [(arr, order) for (_, kind), (arr, order) in groups.items() if kind == name]
        if not parts:
            out[name] = np.zeros(0, dtype=message_dtype(name))
            continue
        arr = np.concatenate([a for a, _ in parts])
        order = np.concatenate([o for _, o in parts])
        out[name] = arr[np.argsort(order, kind="stable")]
    return out


def _subset(index: FrameIndex, rows: np.ndarray) -> FrameIndex:
    return FrameIndex(
        timestamp_us=index.timestamp_us[rows],
        start=index.start[rows],
        end=index.end[rows],
        msgid=index.msgid[rows],
        v2=index.v2[rows],
        signed=index.signed[rows],
        sender=index.sender[rows],
    )
