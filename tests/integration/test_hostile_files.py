"""Big, sparse, garbage and wrong files given to `apogee estimate`, `calibrate` and `replay`
(issue 14, item 11): each command in a child process whose address space is capped as by
``ulimit -v 1500000`` (RLIMIT_AS), on real files. Each must end in one line ``apogee: error: …``
naming the file, within seconds, never a traceback.

On main before this: a 1 GB sparse file or 16 MB of 0xFD under the cap gave a MemoryError and
then a ``BufferError: cannot close exported pointers exist`` traceback (the frame finder's masks
over the whole file: 3 GB for the sparse file, 1.6 GB of candidates for the 0xFD bytes); a file
bigger than the cap was ``[Errno 12] Cannot allocate memory`` with no file named; a directory
was "no such file".
"""

from __future__ import annotations

import os
import resource
import subprocess
import sys
from pathlib import Path

import pytest

APOGEE = Path(sys.executable).with_name("apogee")
ADDRESS_SPACE = 1_500_000 * 1024
"""The issue's ``ulimit -v 1500000`` (KiB)."""


def run_capped(*args: str) -> subprocess.CompletedProcess[str]:
    """``apogee ARGS`` with its address space capped at :data:`ADDRESS_SPACE`."""

    def cap() -> None:
        resource.setrlimit(resource.RLIMIT_AS, (ADDRESS_SPACE, ADDRESS_SPACE))

    exe = [str(APOGEE)] if APOGEE.exists() else [sys.executable, "-m", "server.cli.main"]
    return subprocess.run(
        [*exe, *args],
        capture_output=True,
        text=True,
        timeout=120,
        preexec_fn=cap,
        env={**os.environ, "NO_COLOR": "1"},
    )


def command(kind: str, path: Path, tmp_path: Path) -> list[str]:
    if kind == "estimate":
        return ["estimate", str(path), "--out", str(tmp_path / "out")]
    if kind == "calibrate":
        return ["calibrate", str(path), "--out", str(tmp_path / "cal.json")]
    return ["replay", str(path), "--no-viser", "--port", "0"]


def one_error_line(result: subprocess.CompletedProcess[str], path: Path) -> str:
    """The one ``apogee: error:`` line on stderr (progress lines of the reader aside), naming ``path``."""
    assert "Traceback" not in result.stderr, result.stderr[-3000:]
    assert result.returncode == 1, (result.returncode, result.stderr[-3000:])
    errors = [line for line in result.stderr.splitlines() if line.startswith("apogee: error: ")]
    assert len(errors) == 1, result.stderr[-3000:]
    assert str(path) in errors[0], errors[0]
    return errors[0]


def sparse(path: Path, size: int) -> Path:
    with open(path, "wb") as f:
        f.truncate(size)
    return path


@pytest.mark.parametrize("kind", ["estimate", "calibrate", "replay"])
def test_a_sparse_gigabyte_is_one_line(tmp_path: Path, kind: str) -> None:
    """1 GiB of zeros (a sparse file: no disk used): no frame in it, said in one line."""
    path = sparse(tmp_path / "zeros.tlog", 1 << 30)
    line = one_error_line(run_capped(*command(kind, path, tmp_path)), path)
    # the file read (no IMU in it) or, where the station's own address space leaves no room to
    # map 1 GiB, too big for this process's memory: either way said, never a MemoryError
    assert "no IMU" in line or "more than this process's memory can read" in line, line


def test_a_file_bigger_than_the_address_space_is_read_a_window_at_a_time(tmp_path: Path) -> None:
    """4 GiB of zeros under a 1.5 GB address space: read through (main: mapped whole, so 'more than
    this process's memory can read'); nothing in it, said in one line."""
    path = sparse(tmp_path / "huge.tlog", 4 << 30)
    line = one_error_line(run_capped(*command("estimate", path, tmp_path)), path)
    assert "no IMU" in line, line


def test_a_flight_with_gigabytes_of_garbage_inside_reads_as_the_flight(tmp_path: Path) -> None:
    """A real (simulated) flight's records cut in two by a 3 GiB hole of zeros: under the 1.5 GB
    address space `apogee estimate` reads it in windows and its est.csv is the flight's, byte for
    byte (the hole counted as bad bytes); main: the file could not be mapped."""
    flight = tmp_path / "flight.tlog"
    subprocess.run(
        [str(APOGEE), "simulate", "--preset", "model", "--out", str(flight), "--truth", str(flight) + ".csv"],
        check=True,
        capture_output=True,
        timeout=300,
    )
    data = flight.read_bytes()
    from replay.mavio.frames import index_frames

    index = index_frames(data)
    cut = int(index.start[len(index) // 2]) - 8  # a record boundary mid-flight
    holed = tmp_path / "holed.tlog"
    with open(holed, "wb") as f:
        f.write(data[:cut])
        f.seek(cut + (3 << 30))  # a sparse hole: no disk used
        f.write(data[cut:])
    assert holed.stat().st_size > 3 << 30
    outs = []
    for path in (flight, holed):
        out = tmp_path / f"out-{path.stem}"
        out.mkdir()
        result = run_capped("estimate", str(path), "--out", str(out / "est.csv"))
        assert result.returncode == 0 and "Traceback" not in result.stderr, result.stderr[-3000:]
        outs.append(sorted(out.iterdir()))
    assert [p.name for p in outs[0]] == [p.name for p in outs[1]] and outs[0]
    for a, b in zip(*outs, strict=True):
        assert a.read_bytes() == b.read_bytes(), f"{a.name} differs"


@pytest.mark.parametrize("kind", ["estimate", "replay"])
def test_a_file_of_start_markers_is_read_in_bounded_memory(tmp_path: Path, kind: str) -> None:
    """16 MB of 0xFD: every byte a frame candidate (a whole-file table of them was 1.6 GB); and a
    MAVLink 1 DEBUG header at every byte (0xFE: 254-byte frames, each checked — 17 min on main)."""
    for byte in (0xFD, 0xFE):
        path = tmp_path / f"markers-{byte:x}.tlog"
        path.write_bytes(bytes([byte]) * (16 * 1024 * 1024 if byte == 0xFD else 2 * 1024 * 1024))
        line = one_error_line(run_capped(*command(kind, path, tmp_path)), path)
        assert "no IMU" in line, line


@pytest.mark.parametrize("kind", ["estimate", "calibrate", "replay"])
def test_a_directory_or_a_device_is_named(tmp_path: Path, kind: str) -> None:
    line = one_error_line(run_capped(*command(kind, tmp_path, tmp_path)), tmp_path)
    assert "a directory, not a file" in line and "no such file" not in line, line
    line = one_error_line(run_capped(*command(kind, Path("/dev/null"), tmp_path)), Path("/dev/null"))
    assert "not a regular file" in line, line
