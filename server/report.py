"""The one-page flight report: the summary's table and the whole flight's plots, as HTML that prints.

Built from a flight summary (:func:`replay.flight_summary.flight_summary`) and the estimate's plot
columns (:func:`server.flight_history.plot_columns_of_estimate`); no script, no outside asset —
the plots are inline SVG, so the file opens (and prints on one A4 page) anywhere, offline.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from html import escape
from typing import Any

PLOTS = (
    ("altitude_m", "altitude above pad", "m", "#eb5014"),
    ("vertical_speed_mps", "vertical speed", "m/s", "#3c6eff"),
    ("accel_mps2", "axial acceleration", "m/s²", "#1c1f24"),
    ("tilt_deg", "tilt", "°", "#1f9d55"),
)
"""The report's plots: plot column, title, unit, colour (the page's)."""

_CSS = """
body { font: 12px/1.35 system-ui, sans-serif; color: #1c1f24; margin: 1.2em; }
h1 { font-size: 18px; margin: 0 0 .2em; } h2 { font-size: 13px; margin: 1em 0 .3em; }
table { border-collapse: collapse; } td, th { padding: .15em .8em .15em 0; text-align: left;
  border-bottom: 1px solid #e2e5ea; font-variant-numeric: tabular-nums; }
.cols { display: flex; gap: 2em; flex-wrap: wrap; } .plots { display: grid;
  grid-template-columns: 1fr 1fr; gap: .6em; } svg { width: 100%; height: auto; }
.muted { color: #6b7280; }
@page { size: A4; margin: 12mm; } @media print { body { margin: 0; } }
"""


def _f(value: Any, digits: int = 1, unit: str = "") -> str:
    if value is None or not isinstance(value, int | float) or not math.isfinite(value):
        return "–"
    return f"{value:.{digits}f}{unit}"


def summary_rows(summary: Mapping[str, Any]) -> list[tuple[str, str]]:
    """(label, value) rows of the summary's table, SI units (the page converts its own copy)."""
    mx = summary.get("max") or {}
    ev = summary.get("events") or {}
    descent = summary.get("descent_mps") or {}
    at = lambda key: f" at T+{_f(mx.get(key), 1)} s" if mx.get(key) is not None else ""  # noqa: E731
    rows = [
        ("max altitude", _f(mx.get("altitude_m"), 1, " m") + at("altitude_t")),
        ("max speed", _f(mx.get("speed_mps"), 1, " m/s") + at("speed_t")),
        ("max Mach", _f(mx.get("mach"), 2) + at("mach_t")),
        ("max acceleration", _f(mx.get("accel_mps2"), 1, " m/s²") + at("accel_t")),
    ]
    burnouts = ev.get("burnout") or []
    rows.append(("burnout", ", ".join(f"T+{_f(b, 2)} s" for b in burnouts) or "–"))
    for name in ("apogee", "drogue", "main", "landing"):
        rows.append((name, "–" if ev.get(name) is None else f"T+{_f(ev[name], 2)} s"))
    rows.append(("descent under drogue", _f(descent.get("drogue"), 1, " m/s")))
    rows.append(("descent under main", _f(descent.get("main"), 1, " m/s")))
    land = summary.get("landing")
    if land:
        where = f"{_f(land.get('distance_m'), 0, ' m')} at {_f(land.get('bearing_deg'), 0, '°')} from the pad"
        if land.get("lat_deg") is not None:
            where = f"{land['lat_deg']:.6f}, {land['lon_deg']:.6f} ({where})"
        rows.append(("landing", where))
    return rows


def svg_plot(
    t: Sequence[float], y: Sequence[float | None], *, title: str, unit: str, color: str, width=360, height=170
) -> str:
    """One line plot as inline SVG: axes with min/max labels, x in seconds since liftoff."""
    pts = [(a, b) for a, b in zip(t, y, strict=False) if b is not None and math.isfinite(b)]
    left, right, top, bottom = 42, 8, 18, 22
    w, h = width - left - right, height - top - bottom
    head = f'<svg viewBox="0 0 {width} {height}" xmlns="http://www.w3.org/2000/svg" role="img">'
    head += (
        f'<text x="{left}" y="12" font-size="11" font-weight="600">{escape(title)} ({escape(unit)})</text>'
    )
    if len(pts) < 2:
        return head + f'<text x="{left}" y="{top + h / 2}" font-size="11" fill="#6b7280">no data</text></svg>'
    x0, x1 = pts[0][0], pts[-1][0]
    y0, y1 = min(p[1] for p in pts), max(p[1] for p in pts)
    if y1 - y0 < 1e-9:
        y0, y1 = y0 - 1, y1 + 1
    sx = lambda v: left + (v - x0) / (x1 - x0 or 1) * w  # noqa: E731
    sy = lambda v: top + (y1 - v) / (y1 - y0) * h  # noqa: E731
    path = " ".join(f"{sx(a):.1f},{sy(b):.1f}" for a, b in pts)
    axes = (
        f'<rect x="{left}" y="{top}" width="{w}" height="{h}" fill="none" stroke="#e2e5ea"/>'
        f'<text x="{left - 4}" y="{top + 8}" font-size="9" text-anchor="end">{y1:.0f}</text>'
        f'<text x="{left - 4}" y="{top + h}" font-size="9" text-anchor="end">{y0:.0f}</text>'
        f'<text x="{left}" y="{height - 6}" font-size="9">T{x0:+.0f} s</text>'
        f'<text x="{left + w}" y="{height - 6}" font-size="9" text-anchor="end">T{x1:+.0f} s</text>'
    )
    line = f'<polyline fill="none" stroke="{color}" stroke-width="1.4" points="{path}"/>'
    return head + axes + line + "</svg>"


def report_html(summary: Mapping[str, Any], plot: Mapping[str, Any], *, title: str) -> str:
    """The report page: title, the summary table, the plots (x on the flight's clock)."""
    t0 = summary.get("liftoff_s") or 0.0
    t = [v - t0 for v in plot.get("time_s", [])]
    rows = "".join(f"<tr><th>{escape(k)}</th><td>{escape(v)}</td></tr>" for k, v in summary_rows(summary))
    pad = summary.get("pad")
    pad_line = (
        f"pad {pad['lat_deg']:.6f}, {pad['lon_deg']:.6f}, {_f(pad.get('alt_m'), 0, ' m')} above sea level"
        if pad
        else "pad position unknown (no GPS fix)"
    )
    plots = "".join(
        svg_plot(t, plot.get(col, []), title=name, unit=unit, color=color) for col, name, unit, color in PLOTS
    )
    return (
        '<!doctype html><html lang="en"><head><meta charset="utf-8">'
        f"<title>{escape(title)} — flight report</title><style>{_CSS}</style></head><body>"
        f"<h1>{escape(title)}</h1><p class=muted>{escape(pad_line)} · times in seconds since liftoff"
        " · from Apogee's headless estimate of the recording</p>"
        f'<h2>summary</h2><table id="summary">{rows}</table>'
        f'<h2>the flight</h2><div class="plots">{plots}</div></body></html>'
    )
