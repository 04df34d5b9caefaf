"""The onboard reference stream: the flight computer's own estimate, carried in the tlog.

See the package docstring (:mod:`replay.importers`) for the wire format. Here:
:func:`reference_packets` builds the packets, :func:`write_imported_tlog` writes an imported
flight (sensors + reference + report) as one tlog, :func:`read_onboard_reference` and
:func:`read_import_notes` read them back.
"""

from __future__ import annotations

import math
import os
from collections.abc import Iterator

import numpy as np
from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from estimator.samples import SensorLog
from replay.importers.common import PHASE_CODES, ImportedFlight, ImportReport, OnboardReference, phase_array
from replay.mavio.encode import MavlinkEncoder, write_sensor_log
from replay.mavio.tlog import read_tlog

REFERENCE_COMPONENT_ID = mavlink2.MAV_COMP_ID_ONBOARD_COMPUTER
"""Component id (191) of the reference stream's sender; the system id is the vehicle's."""

NAME_HEIGHT = "ob_alt"
NAME_VERTICAL_SPEED = "ob_vz"
NAME_TILT = "ob_tilt"
NAME_ACCEL = "ob_accel"
NAME_STATE = "ob_state"
REFERENCE_NAMES = (NAME_HEIGHT, NAME_VERTICAL_SPEED, NAME_TILT, NAME_ACCEL, NAME_STATE)
_COLUMN_OF = {
    NAME_HEIGHT: "height_m",
    NAME_VERTICAL_SPEED: "vertical_speed_mps",
    NAME_TILT: "tilt_deg",
    NAME_ACCEL: "accel_mps2",
}
STATUSTEXT_PREFIX = "import: "
_STATUSTEXT_LEN = 50


def _decimate(ref: OnboardReference, rate_hz: float) -> np.ndarray:
    """Indices of the reference rows to send: at most ``rate_hz`` per second, plus every row
    where the onboard state changes (so event times keep the reference's own resolution) and
    the row of the maximum height (the onboard apogee)."""
    n = len(ref)
    if n == 0:
        return np.zeros(0, dtype=np.int64)
    keep = np.zeros(n, dtype=bool)
    keep[0] = True
    if rate_hz > 0:
        slot = np.floor(ref.time_s * rate_hz)
        keep[1:] |= slot[1:] != slot[:-1]
    keep[1:] |= ref.state[1:] != ref.state[:-1]
    if np.isfinite(ref.height_m).any():
        keep[int(np.nanargmax(ref.height_m))] = True  # the onboard apogee, exactly
    return np.nonzero(keep)[0]


def reference_packets(
    ref: OnboardReference, *, system_id: int = 1, rate_hz: float = 20.0, encoder: MavlinkEncoder | None = None
) -> list[tuple[float, bytes]]:
    """NAMED_VALUE_FLOAT packets of the reference, as ``(vehicle time s, packet)`` in time order.

    Each kept row sends ``ob_alt``, ``ob_vz``, ``ob_tilt``, ``ob_accel`` (those that are finite)
    and ``ob_state`` (when known), all with the row's ``time_boot_ms``. Pass the ``encoder`` of the
    reference component when other packets of it come first, so its sequence numbers run on.
    """
    enc = encoder or MavlinkEncoder(system_id=system_id, component_id=REFERENCE_COMPONENT_ID)
    code_of = {str(p): float(i) for i, p in enumerate(PHASE_CODES)}
    out: list[tuple[float, bytes]] = []
    for i in _decimate(ref, rate_hz).tolist():
        t = float(ref.time_s[i])
        if not (math.isfinite(t) and t >= 0):
            raise ValueError(f"reference_packets: reference time {t!r} at row {i}; times must be >= 0 s")
        ms = round(t * 1e3)
        for name, column in _COLUMN_OF.items():
            value = float(getattr(ref, column)[i])
            if math.isfinite(value):
                out.append(
                    (t, enc.encode(mavlink2.MAVLink_named_value_float_message(ms, name.encode(), value)))
                )
        state = str(ref.state[i])
        if state in code_of:
            out.append(
                (
                    t,
                    enc.encode(
                        mavlink2.MAVLink_named_value_float_message(ms, NAME_STATE.encode(), code_of[state])
                    ),
                )
            )
    return out


