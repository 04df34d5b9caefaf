"""The replay clock: pacing, pause, seek generations, speed limits, jumps to events."""

from __future__ import annotations

import math

import pytest

from replay.clock import ReplayClock, check_speed, event_time_s


class Wall:
    """A wall clock the test advances by hand."""

    def __init__(self) -> None:
        self.t = 1000.0

    def __call__(self) -> float:
        return self.t


def test_cursor_moves_with_wall_time_times_speed_and_clamps() -> None:
    wall = Wall()
    clock = ReplayClock(10.0, 70.0, speed=2.0, wall_clock=wall)
    wall.t += 5.0
    assert clock.cursor_s == pytest.approx(20.0)
    clock.set_speed(0.5)
    wall.t += 4.0
    assert clock.cursor_s == pytest.approx(22.0), "speed change keeps the position reached"
    wall.t += 1000.0
    assert clock.cursor_s == 70.0 and clock.at_end


def test_pause_holds_and_play_resumes_from_there() -> None:
    wall = Wall()
    clock = ReplayClock(0.0, 100.0, wall_clock=wall)
    wall.t += 3.0
    clock.pause()
    wall.t += 50.0
    assert clock.cursor_s == pytest.approx(3.0)
    assert clock.wall_time_until(10.0) == math.inf
    clock.play()
    wall.t += 2.0
    assert clock.cursor_s == pytest.approx(5.0)
    assert clock.wall_time_until(10.0) == pytest.approx(5.0)


def test_seek_clamps_and_bumps_the_generation() -> None:
    wall = Wall()
    clock = ReplayClock(0.0, 100.0, wall_clock=wall)
    g0 = clock.generation
    assert clock.seek(-5.0) == 0.0
    assert clock.seek(42.0) == 42.0
    assert clock.generation == g0 + 2
    with pytest.raises(ValueError, match="not a finite number"):
        clock.seek(math.nan)
    wall.t += 1000
    clock.play()  # at the end: starts over
    assert clock.cursor_s == 0.0 and clock.generation == g0 + 3


def test_speed_limits_and_as_fast_as_possible() -> None:
    assert check_speed(0.1) == 0.1 and check_speed("20") == 20.0
    assert math.isinf(check_speed("max")) and math.isinf(check_speed(0))
    for bad in (0.05, 25, -1):
        with pytest.raises(ValueError, match="outside 0.1-20"):
            check_speed(bad)
    with pytest.raises(ValueError, match="not a number"):
        check_speed("fast")
    wall = Wall()
    clock = ReplayClock(0.0, 50.0, speed="max", wall_clock=wall)
    wall.t += 10
    assert clock.cursor_s == 0.0, "as fast as possible: the consumer drives the cursor"
    clock.advance_to(12.5)
    clock.advance_to(3.0)
    assert clock.cursor_s == 12.5
    snap = clock.snapshot()
    assert snap["speed"] is None and snap["as_fast_as_possible"] is True


def test_jump_to_events() -> None:
    events = {"liftoff_s": 61.0, "burnout_s": [63.5, 70.1], "apogee_s": 80.0, "drogue_s": None}
    assert event_time_s(events, "burnout") == 63.5
    clock = ReplayClock(0.0, 200.0, wall_clock=Wall())
    assert clock.jump("apogee", events) == 80.0
    assert clock.jump("liftoff", events, lead_s=2.0) == 59.0
    with pytest.raises(ValueError, match="has not been detected"):
        clock.jump("drogue", events)
    with pytest.raises(ValueError, match="not one of liftoff"):
        clock.jump("ejection", events)


def test_rejects_a_backwards_span() -> None:
    with pytest.raises(ValueError, match="must be finite"):
        ReplayClock(10.0, 5.0)


def test_a_held_clock_stays_at_its_start_until_released_and_play_does_not_release_it() -> None:
    wall = Wall()
    clock = ReplayClock(10.0, 70.0, speed=1.0, held=True, wall_clock=wall)
    wall.t += 30.0
    clock.play()
    assert clock.cursor_s == 10.0 and clock.held and clock.snapshot()["waiting_for_estimator"]
    assert math.isinf(clock.wall_time_until(11.0))
    clock.seek(40.0)  # a seek while held moves the cursor, which still waits
    wall.t += 5.0
    assert clock.cursor_s == 40.0
    clock.release()
    wall.t += 2.0
    assert clock.cursor_s == pytest.approx(42.0), "runs from where it was, not from when it was made"
    clock.release()  # once only
    assert clock.cursor_s == pytest.approx(42.0) and not clock.snapshot()["waiting_for_estimator"]


def test_a_held_clock_as_fast_as_possible_does_not_advance() -> None:
    clock = ReplayClock(0.0, 70.0, speed="max", held=True)
    clock.advance_to(30.0)
    assert clock.cursor_s == 0.0
    clock.release()
    clock.advance_to(30.0)
    assert clock.cursor_s == 30.0
