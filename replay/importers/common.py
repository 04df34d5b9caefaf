"""What every importer shares: the report, the onboard reference, CSV reading and the data checks.

An importer turns another flight computer's files into three things (an :class:`ImportedFlight`):

- a :class:`~estimator.samples.SensorLog` in SI units and the IMU's body frame, on one vehicle
  clock (seconds, ``>= 0`` because MAVLink ``time_usec`` is unsigned);
- an :class:`OnboardReference`: what the flight computer itself computed (height, vertical
  speed, tilt, its flight state mapped onto :class:`~estimator.state.Phase`), on the same clock;
- an :class:`ImportReport`: what was found, and every real-data problem seen (units, uneven
  sample times, gaps, missing GPS, clock offsets, all-zero or stuck columns). Problems are
  reported, never smoothed over.

The checks here are pure functions on numpy arrays; each returns text for the report.
"""

from __future__ import annotations

import gzip
import io
import math
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from estimator.math.constants import STANDARD_GRAVITY_MPS2
from estimator.samples import SensorLog
from estimator.state import Phase

FloatArray = NDArray[np.float64]

"""g₀ (m/s²), the conversion between g and m/s² used by every importer."""

PHASE_CODES: tuple[Phase, ...] = (
    Phase.PAD,
    Phase.BOOST,
    Phase.COAST,
    Phase.APOGEE,
    Phase.DROGUE,
    Phase.MAIN,
    Phase.LANDED,
)
"""The ``ob_state`` code of the reference stream is the index into this tuple."""


@dataclass(slots=True)
class ImportReport:
    """What an importer found in the files, and what was wrong with them."""

    format: str
    """Importer name (``altos``, ``cats``, ``tars``)."""
    device: str = ""
    """The flight computer, as the files name it (``TeleMega serial 6583 flight 3``)."""
    sources: list[str] = field(default_factory=list)
    """Files read."""
    found: list[str] = field(default_factory=list)
    """One line per stream: counts, rates, units."""
    warnings: list[str] = field(default_factory=list)
    """Real-data problems, one line each."""
    skipped_rows: dict[str, int] = field(default_factory=dict)
    """Malformed rows counted and skipped, per file."""
    time_offset_s: float = 0.0
    """Vehicle time = source time + this (s)."""
    attitude_available: bool = True
    """False when no usable gyro exists: the estimate then gives altitude and phases only."""
    axis_note: str = ""
    """How the body frame was built (e.g. a single-axis accelerometer mapped onto +x)."""

    def warn(self, text: str) -> None:
        if text not in self.warnings:
            self.warnings.append(text)

    def lines(self) -> list[str]:
        """The report as the CLI prints it."""
        out = [f"format: {self.format}" + (f" ({self.device})" if self.device else "")]
        out += [f"read: {s}" for s in self.sources]
        out += [f"found: {s}" for s in self.found]
        if self.axis_note:
            out.append(f"body frame: {self.axis_note}")
        out.append(f"time: vehicle time = source time {self.time_offset_s:+.6g} s")
        out.append(
            "attitude: " + ("available" if self.attitude_available else "UNAVAILABLE (no usable gyro)")
        )
        for name, count in self.skipped_rows.items():
            if count:
                out.append(f"skipped: {count} malformed rows in {name}")
        out += [f"warning: {w}" for w in self.warnings]
        return out

    def __str__(self) -> str:
        return "\n".join(self.lines())


@dataclass(slots=True)
class OnboardReference:
    """The flight computer's own estimate, on the vehicle clock of the imported SensorLog.

    Every column has the shape of ``time_s``; NaN (or ``""`` for ``state``) where the flight
    computer did not report the quantity.
    """

    time_s: FloatArray
    """Vehicle time (s)."""
    height_m: FloatArray
    """Height above the pad (m)."""
    vertical_speed_mps: FloatArray
    """Vertical speed, up positive (m/s)."""
    tilt_deg: FloatArray
    """Angle of the rocket axis from vertical (°)."""
    accel_mps2: FloatArray
    """Axial (or vertical) acceleration as the flight computer reports it (m/s²)."""
    state: NDArray[np.str_]
    """Onboard flight state mapped onto :class:`Phase` values (``""`` when unknown)."""

    def __post_init__(self) -> None:
        n = len(self.time_s)
        for name in ("height_m", "vertical_speed_mps", "tilt_deg", "accel_mps2", "state"):
            if len(getattr(self, name)) != n:
                raise ValueError(f"OnboardReference: {name} has {len(getattr(self, name))} rows, time_s {n}")

    @classmethod
    def empty(cls) -> OnboardReference:
        z = np.zeros(0)
        return cls(z, z.copy(), z.copy(), z.copy(), z.copy(), np.zeros(0, dtype="<U8"))

    def __len__(self) -> int:
        return len(self.time_s)