_ASCII = {
    "≤": "<=",
    "≥": ">=",
    "—": "-",
    "–": "-",
    "−": "-",
    "°": " deg",
    "²": "2",
    "…": "...",
    "×": "x",
    "±": "+/-",
    "≈": "~",
    "→": "->",
    "←": "<-",
    "µ": "u",
    "ω": "w",
    "√": "sqrt",
    "₀": "0",
    "ε": "eps",
}


def to_ascii(text: str) -> str:
    """The report's text for STATUSTEXT (ASCII, so 50-byte chunks never split a character)."""
    out = "".join(_ASCII.get(ch, ch) for ch in text)
    return out.encode("ascii", "replace").decode("ascii")


def report_packets(
    report: ImportReport, time_s: float, *, system_id: int = 1, encoder: MavlinkEncoder | None = None
) -> list[tuple[float, bytes]]:
    """STATUSTEXT packets carrying the report's warnings (severity WARNING) and, when attitude is
    unavailable, a notice saying so; long lines are split into 50-character chunks sharing an id."""
    enc = encoder or MavlinkEncoder(system_id=system_id, component_id=REFERENCE_COMPONENT_ID)
    lines = [
        (
            "format " + report.format + (f" ({report.device})" if report.device else ""),
            mavlink2.MAV_SEVERITY_INFO,
        )
    ]
    if not report.attitude_available:
        lines.append(("attitude unavailable (no usable gyro)", mavlink2.MAV_SEVERITY_WARNING))
    lines += [(w, mavlink2.MAV_SEVERITY_WARNING) for w in report.warnings]
    out: list[tuple[float, bytes]] = []
    for text_id, (line, severity) in enumerate(lines, start=1):
        data = to_ascii(STATUSTEXT_PREFIX + line).encode("ascii")
        chunks = [data[k : k + _STATUSTEXT_LEN] for k in range(0, len(data), _STATUSTEXT_LEN)]
        for seq, chunk in enumerate(chunks):
            single = len(chunks) == 1
            msg = mavlink2.MAVLink_statustext_message(severity, chunk, 0 if single else text_id, seq)
            out.append((time_s, enc.encode(msg)))
        if len(chunks) > 1 and len(chunks[-1]) == _STATUSTEXT_LEN:
            # a multi-chunk text ends with a chunk shorter than 50 (here: empty)
            out.append(
                (time_s, enc.encode(mavlink2.MAVLink_statustext_message(severity, b"", text_id, len(chunks))))
            )
    return out


def _log_for_wire(log: SensorLog) -> SensorLog:
    """The log as MAVLink can carry it: a 2-D GPS fix (fix_type ≤ 2) has no altitude, which
    GPS_RAW_INT cannot say — it is written as 0 m, and readers must ignore alt of such a fix."""
    alt = np.asarray(log.gps_alt_m, dtype=float)
    bad = ~np.isfinite(alt)
    if not bad.any():
        return log
    if np.any(bad & (log.gps_fix_type >= 3)):
        raise ValueError("write_imported_tlog: a 3-D GPS fix without altitude; mark it fix_type 2")
    fields = {name: getattr(log, name) for name in log.__dataclass_fields__}
    fields["gps_alt_m"] = np.where(bad, 0.0, alt)
    return SensorLog(**fields)


def write_imported_tlog(
    flight: ImportedFlight,
    path: str | os.PathLike[str],
    *,
    system_id: int = 1,
    reference_hz: float = 20.0,
) -> int:
    """Write an imported flight as a tlog: HEARTBEAT, HIGHRES_IMU, GPS_RAW_INT, SCALED_PRESSURE
    from (``system_id``, 1), and the reference stream and report from (``system_id``, 191).

    Returns:
        The number of packets written.
    """
    log = flight.log
    start = min(
        float(a[0])
        for a in (log.imu_time_s, log.gps_time_s, log.baro_time_s, flight.reference.time_s)
        if len(a)
    )
    enc = MavlinkEncoder(system_id=system_id, component_id=REFERENCE_COMPONENT_ID)
    extra = report_packets(flight.report, start, encoder=enc)
    extra += reference_packets(flight.reference, rate_hz=reference_hz, encoder=enc)
    return write_sensor_log(_log_for_wire(log), path, system_id=system_id, component_id=1, extra=extra)


