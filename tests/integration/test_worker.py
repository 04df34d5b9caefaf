"""The estimator worker process: states at a decimated rate, exact state after seeks and restarts."""

from __future__ import annotations

import contextlib
import os
import signal
import threading
import time

import numpy as np
import pytest
from stationkit import typical_rate_hz

from estimator.samples import BaroSample, ImuSample
from server.worker import EstimatorWorker, SampleHistory

TOY = "toy_estimator:ToyEstimator"


def flight_samples(n: int, rate_hz: float = 400.0) -> list:
    """A pad, then a 5 g boost along −down: IMU every sample, baro every 8th."""
    out = []
    for i in range(n):
        t = i / rate_hz
        up = 5 * 9.80665 if t > 1.0 else 0.0
        out.append(ImuSample(t, np.array([0.1 * np.sin(i), 0.0, -9.80665 - up]), np.zeros(3)))
        if i % 8 == 0:
            out.append(BaroSample(t, 101325.0))
    return out


def straight_run(samples: list, count: int):
    from toy_estimator import ToyEstimator

    est = ToyEstimator()
    last = None
    for s in samples[:count]:
        last = est.step(s) or last
    return last


class States:
    def __init__(self) -> None:
        self.items = []
        self.resets = 0
        self.lock = threading.Lock()

    def on_state(self, state, recv_time_s, extras) -> None:
        with self.lock:
            self.items.append((time.monotonic(), state, extras))

    def on_reset(self) -> None:
        self.resets += 1

    def wait_for_time(self, time_s: float, timeout_s: float = 20.0):
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            with self.lock:
                if self.items and self.items[-1][1].time_s >= time_s - 1e-9:
                    return self.items[-1]
            time.sleep(0.01)
        raise AssertionError(f"no state at {time_s} s within {timeout_s} s; last {self.items[-1:]}")


def test_a_caught_up_worker_sends_each_state_at_once_up_to_its_rate_cap() -> None:
    """Live at 1600 Hz of IMU: every state goes out the moment it is made (nothing waits for a
    timer), capped at one per min_emit_period_s (2 ms: 500 Hz)."""
    samples = flight_samples(2000)
    history = SampleHistory()
    got = States()
    worker = EstimatorWorker(
        history, on_state=got.on_state, factory=TOY, emit_period_s=0.01, min_emit_period_s=0.002
    ).start()
    try:
        t0 = time.monotonic()
        for s in samples:  # live: 400 Hz IMU at 4× real time
            history.append(s)
            if isinstance(s, ImuSample):
                time.sleep(max(0.0, t0 + s.time_s / 4 - time.monotonic()))
        _, last, extras = got.wait_for_time(samples[-1].time_s)
        expected = straight_run(samples, len(samples))
        np.testing.assert_allclose(last.pos_ned_m, expected.pos_ned_m, rtol=1e-12)
        assert extras["max_altitude_m"] == pytest.approx(-expected.pos_ned_m[2])
        assert extras["rocket_axis_b"] == [0.0, 0.0, -1.0]
        rate = typical_rate_hz([item[0] for item in got.items])
        assert 150 <= rate <= 520, f"states at {rate:.0f} Hz from 1600 Hz of IMU; want the 500 Hz cap"
    finally:
        worker.stop()


def test_a_worker_behind_its_input_decimates_and_still_sends_the_last_state() -> None:
    """A catch-up over a full history (a replay as fast as possible): one state per emit_period_s
    while behind, then the state of the very last sample."""
    samples = flight_samples(40_000)
    history = SampleHistory(samples)
    got = States()
    t0 = time.monotonic()
    worker = EstimatorWorker(
        history, on_state=got.on_state, factory=TOY, emit_period_s=0.02, min_emit_period_s=0.002
    ).start()
    try:
        _, last, _ = got.wait_for_time(samples[-1].time_s, timeout_s=60)
        assert last.pos_ned_m == pytest.approx(straight_run(samples, len(samples)).pos_ned_m, rel=1e-12)
        span = got.items[-1][0] - t0
        assert len(got.items) <= span / 0.02 + 5, (
            f"{len(got.items)} states in {span:.2f} s of catch-up; want ≤ one per 20 ms"
        )
        assert len(got.items) < len(samples) / 20, "the catch-up was not decimated"
    finally:
        worker.stop()