@dataclass(slots=True)
class ImportedFlight:
    """An imported flight: sensor samples, the onboard reference and the report."""

    log: SensorLog
    reference: OnboardReference
    report: ImportReport


# --------------------------------------------------------------------------- CSV reading


_MAGIC = (
    (b"\x1f\x8b", "gzip data (name it .gz)"),
    (b"PK\x03\x04", "a zip archive"),
    (b"\x7fELF", "an executable (ELF)"),
    (b"%PDF", "a PDF document"),
    (b"\x89PNG", "a PNG image"),
    (b"SQLite format 3\x00", "an SQLite database"),
)
_SNIFF_BYTES = 8192


def binary_kind(head: bytes) -> str | None:
    """What ``head`` (a file's first bytes) is when it is not text, else None.

    Text is what a CSV export is: UTF-8 (a multi-byte character cut at the end of ``head`` is
    allowed) with no NUL and under 1 % other control bytes than tab, CR, LF and form feed. Known
    formats by their magic bytes; a tlog by its first record (8-byte timestamp, then a MAVLink
    start byte 0xFD or 0xFE).
    """
    for magic, name in _MAGIC:
        if head.startswith(magic):
            return name
    if len(head) > 9 and head[8] in (0xFD, 0xFE) and b"\x00" in head[:8]:
        return "a MAVLink telemetry log (.tlog: replay it, do not import it)"
    control = sum(1 for b in head if b < 32 and b not in (9, 10, 12, 13))
    try:
        head.decode("utf-8")
        utf8 = True
    except UnicodeDecodeError as exc:
        utf8 = exc.start >= len(head) - 3  # a character cut by the sniff
    if b"\x00" in head or not utf8 or control > len(head) // 100:
        return f"binary data (first bytes {head[:8].hex(' ')})"
    return None


def open_text(path: Path) -> io.TextIOBase:
    """Open a CSV as text; ``.gz`` files are decompressed on the fly.

    Raises:
        ValueError: ``path`` is a directory, or holds binary data (named, never echoed).
    """
    if path.is_dir():
        raise ValueError(f"{path} is a directory; give the exported CSV file inside it")
    opener = gzip.open if path.suffix == ".gz" else open
    with opener(path, "rb") as raw:
        kind = binary_kind(raw.read(_SNIFF_BYTES))
    if kind is not None:
        raise ValueError(f"{path}: {kind}, not a CSV export")
    if path.suffix == ".gz":
        return io.TextIOWrapper(gzip.open(path, "rb"), encoding="utf-8", errors="replace")
    return open(path, encoding="utf-8", errors="replace")  # noqa: SIM115 - returned to the caller


@dataclass(slots=True)
class CsvTable:
    """Columns of one CSV file: numeric columns as float arrays, text columns as str arrays."""

    path: Path
    header: list[str]
    numeric: dict[str, FloatArray]
    text: dict[str, NDArray[np.str_]]
    rows: int
    skipped: int
    first_skipped_line: int | None

    def column(self, name: str) -> FloatArray:
        if name not in self.numeric:
            raise ValueError(f"{self.path.name}: no column {name!r}; columns are {', '.join(self.header)}")
        return self.numeric[name]


def _unique_names(raw: Sequence[str]) -> list[str]:
    """Strip names and the leading ``#``; a repeated name gets ``#2``, ``#3``... appended."""
    seen: dict[str, int] = {}
    out = []
    for name in raw:
        name = name.strip().lstrip("#").strip()
        seen[name] = seen.get(name, 0) + 1
        out.append(name if seen[name] == 1 else f"{name}#{seen[name]}")
    return out


