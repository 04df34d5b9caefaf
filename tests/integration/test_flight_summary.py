"""The flight summary and report of a simulated flight with drogue and main, against its truth.

A real station (``apogee replay`` of the file, the library on disk): the library's summary comes
from the export cache's headless estimate, the replay's from its hindsight process — the same
numbers — and both are checked against what the simulator says happened.
"""

from __future__ import annotations

import math

import httpx
import numpy as np
import pytest
from stationkit import running_station, wait_until

from replay.sim.atmosphere import speed_of_sound_mps
from replay.sim.simulate import ned_to_geodetic
from server.station import StationConfig


@pytest.fixture(scope="module")
def gentle(tmp_path_factory):
    from replay.mavio.encode import write_sensor_log
    from replay.sim.simulate import simulate

    flight = simulate("gentle", seed=5, pad_time_s=3.0, imu_rate_hz=100.0)
    assert flight.truth.events["main_s"] is not None, "the test needs a flight with drogue and main"
    path = tmp_path_factory.mktemp("gentle") / "gentle.tlog"
    write_sensor_log(flight.log, path)
    return flight, path


def truth_summary(truth) -> dict:
    """The same figures from the simulator's truth (its own states, sampled at the IMU's times)."""
    ev = truth.events
    t, pos, vel = truth.time_s, truth.pos_ned_m, truth.vel_ned_mps
    altitude = -pos[:, 2]
    speed = np.linalg.norm(vel, axis=1)
    mach = speed / speed_of_sound_mps(truth.pad_alt_m + altitude)

    def descent(t0, t1):
        h0, h1 = np.interp([t0, t1], t, altitude)
        return (h0 - h1) / (t1 - t0)

    lat, lon, _ = ned_to_geodetic(
        np.array([ev["landing_north_m"], ev["landing_east_m"], 0.0]),
        truth.pad_lat_deg,
        truth.pad_lon_deg,
        truth.pad_alt_m,
    )
    return {
        "altitude_m": float(altitude.max()),
        "speed_mps": float(speed.max()),
        "mach": float(mach.max()),
        "drogue_mps": descent(ev["drogue_s"], ev["main_s"]),
        "main_mps": descent(ev["main_s"], ev["landing_s"]),
        "landing_deg": (float(lat), float(lon)),
    }


@pytest.mark.slow
def test_summary_and_report_of_a_flight_match_its_truth(tmp_path, gentle) -> None:
    flight, tlog = gentle
    truth = flight.truth
    ev = truth.events
    want = truth_summary(truth)
    config = StationConfig(replay_file=tlog, flights_dir=tmp_path / "flights", start_paused=True)
    with running_station(config) as gs:
        c = httpx.Client(base_url=gs.url, timeout=180)
        row = c.post("/api/flights?name=gentle.tlog", content=tlog.read_bytes()).json()
        assert row["urls"]["summary"] == f"/api/flights/{row['id']}/summary"
        # WHEN the library's summary is asked for (the export process estimates the file)
        s = c.get(row["urls"]["summary"]).json()
        mx = s["max"]
        # THEN the maxima are the truth's
        assert mx["altitude_m"] == pytest.approx(want["altitude_m"], rel=0.03), (mx, want)
        assert mx["speed_mps"] == pytest.approx(want["speed_mps"], rel=0.05), (mx, want)
        assert mx["mach"] == pytest.approx(want["mach"], rel=0.05), (mx, want)
        assert 0.05 < want["mach"] < 2.0
        peak_accel = float(np.max(truth.specific_force_b_mps2 @ truth.rocket_axis_b))
        assert mx["accel_mps2"] == pytest.approx(peak_accel, rel=0.1), (mx["accel_mps2"], peak_accel)
        # AND the event times, since liftoff, are the truth's
        lift = ev["liftoff_s"]
        assert s["liftoff_s"] == pytest.approx(lift, abs=0.1)
        for name, tol in (("apogee", 1.0), ("drogue", 1.0), ("main", 1.0), ("landing", 3.0)):
            assert s["events"][name] == pytest.approx(ev[f"{name}_s"] - lift, abs=tol), (name, s["events"])
        assert s["events"]["burnout"][0] == pytest.approx(ev["burnout_s"][0] - lift, abs=0.5)
        # AND the mean descent rates under each canopy
        assert s["descent_mps"]["drogue"] == pytest.approx(want["drogue_mps"], rel=0.1), s["descent_mps"]
        assert s["descent_mps"]["main"] == pytest.approx(want["main_mps"], rel=0.1), s["descent_mps"]
        assert want["drogue_mps"] > 1.5 * want["main_mps"]  # two canopies the summary must tell apart
        # AND the landing point, in degrees, is where the truth landed (within the GPS error)
        lat, lon = s["landing"]["lat_deg"], s["landing"]["lon_deg"]
        north_m = (lat - want["landing_deg"][0]) * 111_200
        east_m = (lon - want["landing_deg"][1]) * 111_200 * math.cos(math.radians(lat))
        assert math.hypot(north_m, east_m) < 15.0, (s["landing"], want["landing_deg"])

        # WHEN the report is downloaded
        r = c.get(row["urls"]["report"])
        # THEN it is one HTML page with the summary and four inline SVG plots, nothing outside
        assert r.status_code == 200 and r.headers["content-type"].startswith("text/html")
        assert "attachment" in r.headers["content-disposition"]
        html = r.text
        assert (
            html.count("<svg") == 4
            and "<script" not in html
            and "http://" not in html.replace("http://www.w3.org/2000/svg", "")
        )
        assert f"{mx['altitude_m']:.1f} m" in html and f"{lat:.6f}" in html

        # AND the replay's summary (its hindsight process) is the same estimate's
        wait_until(lambda: gs.station.replay_summary() is not None, 120, "the replay's headless summary")
        replayed = c.get("/api/replay").json()["summary"]
        assert replayed["max"]["altitude_m"] == pytest.approx(mx["altitude_m"], abs=1e-6)
        assert replayed["landing"]["lat_deg"] == pytest.approx(lat, abs=1e-9)
        assert c.get("/api/replay/report.html").text.count("<svg") == 4
        # AND "replay" of a flight the library does not have changes nothing
        assert c.post("/api/replay/open", json={"flight_id": row["id"] + 99}).status_code == 404
        assert c.get("/api/replay").json()["file"] == str(tlog)