def test_seek_backwards_and_forwards_gives_the_state_of_a_straight_run() -> None:
    samples = flight_samples(6000)
    history = SampleHistory(samples)
    got = States()
    limit = {"n": len(samples)}
    worker = EstimatorWorker(
        history,
        on_state=got.on_state,
        on_reset=got.on_reset,
        factory=TOY,
        limit=lambda: limit["n"],
        wait=lambda n: time.sleep(0.005),
        checkpoint_every=1000,
    ).start()
    try:
        got.wait_for_time(samples[-1].time_s)
        assert worker.status()["checkpoints"] >= 6
        for count in (1234, 5100, 40, 900):
            expected = straight_run(samples, count)
            seen = len(got.items)
            limit["n"] = count
            worker.seek(count)
            deadline = time.monotonic() + 20
            while time.monotonic() < deadline:  # the first state after the seek at the target time
                fresh = [st for _, st, _ in got.items[seen:] if abs(st.time_s - expected.time_s) < 1e-9]
                if fresh:
                    break
                time.sleep(0.01)
            state = fresh[0]
            assert state.time_s == pytest.approx(expected.time_s), f"seek to {count}: at {state.time_s}"
            np.testing.assert_allclose(
                state.vel_ned_mps, expected.vel_ned_mps, rtol=1e-12, err_msg=f"seek {count}"
            )
        assert got.resets == 3, (
            "backwards seeks and the one forward past checkpoints (1234 → 5100: from 4999) reload a "
            "checkpoint; the short one forward (40 → 900, none in between) runs on"
        )
    finally:
        worker.stop()


def test_killed_worker_is_restarted_and_catches_up(tmp_path) -> None:
    samples = flight_samples(4000)
    history = SampleHistory()
    got = States()
    worker = EstimatorWorker(
        history,
        on_state=got.on_state,
        on_reset=got.on_reset,
        factory=TOY,
        keep_history=False,
        checkpoint_every=500,
    ).start()
    try:
        for s in samples[:2500]:
            history.append(s)
        got.wait_for_time(samples[2499].time_s)
        pid = worker.pid
        worker.kill_for_test()
        for s in samples[2500:]:  # ingest goes on while the worker is dead
            history.append(s)
        _, state, _ = got.wait_for_time(samples[-1].time_s, timeout_s=30)
        assert worker.pid != pid and worker.status()["restarts"] == 1
        expected = straight_run(samples, len(samples))
        np.testing.assert_allclose(state.pos_ned_m, expected.pos_ned_m, rtol=1e-12)
        assert history.base > 0, "a live history is trimmed below the older kept checkpoint"
    finally:
        worker.stop()


def test_a_hung_worker_is_restarted_from_its_checkpoint() -> None:
    """kill -STOP on the worker: its heartbeat stops → after stall_s it is killed and restarted
    from the newest checkpoint, and the state is a straight run's (main: alive, no restart, ever
    further behind)."""
    samples = flight_samples(4000)
    history = SampleHistory()
    got = States()
    worker = EstimatorWorker(
        history, on_state=got.on_state, factory=TOY, checkpoint_every=500, stall_s=1.0
    ).start()
    try:
        for s in samples[:2500]:
            history.append(s)
        got.wait_for_time(samples[2499].time_s)
        time.sleep(1.5)  # caught up and idle for longer than stall_s: the heartbeat goes on, no restart
        assert worker.status()["restarts"] == 0
        pid = worker.pid
        os.kill(pid, signal.SIGSTOP)
        t0 = time.monotonic()
        for s in samples[2500:]:
            history.append(s)
        _, state, _ = got.wait_for_time(samples[-1].time_s, timeout_s=30)
        recovered_s = time.monotonic() - t0
        status = worker.status()
        assert worker.pid != pid and status["restarts"] == 1 and status["stalls"] == 1, status
        assert recovered_s < 1.0 + 5.0, f"recovered after {recovered_s:.1f} s"
        expected = straight_run(samples, len(samples))
        np.testing.assert_allclose(state.pos_ned_m, expected.pos_ned_m, rtol=1e-12)
    finally:
        with contextlib.suppress(ProcessLookupError):
            os.kill(pid, signal.SIGKILL)
        worker.stop()


def test_worker_that_crashes_mid_flight_recovers(tmp_path) -> None:
    marker = tmp_path / "die"
    marker.write_text("once")
    samples = flight_samples(3000)
    history = SampleHistory(samples)
    got = States()
    worker = EstimatorWorker(
        history,
        on_state=got.on_state,
        factory=TOY,
        config={"die_at": 1700, "die_once_file": str(marker)},
        checkpoint_every=400,
    ).start()
    try:
        _, state, _ = got.wait_for_time(samples[-1].time_s, timeout_s=30)
        assert not marker.exists() and worker.status()["restarts"] == 1
        np.testing.assert_allclose(state.pos_ned_m, straight_run(samples, len(samples)).pos_ned_m, rtol=1e-12)
    finally:
        worker.stop()


