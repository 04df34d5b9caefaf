"""replay.recovery: the pad, the landing point (actual, or drifted under a canopy), distance and bearing."""

from __future__ import annotations

import math

import pytest

from replay.recovery import distance_bearing, landing_ne_m, latlon_of_ne, ne_of_latlon, pad_of, recovery

PAD = {"lat_deg": 47.397, "lon_deg": 8.545, "alt_m": 433.0}
FIX = {"fix_type": 3, "satellites": 9, "lat_deg": 47.3975, "lon_deg": 8.546, "alt_m": 500.0, "time_s": 30.0}


def test_under_a_canopy_the_landing_is_the_position_drifted_for_the_rest_of_the_descent() -> None:
    # GIVEN 200 m up, descending at 5 m/s with 3 m/s north and 1 m/s west of drift, 10 m N 20 m E
    kind, north, east = landing_ne_m([10.0, 20.0, -200.0], [3.0, -1.0, 5.0], "drogue")
    # THEN 40 s more of drift: 120 m north, 40 m west of where it is
    assert kind == "predicted"
    assert (north, east) == pytest.approx((130.0, -20.0))


def test_after_landing_it_is_the_landing_event_and_before_apogee_none() -> None:
    events = {"landing_s": 60.0, "landing_north_m": 108.9, "landing_east_m": 41.1}
    assert landing_ne_m([100.0, 40.0, 0.0], [0, 0, 0], "landed", events) == ("actual", 108.9, 41.1)
    assert landing_ne_m([100.0, 40.0, 0.0], [0, 0, 0], "landed", {}) == ("actual", 100.0, 40.0)
    assert landing_ne_m([0.0, 0.0, -150.0], [0.0, 0.0, -60.0], "boost") is None
    # on the ground under the canopy, not yet called landed: where it is
    assert landing_ne_m([90.0, 30.0, -0.2], [0.3, 0.1, 0.05], "drogue") == ("predicted", 90.0, 30.0)


def test_distance_and_bearing_are_clockwise_from_north() -> None:
    assert distance_bearing(100.0, 0.0) == pytest.approx((100.0, 0.0))
    assert distance_bearing(0.0, 100.0) == pytest.approx((100.0, 90.0))
    south_west = 180.0 + math.degrees(math.atan2(4.0, 3.0))
    assert distance_bearing(-3.0, -4.0) == pytest.approx((5.0, south_west))


def test_degrees_and_metres_from_the_pad_go_there_and_back() -> None:
    lat, lon = latlon_of_ne(PAD, 1000.0, -500.0)
    assert lat > PAD["lat_deg"] and lon < PAD["lon_deg"]
    # 1000 m north is 1000 / 111,200 m per degree at 47° (WGS-84 meridian radius)
    assert (lat - PAD["lat_deg"]) * 111_200 == pytest.approx(1000.0, rel=2e-3)
    north, east = ne_of_latlon(PAD, lat, lon)
    assert (north, east) == pytest.approx((1000.0, -500.0), abs=1e-6)


def test_the_pad_is_the_estimators_origin_else_the_first_good_fix() -> None:
    assert pad_of((47.0, 8.0, 400.0), FIX)["source"] == "estimator"
    first = {"lat_deg": 47.3975, "lon_deg": 8.546, "alt_m": 500.0, "source": "first_fix"}
    assert pad_of(None, FIX) == first
    assert pad_of((math.nan, 8.0, 0.0), None) is None


def test_the_frames_recovery_has_the_fix_and_the_landing_from_the_pad() -> None:
    rec = recovery(
        pad=PAD | {"source": "estimator"},
        fix=FIX,
        pos_ned_m=[10.0, 20.0, -200.0],
        vel_ned_mps=[3.0, -1.0, 5.0],
        phase="main",
    )
    assert rec["fix"]["lat_deg"] == FIX["lat_deg"] and rec["fix"]["time_s"] == 30.0
    assert rec["fix"]["north_m"] == pytest.approx(55.6, abs=0.2)  # 0.0005° of latitude
    assert rec["landing"]["kind"] == "predicted"
    assert rec["landing"]["distance_m"] == pytest.approx(math.hypot(130.0, -20.0), abs=0.01)
    assert rec["landing"]["bearing_deg"] == pytest.approx(351.3, abs=0.1)
    no_fix = recovery(pad=PAD, fix={"fix_type": 1}, pos_ned_m=[0, 0, 0], vel_ned_mps=[0, 0, 0], phase="pad")
    assert no_fix["fix"] is None and no_fix["landing"] is None
    assert recovery(pad=None, fix=FIX, pos_ned_m=[0, 0, 0], vel_ned_mps=[0, 0, 0], phase="pad") is None


def test_a_map_tile_url_needs_http_and_z_x_y() -> None:
    from server.settings import Settings, check_tile_url

    url = "https://tile.openstreetmap.org/{z}/{x}/{y}.png"
    assert check_tile_url(url) == url and Settings(map_tiles=url).map_tiles == url
    assert Settings().map_tiles is None  # off by default: nothing fetched
    with pytest.raises(ValueError, match=r"missing \{y\}"):
        check_tile_url("https://tile.example/{z}/{x}.png")
    with pytest.raises(ValueError, match="http"):
        check_tile_url("file:///etc/{z}/{x}/{y}")