def read_csv(
    path: Path, *, numeric: Iterable[str], text: Iterable[str] = (), optional: Iterable[str] = ()
) -> CsvTable:
    """Read the named columns of a comma-separated file with a header row.

    A row with the wrong number of fields, or a value in a wanted numeric column that is not a
    number (``NaN`` is a number), is counted and skipped — the rest of the file is kept.

    Raises:
        ValueError: a required column is missing (the message lists the columns present).
    """
    numeric = list(numeric)
    text = list(text)
    optional_set = set(optional)
    with open_text(path) as fh:
        header_line = fh.readline()
        if not header_line.strip():
            raise ValueError(f"{path}: empty file, expected a header row")
        header = _unique_names(header_line.rstrip("\r\n").split(","))
        missing = [c for c in [*numeric, *text] if c not in header and c not in optional_set]
        if missing:
            raise ValueError(
                f"{path.name}: missing column(s) {', '.join(missing)}; columns are {', '.join(header)}"
            )
        num_idx = [(c, header.index(c)) for c in numeric if c in header]
        txt_idx = [(c, header.index(c)) for c in text if c in header]
        num_vals: dict[str, list[float]] = {c: [] for c, _ in num_idx}
        txt_vals: dict[str, list[str]] = {c: [] for c, _ in txt_idx}
        width = len(header)
        skipped = 0
        first_bad: int | None = None
        rows = 0
        for lineno, line in enumerate(fh, start=2):
            if not line.strip():
                continue
            parts = line.rstrip("\r\n").split(",")
            if len(parts) != width:
                skipped += 1
                first_bad = first_bad or lineno
                continue
            try:
                values = [float(parts[i]) for _, i in num_idx]
            except ValueError:
                skipped += 1
                first_bad = first_bad or lineno
                continue
            for (c, _), v in zip(num_idx, values, strict=True):
                num_vals[c].append(v)
            for c, i in txt_idx:
                txt_vals[c].append(parts[i].strip())
            rows += 1
    return CsvTable(
        path=path,
        header=header,
        numeric={c: np.asarray(v, dtype=np.float64) for c, v in num_vals.items()},
        text={c: np.asarray(v, dtype=np.str_) for c, v in txt_vals.items()},
        rows=rows,
        skipped=skipped,
        first_skipped_line=first_bad,
    )


def find_file(directory: Path, stem: str) -> Path | None:
    """``directory/stem.csv`` or ``directory/stem.csv.gz`` (or any ``*stem.csv[.gz]``), if present."""
    for name in (f"{stem}.csv", f"{stem}.csv.gz"):
        if (directory / name).is_file():
            return directory / name
    matches = sorted(p for p in directory.glob(f"*{stem}.csv*") if p.name.endswith((".csv", ".csv.gz")))
    return matches[0] if matches else None


# --------------------------------------------------------------------------- checks


def clean_times(
    stream: str, time_s: FloatArray, columns: dict[str, np.ndarray], report: ImportReport
) -> tuple[FloatArray, dict[str, np.ndarray]]:
    """Drop rows with a non-finite time or a time equal to the previous row's; sort if needed.

    Duplicated time stamps (AltosUI repeats whole rows) keep the first row. Everything dropped
    is counted in the report.
    """
    keep = np.isfinite(time_s)
    if (~keep).any():
        report.warn(f"{stream}: {int((~keep).sum())} rows without a valid time stamp dropped")
    t = time_s[keep]
    cols = {k: v[keep] for k, v in columns.items()}
    if len(t) > 1 and np.any(np.diff(t) < 0):
        back = int((np.diff(t) < 0).sum())
        report.warn(f"{stream}: time goes backwards {back} times; rows sorted by time")
        order = np.argsort(t, kind="stable")
        t = t[order]
        cols = {k: v[order] for k, v in cols.items()}
    if len(t) > 1:
        dup = np.concatenate([[False], np.diff(t) == 0])
        if dup.any():
            report.warn(
                f"{stream}: {int(dup.sum())} rows repeat the previous row's time stamp "
                f"(first at t = {t[dup][0]:.3f} s); the first row of each time kept"
            )
            t = t[~dup]
            cols = {k: v[~dup] for k, v in cols.items()}
    return t, cols


