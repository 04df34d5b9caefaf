"""web.latest: keep the newest value, release it at most once per period (worker, hub, scene)."""

from __future__ import annotations

import pytest

from web.latest import LatestByKey, RateCap


def test_the_newest_value_replaces_one_not_taken_and_the_rate_is_capped() -> None:
    cap: RateCap[int] = RateCap(0.1)
    assert cap.take(0.0) is None and cap.wait_s(0.0) is None, "nothing offered"
    cap.offer(1)
    assert cap.take(0.0) == 1, "the first value goes at once"
    for v in (2, 3, 4):
        cap.offer(v)
    assert cap.take(0.05) is None and cap.wait_s(0.05) == pytest.approx(0.05)
    assert cap.take(0.1) == 4, "older values were dropped"
    assert (cap.offered, cap.released) == (4, 2)
    cap.offer(5)
    assert cap.take(0.16, period_s=0.05) == 5, "a call may pass its own period"
    cap.offer(6)
    assert cap.take_now(0.17) == 6 and cap.last_s == 0.17, "take_now ignores the period"
    cap.offer(7)
    cap.clear()
    assert not cap.pending and cap.take(10.0) is None


def test_each_key_keeps_its_newest_at_its_own_rate_in_key_order() -> None:
    slots: LatestByKey[str, str] = LatestByKey({"events": 0.0, "state": 1 / 60})
    slots.offer("state", "s1")
    slots.offer("events", "e1")
    assert slots.take_due(0.0) == [("events", "e1"), ("state", "s1")]
    slots.offer("state", "s2")
    slots.offer("state", "s3")
    slots.offer("events", "e2")
    slots.offer("replay", "r1")  # an unlisted key: uncapped, after the listed ones
    assert slots.take_due(0.001) == [("events", "e2"), ("replay", "r1")], "state waits for its period"
    assert slots.wait_s(0.001) == pytest.approx(1 / 60 - 0.001)
    assert slots.take_due(1 / 60) == [("state", "s3")]
    assert slots.wait_s(1.0) is None


def test_a_negative_period_is_refused() -> None:
    with pytest.raises(ValueError, match="period_s"):
        RateCap(-1.0)