def test_calibration_corrects_the_imu_before_the_estimator() -> None:
    """cal.json's model a_m = G a + b: the worker feeds a = G⁻¹ (a_m − b), ω = ω_m − b_g."""
    samples = [s for s in flight_samples(800) if isinstance(s, ImuSample)]
    bias = np.array([0.0, 0.0, 0.5])
    cal = {
        "model": "a_m = G a + b; w_m = w + b_g",
        "accel": {"G": np.diag([1.0, 1.0, 1.02]).tolist(), "bias_mps2": bias.tolist()},
        "gyro": {"bias_rps": [0.01, 0.0, 0.0]},
    }
    history = SampleHistory(samples)
    got = States()
    worker = EstimatorWorker(history, on_state=got.on_state, factory=TOY, calibration=cal).start()
    try:
        _, state, _ = got.wait_for_time(samples[-1].time_s)
    finally:
        worker.stop()
    from toy_estimator import ToyEstimator

    est = ToyEstimator()
    g_inv = np.linalg.inv(np.diag([1.0, 1.0, 1.02]))
    for s in samples:
        corrected = ImuSample(s.time_s, g_inv @ (s.accel_mps2 - bias), s.gyro_rps - [0.01, 0.0, 0.0])
        expected = est.step(corrected)
    np.testing.assert_allclose(state.vel_ned_mps, expected.vel_ned_mps, rtol=1e-9)
    assert abs(state.vel_ned_mps[2] - straight_run(samples, len(samples)).vel_ned_mps[2]) > 0.3, "it mattered"


def test_both_estimators_meet_the_worker_protocol_and_a_non_estimator_is_named() -> None:
    from toy_estimator import ToyEstimator

    from estimator.filter import Estimator
    from server.worker import WorkerEstimator

    assert isinstance(Estimator(), WorkerEstimator) and isinstance(ToyEstimator(), WorkerEstimator)
    worker = EstimatorWorker(
        SampleHistory(flight_samples(10)), on_state=States().on_state, factory="collections:Counter"
    )
    worker.start()
    try:
        deadline = time.monotonic() + 30
        while worker.status()["last_error"] is None and time.monotonic() < deadline:
            time.sleep(0.05)
    finally:
        worker.stop()
    assert worker.status()["last_error"] == (
        "TypeError: Counter is not an estimator the worker can run: no step, events, rocket_axis_b"
    )


def test_the_checkpoint_runners_checkpoints_are_the_straight_runs() -> None:
    """The runner (server/checkpoint_runner.py) runs the worker's loop over the whole history in a
    process of its own: each of its checkpoints is the estimator a straight run has after that
    sample, so a seek that loads one is exact."""
    import pickle

    from server.checkpoint_runner import CheckpointRunner

    samples = flight_samples(3000)
    got: dict[int, bytes] = {}
    runner = CheckpointRunner(
        SampleHistory(samples), on_checkpoint=got.__setitem__, factory=TOY, checkpoint_every=500
    ).start()
    try:
        deadline = time.monotonic() + 60
        while not runner.done and time.monotonic() < deadline:
            time.sleep(0.05)
        assert runner.status() == {
            "checkpoints": len(samples) // 500,
            "reached": len(samples) // 500 * 500,
            "done": True,
            "note": None,
        }
    finally:
        runner.stop()
    assert sorted(got) == [i * 500 - 1 for i in range(1, len(samples) // 500 + 1)]
    for idx, blob in got.items():
        est, max_altitude_m = pickle.loads(blob)
        truth = straight_run(samples, idx + 1)
        np.testing.assert_array_equal(est.pos, truth.pos_ned_m, err_msg=f"checkpoint {idx}")
        np.testing.assert_array_equal(est.vel, truth.vel_ned_mps, err_msg=f"checkpoint {idx}")
        assert max_altitude_m >= -truth.pos_ned_m[2]


def test_a_checkpoint_runner_stopped_early_ends_quietly() -> None:
    from server.checkpoint_runner import CheckpointRunner

    errors: list = []
    old_hook = threading.excepthook
    threading.excepthook = errors.append
    try:
        for delay_s in (0.0, 0.2):
            runner = CheckpointRunner(
                SampleHistory(flight_samples(20_000)), on_checkpoint=lambda i, b: None, factory=TOY
            )
            runner.start()
            pid = runner.pid
            time.sleep(delay_s)
            runner.stop()
            assert runner.status()["note"] is None, "stopped: nothing went wrong"
            assert runner.start().pid == pid, "no second process, and none after a stop"
    finally:
        threading.excepthook = old_hook
    assert errors == []
