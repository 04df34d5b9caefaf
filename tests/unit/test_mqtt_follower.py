"""Which vehicle `apogee view` follows when a station publishes several (server/mqtt.py Follower):
the station's primary unless one is named, whatever order the broker delivers them in, and never
two vehicles' frames mixed on the page's hub. paho's own messages, the station's own hub; no broker
(tests/integration/test_mqtt.py runs the whole path through Mosquitto)."""

from __future__ import annotations

import json

import paho.mqtt.client as paho

from server.hub import TelemetryHub
from server.mqtt import Follower, parse_broker

BOOSTER = {"system_id": 2, "component_id": 1}


def message(topic: str, body, *, retained: bool = False) -> paho.MQTTMessage:
    msg = paho.MQTTMessage(topic=topic.encode())
    msg.payload = body if isinstance(body, bytes) else json.dumps(body).encode()
    msg.retain = retained
    return msg


def state(time_s: float, vehicle) -> dict:
    return {"type": "state", "time_s": time_s, "altitude_m": 10.0 * time_s, "vehicle": vehicle}


# As a broker may deliver them to a new subscriber: the retained topics first (the other
# vehicle's before the primary's), then what the station sends now. (A third element: retained.)
TWO_VEHICLES = [
    ("apogee/pad/online", b"true", True),
    ("apogee/pad/0-0/events", {"type": "events", "events": {}}, True),  # before the primary was heard
    ("apogee/pad/2-1/events", {"type": "events", "events": {"apogee_m": 108.0}, "vehicle": BOOSTER}, True),
    ("apogee/pad/2-1/summary", {"type": "summary", "system_id": 2, "primary": False, "phase": "coast"}, True),
    ("apogee/pad/1-1/events", {"type": "events", "events": {"apogee_m": 250.0}}, True),
    ("apogee/pad/2-1/state", state(1.0, BOOSTER)),
    ("apogee/pad/1-1/link", {"packets": 10, "loss_pct": 0.0}),
    ("apogee/pad/1-1/state", state(2.0, None)),
    ("apogee/pad/2-1/state", state(3.0, BOOSTER)),
    ("apogee/other/1-1/state", state(4.0, None)),  # another station
]


def follow(vehicle: str | None, messages=TWO_VEHICLES) -> tuple[Follower, TelemetryHub, list[dict]]:
    """The messages through paho's callback; the state frames the hub was given, in order."""
    follower = Follower(parse_broker("mqtt://127.0.0.1:1"), vehicle=vehicle)
    hub = TelemetryHub()
    follower.hub = hub
    states: list[dict] = []
    for topic, body, *retained in messages:
        follower.client.on_message(follower.client, None, message(topic, body, retained=bool(retained)))
        newest = hub.latest("state")
        if newest is not None and newest not in states:
            states.append(newest)
    return follower, hub, states


def test_without_a_vehicle_named_the_view_follows_the_primary_even_when_another_is_heard_first() -> None:
    follower, hub, states = follow(None)
    assert follower.station == "pad" and follower.vehicle == "1-1"
    assert [s["time_s"] for s in states] == [2.0], "the primary's states only"
    assert hub.latest("state")["time_s"] == 2.0
    assert hub.latest("events")["events"] == {"apogee_m": 250.0}, "the primary's events, not the booster's"
    assert follower.latest["link"] == {"packets": 10, "loss_pct": 0.0}, "heard before the choice, handed on"
    status = follower.status()
    listed = {v["vehicle"]: v for v in status["vehicles"]}
    assert listed["1-1"]["primary"] is True and listed["1-1"]["followed"] is True
    assert listed["2-1"]["primary"] is False and listed["2-1"]["followed"] is False
    assert listed["2-1"]["messages"] == 4 and listed["2-1"]["time_s"] == 3.0
    assert "other/1-1" in status["other_streams"] and status["bad_messages"] == 0


def test_the_vehicle_named_is_followed_and_handed_on_as_the_views_own() -> None:
    follower, hub, states = follow("2-1")
    assert [s["time_s"] for s in states] == [1.0, 3.0], "the booster's states only, in order"
    frame = hub.latest("state")
    assert frame["time_s"] == 3.0 and frame["vehicle"] is None, "the page's dashboard shows frames without it"
    events = hub.latest("events")
    assert events["events"] == {"apogee_m": 108.0} and "vehicle" not in events
    assert follower.latest["state"]["vehicle"] == BOOSTER, "what the broker carried is kept as it was"
    assert follower.status()["vehicle"] == "2-1"


def test_a_station_that_does_not_say_which_is_primary_is_followed_by_its_summary() -> None:
    """A station publishing one vehicle only (before several were published) has no ``primary``."""
    old = [("apogee/pad/1-1/summary", {"type": "summary", "system_id": 1, "phase": "pad"}, True)]
    follower, _, _ = follow(None, old + [("apogee/pad/1-1/state", state(1.0, None))])
    assert follower.vehicle == "1-1" and follower.latest["summary"]["phase"] == "pad"


def test_a_retained_primary_of_before_is_not_followed_when_the_station_now_has_another() -> None:
    """The broker still holds the retained summary and events of 1-1 (the station's primary
    before it replayed another file): the view follows 3-1, the primary it publishes now."""
    stale = [
        ("apogee/pad/1-1/events", {"type": "events", "events": {"apogee_m": 250.0}}, True),
        ("apogee/pad/1-1/summary", {"type": "summary", "system_id": 1, "primary": True}, True),
        ("apogee/pad/3-1/events", {"type": "events", "events": {"apogee_m": 80.0}}, True),
    ]
    now = [("apogee/pad/3-1/summary", {"type": "summary", "system_id": 3, "primary": True})]
    follower, hub, states = follow(None, stale + now + [("apogee/pad/3-1/state", state(5.0, None))])
    assert follower.vehicle == "3-1" and [s["time_s"] for s in states] == [5.0]
    assert hub.latest("events")["events"] == {"apogee_m": 80.0}, "its retained events, handed on once chosen"


def test_garbage_is_counted_and_chooses_nothing() -> None:
    junk = [
        ("apogee/pad/1-1/state", b"\xff\xfe"),
        ("apogee/pad/1-1/state", b"[1, 2]"),
        ("apogee/pad/x", b"{}"),
    ]
    follower, hub, states = follow(None, junk)
    assert follower.bad_messages == 2 and follower.vehicle is None and not states
    assert hub.latest("state") is None
