"""Downloads made from a recording: the KML track for Google Earth and the estimates CSV."""

from __future__ import annotations

import math
from pathlib import Path
from xml.sax.saxutils import escape

import numpy as np

from replay.mavio.columns import read_message_columns

_GPS_TYPES = {"GPS_RAW_INT", "GLOBAL_POSITION_INT"}


def gps_track(path: Path) -> list[tuple[float, float, float]]:
    """(lon °, lat °, alt m MSL) of the GPS fixes in a tlog, in file order.

    GPS_RAW_INT fixes with fix_type ≥ 2 are used; when a log has none, GLOBAL_POSITION_INT
    (the autopilot's fused position) is used instead. Zero lat/lon (no fix) is skipped.
    Read as columns (:func:`replay.mavio.columns.read_message_columns`), no message object per fix.
    """
    columns = read_message_columns(path, _GPS_TYPES)
    raw = columns["GPS_RAW_INT"]
    raw = _points(raw[raw["fix_type"] >= 2])
    return raw or _points(columns["GLOBAL_POSITION_INT"])


def _points(fixes: np.ndarray) -> list[tuple[float, float, float]]:
    fixes = fixes[(fixes["lat"] != 0) | (fixes["lon"] != 0)]
    lon = fixes["lon"].astype(np.float64) / 1e7
    lat = fixes["lat"].astype(np.float64) / 1e7
    alt = fixes["alt"].astype(np.float64) / 1e3
    return list(zip(lon.tolist(), lat.tolist(), alt.tolist(), strict=True))


def kml_document(name: str, track: list[tuple[float, float, float]]) -> str:
    """A KML 2.2 document with the track as an absolute-altitude LineString and launch/landing pins."""
    coords = "\n".join(f"{lon:.7f},{lat:.7f},{alt:.1f}" for lon, lat, alt in track if math.isfinite(lat))
    title = escape(name)
    pins = ""
    if track:
        (lon0, lat0, alt0), (lon1, lat1, alt1) = track[0], track[-1]
        top = max(track, key=lambda p: p[2])
        pins = "".join(
            f"<Placemark><name>{label}</name><Point><altitudeMode>absolute</altitudeMode>"
            f"<coordinates>{lon:.7f},{lat:.7f},{alt:.1f}</coordinates></Point></Placemark>\n"
            for label, (lon, lat, alt) in (
                ("pad", (lon0, lat0, alt0)),
                ("apogee", top),
                ("landing", (lon1, lat1, alt1)),
            )
        )
    return (
        '<?xml version="1.0" encoding="UTF-8"?>\n'
        '<kml xmlns="http://www.opengis.net/kml/2.2"><Document>\n'
        f"<name>{title}</name>\n"
        '<Style id="track"><LineStyle><color>ff0080ff</color><width>3</width></LineStyle></Style>\n'
        f"<Placemark><name>{title} GPS track</name><styleUrl>#track</styleUrl><LineString>"
        "<altitudeMode>absolute</altitudeMode><extrude>0</extrude>\n"
        f"<coordinates>\n{coords}\n</coordinates></LineString></Placemark>\n"
        f"{pins}</Document></kml>\n"
    )


def write_kml(tlog: Path, out: Path, *, name: str) -> int:
    """Write the KML track of ``tlog`` to ``out``; returns the number of track points."""
    track = gps_track(tlog)
    out.write_text(kml_document(name, track), encoding="utf-8")
    return len(track)


def write_estimates_csv(tlog: Path, out: Path) -> Path:
    """Run the headless estimator over ``tlog`` and write est.csv, with est.events.json and the
    flight summary (:func:`summary_path`) beside it: one estimate for the three."""
    import json

    from replay.estimate import estimate_file, write_estimate_csv
    from replay.flight_summary import flight_summary
    from server.flight_history import plot_columns_of_estimate
    from server.frames import json_safe

    estimate = estimate_file(tlog)
    write_estimate_csv(estimate, out)
    doc = {
        "summary": flight_summary(estimate),
        "plot": plot_columns_of_estimate(estimate, max_points=REPORT_POINTS),
    }
    summary_path(out).write_text(json.dumps(json_safe(doc)), encoding="utf-8")
    return out


REPORT_POINTS = 800
"""Plot points of the whole flight kept for the report's inline plots."""


def summary_path(csv_path: Path) -> Path:
    """The summary written beside an estimates CSV: ``<stem>.summary.json`` (``{"summary", "plot"}``)."""
    return csv_path.with_name(csv_path.stem + ".summary.json")