def _reference_messages(path: str | os.PathLike[str]) -> Iterator[mavlink2.MAVLink_message]:
    for record in read_tlog(path, types={"NAMED_VALUE_FLOAT"}):
        msg = record.msg
        if msg.get_srcComponent() == REFERENCE_COMPONENT_ID:
            yield msg


def decode_reference_message(msg: mavlink2.MAVLink_message) -> tuple[str, float, float | str] | None:
    """One live message of the reference stream → ``(column, vehicle time s, value)``, else None.

    For the ground station's ingest: ``column`` is an :class:`OnboardReference` field name
    (``height_m``, ``vertical_speed_mps``, ``tilt_deg``, ``accel_mps2``, or ``state`` with a Phase
    value as the value); messages that are not the reference stream give None.
    """
    if msg.get_type() != "NAMED_VALUE_FLOAT" or msg.get_srcComponent() != REFERENCE_COMPONENT_ID:
        return None
    name = msg.name.decode("utf-8", "replace") if isinstance(msg.name, bytes) else str(msg.name)
    name = name.rstrip("\x00")
    t = int(msg.time_boot_ms) / 1e3
    if name == NAME_STATE:
        code = int(msg.value)
        return ("state", t, str(PHASE_CODES[code])) if 0 <= code < len(PHASE_CODES) else None
    column = _COLUMN_OF.get(name)
    return (column, t, float(msg.value)) if column is not None else None


def read_onboard_reference(path: str | os.PathLike[str]) -> OnboardReference:
    """The onboard reference of a tlog written by :func:`write_imported_tlog`, as columns.

    Rows are the distinct ``time_boot_ms`` values in time order; a quantity not sent at a time
    is NaN there; the state is carried forward from its last report. A tlog without a
    reference stream gives an empty :class:`OnboardReference`.
    """
    values: dict[int, dict[str, float]] = {}
    for msg in _reference_messages(path):
        name = msg.name.decode("utf-8", "replace") if isinstance(msg.name, bytes) else str(msg.name)
        name = name.rstrip("\x00")
        if name in REFERENCE_NAMES:
            values.setdefault(int(msg.time_boot_ms), {})[name] = float(msg.value)
    if not values:
        return OnboardReference.empty()
    times = sorted(values)
    t = np.asarray(times, dtype=float) / 1e3
    cols = {
        column: np.asarray([values[ms].get(name, math.nan) for ms in times])
        for name, column in _COLUMN_OF.items()
    }
    states: list[str] = []
    current = ""
    for ms in times:
        code = values[ms].get(NAME_STATE)
        if code is not None and 0 <= int(code) < len(PHASE_CODES):
            current = str(PHASE_CODES[int(code)])
        states.append(current)
    return OnboardReference(time_s=t, state=phase_array(states), **cols)


def read_import_notes(path: str | os.PathLike[str]) -> list[str]:
    """The importer's report lines carried as STATUSTEXT (chunks joined, prefix removed)."""
    notes: list[str] = []
    pending: dict[int, list[bytes]] = {}
    for record in read_tlog(path, types={"STATUSTEXT"}):
        msg = record.msg
        if msg.get_srcComponent() != REFERENCE_COMPONENT_ID:
            continue
        text = msg.text if isinstance(msg.text, bytes) else str(msg.text).encode("utf-8")
        text = text.rstrip(b"\x00")
        text_id = int(getattr(msg, "id", 0))
        if text_id == 0:
            notes.append(text.decode("utf-8", "replace"))
            continue
        pending.setdefault(text_id, []).append(text)
        if len(text) < _STATUSTEXT_LEN:
            notes.append(b"".join(pending.pop(text_id)).decode("utf-8", "replace"))
    notes += [b"".join(parts).decode("utf-8", "replace") for parts in pending.values()]
    return [n.removeprefix(STATUSTEXT_PREFIX) for n in notes]