def rate_segments(
    time_s: FloatArray, *, window: int = 21, min_len: int = 20
) -> list[tuple[float, float, float]]:
    """Stretches of constant sample rate: ``[(start_s, end_s, rate_hz), ...]``.

    The local interval is the running median of ``window`` intervals, rounded to 2 significant
    digits; a stretch shorter than ``min_len`` samples is merged into its neighbour.
    """
    dt = np.diff(time_s)
    if dt.size == 0:
        return []
    pad = window // 2
    padded = np.pad(dt, pad, mode="edge")
    local = np.median(np.lib.stride_tricks.sliding_window_view(padded, window), axis=1)
    # the local rate, rounded to 2 significant digits (99.0 and 101 Hz are both 100 Hz)
    rate = np.where(local > 0, 1.0 / np.where(local > 0, local, 1.0), np.inf)
    finite = np.isfinite(rate)
    level = np.ones_like(rate)
    level[finite] = 10 ** (np.floor(np.log10(rate[finite])) - 1)
    local = np.where(finite, 1.0 / (np.round(rate / level) * level), 0.0)
    segments: list[list[float]] = []
    start = 0
    for i in range(1, len(local) + 1):
        if i == len(local) or local[i] != local[start]:
            if segments and (i - start) < min_len:
                segments[-1][1] = float(time_s[i])
            elif not segments and (i - start) < min_len and i < len(local):
                local[start:i] = local[i]  # a short start joins the next stretch
                continue
            else:
                segments.append([float(time_s[start]), float(time_s[i]), float(local[start])])
            start = i
    merged: list[tuple[float, float, float]] = []
    for s0, s1, d in segments:
        rate = 1.0 / d if d > 0 else math.inf
        if merged and abs(merged[-1][2] - rate) < 0.15 * merged[-1][2]:
            merged[-1] = (merged[-1][0], s1, merged[-1][2])  # within 15 %: the same rate
        else:
            merged.append((s0, s1, rate))
    # each stretch's rate from its own samples: 1 / the median interval inside it
    out = []
    for s0, s1, rate in merged:
        inside = dt[(time_s[:-1] >= s0) & (time_s[1:] <= s1)]
        med = float(np.median(inside)) if inside.size else 0.0
        out.append((s0, s1, 1.0 / med if med > 0 else rate))
    return out


