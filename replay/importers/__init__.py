"""Importers of other flight computers' logs, and the onboard reference stream they write.

``apogee import FORMAT INPUT... --out flight.tlog`` turns a flight computer's own files into a
MAVLink tlog, so the estimator, the ground station and the browser replay a real flight
unchanged. Formats (:data:`FORMATS`): ``altos`` (AltosUI CSV export: TeleMega, EasyMega,
TeleMetrum), ``cats`` (the CATS CSV file set), ``tars`` (TARS per-sensor CSVs). Each importer
returns an :class:`ImportedFlight`: a :class:`~estimator.samples.SensorLog` (SI, body = the IMU's
frame), the flight computer's own estimate as an :class:`OnboardReference`, and an
:class:`ImportReport` of what was found and what was wrong (units inferred and checked, uneven
sample times, gaps, missing GPS, clock offsets, all-zero or stuck columns).

The tlog (:func:`write_imported_tlog`)
---------------------------------------
From system 1, component 1 (the "vehicle"): HEARTBEAT (1 Hz, MAV_TYPE_ROCKET), HIGHRES_IMU
(``time_usec`` = vehicle µs; accel m/s², gyro rad/s in the IMU frame), GPS_RAW_INT,
SCALED_PRESSURE — written by :func:`replay.mavio.encode.write_sensor_log`. Vehicle time is the source
time plus a whole number of seconds so that it starts in [0, 1) s (``time_usec`` is unsigned);
the report gives the offset. A GPS without altitude (CATS) is sent as a 2-D fix
(``fix_type = 2``) with ``alt = 0``: MAVLink has no "unknown altitude", so readers must not use
the altitude of a fix below 3-D. An axial-only accelerometer (TeleMetrum, or a TeleMega whose
IMU columns are dead) is sent as HIGHRES_IMU with x = the axial specific force, y = z = 0 and
gyro = 0; the report (below) says that attitude is unavailable.

The onboard reference stream — system 1, component 191 (MAV_COMP_ID_ONBOARD_COMPUTER)
-------------------------------------------------------------------------------------
NAMED_VALUE_FLOAT messages, ``time_boot_ms`` = vehicle ms on the same clock as HIGHRES_IMU,
at most 20 rows per second plus every row where the onboard state changes and the row of the
maximum height; all names of a row
share its ``time_boot_ms``; a quantity the flight computer did not report is simply not sent:

========== ================================================================ =========
name       value                                                            unit
========== ================================================================ =========
ob_alt     onboard height above the pad                                     m
ob_vz      onboard vertical speed, up positive                              m/s
ob_tilt    onboard tilt: angle of the rocket axis from vertical             °
ob_accel   onboard acceleration (axial or vertical, as the computer gives)  m/s²
ob_state   onboard flight state as a Phase code: 0 pad, 1 boost, 2 coast,   —
           3 apogee, 4 drogue, 5 main, 6 landed (:data:`PHASE_CODES`)
========== ================================================================ =========

The import report travels as STATUSTEXT from the same component, text prefixed ``import: ``
(severity INFO for the format line, WARNING for each problem and for "attitude unavailable";
lines longer than 50 characters are split in chunks with MAVLink 2's ``id``/``chunk_seq``), at
the first vehicle time. Readers: :func:`read_onboard_reference` (a tlog → columns),
:func:`decode_reference_message` (one live message → column, time, value) and
:func:`read_import_notes` (→ lines).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from pathlib import Path

from replay.importers.altos import import_altos
from replay.importers.cats import import_cats
from replay.importers.common import (
    PHASE_CODES,
    ImportedFlight,
    ImportReport,
    OnboardReference,
    reference_events,
)
from replay.importers.reference import (
    REFERENCE_COMPONENT_ID,
    decode_reference_message,
    read_import_notes,
    read_onboard_reference,
    write_imported_tlog,
)
from replay.importers.tars import import_tars

FORMATS: dict[str, Callable[[Sequence[str | Path]], ImportedFlight]] = {
    "altos": import_altos,
    "cats": import_cats,
    "tars": import_tars,
}
"""Importer of each format name, as ``apogee import FORMAT`` takes it."""


def import_flight(format_name: str, inputs: Sequence[str | Path]) -> ImportedFlight:
    """Import a flight in the named format.

    Raises:
        ValueError: an unknown format (the message lists the valid ones), or bad input files.
    """
    importer = FORMATS.get(format_name.lower())
    if importer is None:
        raise ValueError(f"unknown format {format_name!r}; valid formats: {', '.join(FORMATS)}")
    if not inputs:
        raise ValueError(f"{format_name}: no input files given")
    return importer(list(inputs))


__all__ = [
    "FORMATS",
    "PHASE_CODES",
    "REFERENCE_COMPONENT_ID",
    "ImportReport",
    "ImportedFlight",
    "decode_reference_message",
    "OnboardReference",
    "import_altos",
    "import_cats",
    "import_flight",
    "import_tars",
    "read_import_notes",
    "read_onboard_reference",
    "reference_events",
    "write_imported_tlog",
]
