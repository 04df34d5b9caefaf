"""server.worker.PipeQueue: a one-way multiprocessing pipe with the Queue calls the worker uses."""

from __future__ import annotations

import contextlib
import multiprocessing as mp
import queue
import threading

import pytest

from server.worker import PipeQueue


def test_messages_arrive_in_order_and_empty_and_eof_are_told_apart():
    r, w = mp.Pipe(duplex=False)
    reader, writer = PipeQueue(r), PipeQueue(w)
    with pytest.raises(queue.Empty):
        reader.get(timeout=0.01)
    for i in range(100):
        writer.put(("samples", i, list(range(i))))
    assert [reader.get(timeout=1)[1] for _ in range(100)] == list(range(100))
    writer.close()
    with pytest.raises(EOFError):
        reader.get(timeout=1)


def test_writers_on_several_threads_never_interleave_a_message():
    r, w = mp.Pipe(duplex=False)
    reader, writer = PipeQueue(r), PipeQueue(w)
    payload = bytes(200_000)  # larger than the pipe's buffer: each send takes several writes
    got: list = []
    t_read = threading.Thread(target=lambda: got.extend(reader.get(timeout=5) for _ in range(40)))
    t_read.start()
    writers = [
        threading.Thread(target=lambda k=k: [writer.put((k, payload)) for _ in range(10)]) for k in range(4)
    ]
    for t in writers:
        t.start()
    for t in writers:
        t.join(10)
    t_read.join(10)
    assert len(got) == 40 and all(m[1] == payload for m in got)
    assert sorted(m[0] for m in got) == sorted([0, 1, 2, 3] * 10)


def test_a_busy_writer_makes_another_time_out_with_full():
    r, w = mp.Pipe(duplex=False)
    writer = PipeQueue(w)
    started = threading.Event()

    def blocked_send():
        started.set()
        with contextlib.suppress(OSError):  # broken pipe once the reader closes
            writer.put(bytes(1_000_000))  # nobody reads: blocks in the OS pipe while holding the lock

    threading.Thread(target=blocked_send, daemon=True).start()
    started.wait(1)
    with pytest.raises(queue.Full):
        for _ in range(50):  # until the other thread holds the lock
            writer.put(("stop",), timeout=0.05)
    r.close()  # unblocks the writer (broken pipe)