def describe_timing(
    stream: str, time_s: FloatArray, report: ImportReport, *, nominal_hz: float | None = None
) -> str:
    """Rate, rate changes, jitter and gaps of one stream; uneven times and gaps become warnings.

    A gap is an interval longer than 3× the local (running-median) interval, so a log that drops
    from 100 Hz in flight to 10 Hz under the parachute reports a rate change, not 2000 gaps.
    Returns the "found" line for the stream.
    """
    n = len(time_s)
    if n < 2:
        return f"{stream}: {n} samples"
    dt = np.diff(time_s)
    med = float(np.median(dt))
    rate = 1.0 / med if med > 0 else math.inf
    segments = rate_segments(time_s)
    line = f"{stream}: {n} samples, {time_s[0]:.3f}…{time_s[-1]:.3f} s, median {rate:.1f} Hz"
    if len(segments) > 1:
        line += "; rate changes: " + ", ".join(f"{r:.3g} Hz {a:.2f}–{b:.2f} s" for a, b, r in segments)
        times = "once" if len(segments) == 2 else f"{len(segments) - 1} times"
        report.warn(
            f"{stream}: the sample rate changes {times} ("
            + " → ".join(f"{r:.3g} Hz" for _, _, r in segments)
            + ")"
        )
    window = min(21, len(dt))
    padded = np.pad(dt, window // 2, mode="edge")
    local = np.median(np.lib.stride_tricks.sliding_window_view(padded, window), axis=1)[: len(dt)]
    rel = dt / np.where(local > 0, local, np.inf)
    steady = (rel > 0.5) & (rel < 2.0)
    if steady.any():
        jitter = float(np.sqrt(np.mean((rel[steady] - 1.0) ** 2)))
        line += f", interval jitter {100 * jitter:.1f} % rms"
        if jitter > 0.05:
            report.warn(
                f"{stream}: uneven sample times — intervals scatter {100 * jitter:.0f} % rms around the "
                f"local rate (dt {1e3 * dt.min():.1f}–{1e3 * dt.max():.1f} ms)"
            )
    gaps = rel > 3.0
    if gaps.any():
        i = int(np.argmax(np.where(gaps, dt, 0)))
        report.warn(
            f"{stream}: {int(gaps.sum())} gaps longer than 3× the local sample interval; the largest is "
            f"{dt[i]:.3f} s after t = {time_s[i]:.3f} s"
        )
    if nominal_hz is not None and abs(rate - nominal_hz) > 0.1 * nominal_hz:
        report.warn(f"{stream}: median rate {rate:.1f} Hz differs from the documented {nominal_hz:g} Hz")
    return line


def pad_and_landed_magnitude(accel: FloatArray, *, count: int = 5) -> tuple[float, float]:
    """Median |a| over the first ``count`` samples (pad) and the last ``10·count`` (landed or
    steady descent under a parachute — both read 1 g)."""
    mag = np.linalg.norm(np.atleast_2d(accel.T).T.reshape(len(accel), -1), axis=1)
    mag = mag[np.isfinite(mag)]
    if mag.size == 0:
        return math.nan, math.nan
    return float(np.median(mag[:count])), float(np.median(mag[-10 * count :]))


def infer_accel_unit(stream: str, accel: FloatArray, documented: str, report: ImportReport) -> float:
    """The factor to m/s² (1 or g₀), inferred from the pad magnitude (≈ 1 → g, ≈ 9.81 → m/s²).

    Implements: |a_pad| = g₀ in m/s², 1 in g (a still accelerometer reads gravity's reaction).
    The first samples are used, or the last ones (landed / steady descent) when the first do not
    fit either unit. The inference is reported; a disagreement with the documented unit is a warning.
    """
    pad, end = pad_and_landed_magnitude(accel)

    def classify(m: float) -> str | None:
        if 0.8 <= m <= 1.25:
            return "g"
        if 0.8 * STANDARD_GRAVITY_MPS2 <= m <= 1.25 * STANDARD_GRAVITY_MPS2:
            return "m/s²"
        return None

    unit, used, where = classify(pad), pad, "pad (first samples)"
    if unit is None:
        unit, used, where = classify(end), end, "end of the log (landed or steady descent)"
    if unit is None:
        report.warn(
            f"{stream}: |accel| is {pad:.3g} on the pad and {end:.3g} at the end — neither ≈1 (g) nor "
            f"≈9.81 (m/s²); using the documented unit {documented}"
        )
        unit = documented
    else:
        report.found.append(f"{stream}: accel unit {unit}, inferred from |a| = {used:.3f} at the {where}")
        if unit != documented:
            report.warn(
                f"{stream}: accel documented in {documented} but |a| = {used:.3f} says {unit}; using {unit}"
            )
    return STANDARD_GRAVITY_MPS2 if unit == "g" else 1.0


def check_gyro_unit(stream: str, gyro: FloatArray, documented: str, report: ImportReport) -> float:
    """The factor to rad/s for a gyro documented in °/s or rad/s, checked against its peak.

    A peak above 40 (rad/s would be 2300 °/s, beyond MEMS gyro ranges) can only be °/s.
    """
    peak = float(np.nanmax(np.abs(gyro))) if gyro.size else 0.0
    if documented == "rad/s" and peak > 40.0:
        report.warn(f"{stream}: gyro documented in rad/s but peaks at {peak:.0f}; taken as °/s")
        documented = "°/s"
    note = (
        "(consistent only with °/s)" if peak > 40.0 else "(too small to tell °/s from rad/s: documented unit)"
    )
    report.found.append(f"{stream}: gyro unit {documented}, peak |ω| = {peak:.1f} {note}")
    return math.radians(1.0) if documented == "°/s" else 1.0


def infer_pressure_scale(stream: str, pressure: FloatArray, report: ImportReport) -> float:
    """The factor to Pa, from the median pressure: ≈1013 → hPa, ≈101 → kPa, ≈101325 → Pa."""
    finite = pressure[np.isfinite(pressure)]
    if finite.size == 0:
        report.warn(f"{stream}: no valid pressure")
        return 1.0
    med = float(np.median(finite))
    for lo, hi, scale, unit in (
        (3e3, 1.2e5, 1.0, "Pa"),
        (150.0, 1200.0, 100.0, "hPa"),
        (3.0, 150.0, 1000.0, "kPa"),
    ):
        if lo <= med <= hi:
            report.found.append(f"{stream}: pressure unit {unit} (median {med:.6g})")
            return scale
    report.warn(f"{stream}: median pressure {med:.6g} fits no unit (Pa, hPa, kPa); taken as Pa")
    return 1.0


@dataclass(frozen=True, slots=True)
class ColumnHealth:
    """Verdict on one sensor column."""

    name: str
    problem: str | None
    """``None`` when usable; ``"all zero"``, ``"all NaN"``, ``"constant"``, ``"stuck"``."""
    value: float = math.nan
    """The constant / stuck value."""
    fraction: float = math.nan
    """Share of the samples at the stuck value (within about ±1.5 bands)."""


def column_health(
    name: str, values: FloatArray, *, zero_tol: float, stuck_min_abs: float, stuck_band: float
) -> ColumnHealth:
    """Is a sensor column usable?

    - all NaN;
    - all zero: every |value| ≤ ``zero_tol``;
    - constant: one value throughout;
    - stuck: at least 40 % of the samples within ±``stuck_band`` of one value whose magnitude is
      at least ``stuck_min_abs`` — a real rate gyro reads ≈ 0 on the pad and cannot sit at a
      large rate for a whole flight.
    """
    finite = values[np.isfinite(values)]
    if finite.size == 0:
        return ColumnHealth(name, "all NaN")
    if np.max(np.abs(finite)) <= zero_tol:
        return ColumnHealth(name, "all zero", 0.0)
    if np.ptp(finite) == 0:
        return ColumnHealth(name, "constant", float(finite[0]))
    bins = np.round(finite / stuck_band).astype(np.int64)
    vals, counts = np.unique(bins, return_counts=True)
    lookup = dict(zip(vals.tolist(), counts.tolist(), strict=True))
    # samples within ±1 bin (about ±band) of each candidate value
    windowed = [lookup.get(v - 1, 0) + c + lookup.get(v + 1, 0) for v, c in lookup.items()]
    k = int(np.argmax(windowed))
    best_count = windowed[k]
    centre = float(vals[k]) * stuck_band
    mode = float(np.median(finite[np.abs(finite - centre) <= 1.5 * stuck_band]))
    if best_count >= 0.4 * finite.size and abs(mode) >= stuck_min_abs:
        near = float(np.mean(np.abs(finite - mode) <= 1.5 * stuck_band))
        return ColumnHealth(name, "stuck", mode, near)
    return ColumnHealth(name, None)


def gps_fixes_from_repeated_rows(keys: FloatArray) -> NDArray[np.bool_]:
    """Rows where a new GPS fix starts, when a per-sample table repeats the last fix on every row.

    ``keys`` (N, K): the columns that identify a fix (time of day, lat, lon, alt); a row starts a
    fix when any key differs from the previous row's.
    """
    if len(keys) == 0:
        return np.zeros(0, dtype=bool)
    change = np.any(np.diff(keys, axis=0) != 0, axis=1)
    return np.concatenate([[True], change])


def vehicle_time_offset(*first_times: float) -> float:
    """The whole number of seconds added to source times so the earliest sample is in [0, 1) s.

    MAVLink ``time_usec`` is unsigned, so a log that starts at t = −0.756 s (CATS, AltOS count
    from liftoff) is shifted by +1 s; a board clock that starts at 1948 s is shifted by −1948 s.
    """
    finite = [t for t in first_times if math.isfinite(t)]
    if not finite:
        return 0.0
    return -math.floor(min(finite))


def phase_array(states: Sequence[Phase | str]) -> NDArray[np.str_]:
    """Phase values as a fixed-width string array (``""`` = unknown)."""
    return np.asarray([str(s) for s in states], dtype="<U8")


def reference_events(ref: OnboardReference) -> dict[str, float | list[float] | None]:
    """The onboard computer's events, in the keys of est.events.json, from its state column.

    ``liftoff_s``: first boost; ``burnout_s``: each boost → coast; ``apogee_s``: the first
    apogee/drogue state (else the time of the maximum height); ``apogee_m``: the maximum height;
    ``drogue_s``, ``main_s``, ``landing_s``: the first sample in that state. Absent → None.
    """
    events: dict[str, float | list[float] | None] = {
        "liftoff_s": None,
        "burnout_s": [],
        "apogee_s": None,
        "apogee_m": None,
        "drogue_s": None,
        "main_s": None,
        "landing_s": None,
    }
    t = ref.time_s
    state = ref.state
    if len(t) == 0:
        return events

    def first(*phases: Phase) -> float | None:
        idx = np.nonzero(np.isin(state, [str(p) for p in phases]))[0]
        return float(t[idx[0]]) if idx.size else None

    events["liftoff_s"] = first(Phase.BOOST)
    burnouts = [
        float(t[i + 1])
        for i in range(len(state) - 1)
        if state[i] == Phase.BOOST and state[i + 1] == Phase.COAST
    ]
    events["burnout_s"] = burnouts
    events["drogue_s"] = first(Phase.DROGUE)
    events["main_s"] = first(Phase.MAIN)
    events["landing_s"] = first(Phase.LANDED)
    h = ref.height_m
    if np.isfinite(h).any():
        i = int(np.nanargmax(h))
        events["apogee_m"] = float(h[i])
        events["apogee_s"] = first(Phase.APOGEE, Phase.DROGUE) or float(t[i])
    else:
        events["apogee_s"] = first(Phase.APOGEE, Phase.DROGUE)
    return events


def pad_up_axis(accel_mps2: FloatArray, *, count: int = 5) -> tuple[str, float]:
    """The body axis (±x/±y/±z) nearest to "up" on the pad, and its angle from up (°).

    On a still pad the accelerometer reads the reaction to gravity, pointing up; the median of
    the first ``count`` samples gives the direction.
    """
    a = np.median(accel_mps2[:count], axis=0)
    norm = float(np.linalg.norm(a))
    if not math.isfinite(norm) or norm == 0:
        return "?", math.nan
    k = int(np.argmax(np.abs(a)))
    axis = ("+" if a[k] > 0 else "-") + "xyz"[k]
    return axis, math.degrees(math.acos(min(1.0, abs(float(a[k])) / norm)))


def report_pad_time(stream: str, time_s: FloatArray, accel_mps2: FloatArray, report: ImportReport) -> float:
    """How long the log runs before liftoff (|a| first exceeds 2 g); short pad data is a warning.

    Returns the liftoff time seen in the accelerometer (s, vehicle clock), NaN if none.
    """
    mag = np.linalg.norm(accel_mps2, axis=1)
    above = np.nonzero(mag > 2.0 * STANDARD_GRAVITY_MPS2)[0]
    if above.size == 0:
        report.warn(f"{stream}: |accel| never exceeds 2 g — no liftoff in this log")
        return math.nan
    t_liftoff = float(time_s[above[0]])
    pad_s = t_liftoff - float(time_s[0])
    report.found.append(
        f"{stream}: {pad_s:.2f} s of data before the first |a| > 2 g at t = {t_liftoff:.3f} s"
    )
    if pad_s < 2.0:
        report.warn(
            f"{stream}: only {pad_s:.2f} s ({int(above[0])} samples) of pad data before liftoff — the "
            "estimator's static alignment (gravity, gyro bias) has little to work with"
        )
    return t_liftoff


def check_reference(ref: OnboardReference, report: ImportReport) -> None:
    """Onboard states that contradict the onboard height: landed while still high in the air,
    main/drogue before the maximum height. Found problems become warnings (nothing is changed)."""
    if len(ref) == 0 or not np.isfinite(ref.height_m).any():
        return
    h = ref.height_m
    i_top = int(np.nanargmax(h))
    landed = np.nonzero(ref.state == Phase.LANDED)[0]
    if landed.size:
        i = int(landed[0])
        if np.isfinite(h[i]) and h[i] > max(30.0, 0.02 * h[i_top]):
            report.warn(
                f"reference: the flight computer says landed at t = {ref.time_s[i]:.2f} s while its own "
                f"height reads {h[i]:.0f} m above the pad (it comes down to {np.nanmin(h[i:]):.0f} m by "
                f"t = {ref.time_s[-1]:.1f} s): its landing time is not a landing"
            )
    for phase in (Phase.DROGUE, Phase.MAIN):
        idx = np.nonzero(ref.state == phase)[0]
        if idx.size and idx[0] < i_top and h[i_top] - h[idx[0]] > 0.05 * h[i_top]:
            report.warn(
                f"reference: {phase} state at t = {ref.time_s[idx[0]]:.2f} s, {h[i_top] - h[idx[0]]:.0f} m "
                f"below the maximum height reached later at t = {ref.time_s[i_top]:.2f} s"
            )
