"""estimator.eskf.fuse_mag: the magnetometer model, its start and its gates (GIVEN / WHEN / THEN)."""

from __future__ import annotations

import math

import numpy as np

from estimator.eskf.filter_state import filter_state_around
from estimator.eskf.fuse_common import active_size
from estimator.eskf.fuse_mag import (
    MAG_BAD,
    MAG_FUSED,
    MAG_REJECTED,
    MAG_SKIPPED,
    MAG_STARTED,
    mag_prediction,
    mag_step,
)
from estimator.eskf.memory import MAG_GIVEN_UP, MAG_ON, YAW_DECOUPLED
from estimator.eskf.params import FilterParams
from estimator.eskf.state_layout import DMB, DMN, DTHETA, MB, MN, NE, NX, Q
from estimator.math import quaternion as quat

FIELD_N = np.array([0.22, 0.03, 0.42])
"""An Earth field in NED (gauss): 0.47 G, dipping 62°."""
HARD_IRON = np.array([0.12, -0.08, 0.05])


def rotation(q: np.ndarray) -> np.ndarray:
    return quat.to_matrix(q)


def reading(q: np.ndarray, field_n: np.ndarray = FIELD_N, hard: np.ndarray = HARD_IRON) -> np.ndarray:
    """What a magnetometer at attitude q reads: Rᵀ m_n + h."""
    return rotation(q).T @ field_n + hard


def flying_state(q: np.ndarray, params: FilterParams | None = None):
    x = np.zeros(NX)
    x[Q] = q
    P = np.diag(np.full(NE, 1e-6))
    P[DTHETA, DTHETA] = np.diag([1e-4, 1e-4, math.radians(5.0) ** 2])
    state = filter_state_around(x, P, params or FilterParams())
    m = state.mem[0]
    m["aligned"] = 1
    m["yaw_aligned"] = 1
    m["mag_t"] = math.nan
    return state


def test_the_attitude_jacobian_is_the_derivative_of_the_predicted_reading() -> None:
    # GIVEN an attitude well off the axes
    q = quat.exp(np.array([0.4, -0.7, 1.9]))
    R = rotation(q)
    pred, H = np.empty(3), np.empty((3, 3))
    mag_prediction(R, FIELD_N, HARD_IRON, pred, H)
    assert np.allclose(pred, reading(q), atol=1e-12)
    # WHEN the true attitude is Exp(δθ) ⊗ q for small global δθ
    for k in range(3):
        d = np.zeros(3)
        d[k] = 1e-6
        q_true = quat.multiply(quat.exp(d), q)
        numeric = (reading(q_true) - pred) / 1e-6
        # THEN the reading moves by H δθ
        assert np.allclose(numeric, H[:, k], atol=1e-6), (k, numeric, H[:, k])


def test_the_first_reading_after_the_heading_starts_the_field_from_it() -> None:
    # GIVEN a filter with a heading, no magnetometer state yet
    q = quat.exp(np.array([0.05, 0.02, 1.0]))
    state = flying_state(q)
    # WHEN a reading arrives
    code = mag_step(state, 1.0, reading(q))
    # THEN the field in NED is the reading turned by the attitude (the hard iron taken as 0 for now)
    assert code == MAG_STARTED and state.mem[0]["mag_on"] == MAG_ON
    assert np.allclose(state.x[MN], rotation(q) @ reading(q), atol=1e-12)
    assert np.allclose(state.x[MB], 0.0)
    # and its uncertainty holds the hard iron's prior, anti-correlated with the field's
    p = FilterParams()
    assert np.allclose(np.diag(state.P[DMB, DMB]), p.mag_hard_iron_sigma0_gauss**2)
    assert np.all(np.diag(state.P[DMN, DMN]) >= p.mag_hard_iron_sigma0_gauss**2)
    assert np.allclose(state.P, state.P.T)
    assert np.all(np.linalg.eigvalsh(state.P) > -1e-12)


def test_readings_as_the_rocket_rolls_separate_the_hard_iron_from_the_field() -> None:
    # GIVEN a rocket standing up, rolling at 2 rev/s, its attitude known
    up = quat.exp(np.array([0.0, math.pi / 2 - 0.05, 0.0]))  # body x ≈ up (−down)
    state = flying_state(up)
    rng = np.random.default_rng(3)
    t = 0.0
    for i in range(400):
        t = i * 0.21  # (readings at 5 Hz, the default interval; 0.42 of a turn apart)
        q = quat.multiply(up, quat.exp(np.array([2 * math.pi * 2.0 * t, 0.0, 0.0])))
        state.x[Q] = q
        mag_step(state, t, reading(q) + rng.normal(0.0, 0.003, 3))
    # THEN the transverse hard iron (body y, z: the roll turns the field about x) is found, and the
    # horizontal field in NED with it — what the heading is read from
    assert state.mem[0]["n_mag_fused"] > 300
    assert np.allclose(state.x[MB][1:], HARD_IRON[1:], atol=0.01), state.x[MB]
    assert np.allclose(state.x[MN][:2], FIELD_N[:2], atol=0.01), state.x[MN]
    # the axial hard iron is not (the roll never turns the field along the axis: it stays in the
    # vertical field, both uncertain, until the rocket pitches over)
    sigma_hx = math.sqrt(state.P[DMB, DMB][0, 0])
    assert sigma_hx > 0.5 * FilterParams().mag_hard_iron_sigma0_gauss
    assert abs((state.x[MN][2] - state.x[MB][0]) - (FIELD_N[2] - HARD_IRON[0])) < 0.02


def test_bad_readings_are_counted_and_never_fused() -> None:
    q = quat.exp(np.array([0.05, 0.02, 1.0]))
    state = flying_state(q)
    assert mag_step(state, 1.0, reading(q)) == MAG_STARTED
    x0 = state.x.copy()
    for k, bad in enumerate(([1e38, 0.0, 0.0], [math.inf, 0.2, 0.1], [0.0, 0.0, 0.0], [np.nan, 0.1, 0.2])):
        assert mag_step(state, 2.0 + k, np.array(bad)) == MAG_BAD
    assert state.mem[0]["n_mag_bad"] == 4
    # a row with no reading at all is not a bad reading
    assert mag_step(state, 7.0, np.full(3, np.nan)) == MAG_SKIPPED and state.mem[0]["n_mag_bad"] == 4
    assert np.array_equal(state.x, x0)
    # a reading 90° off in heading is rejected by the gate, the state untouched
    turned = quat.multiply(quat.exp(np.array([0.0, 0.0, math.pi / 2])), q)
    assert mag_step(state, 8.0, reading(turned, hard=np.zeros(3))) == MAG_REJECTED
    assert np.array_equal(state.x, x0) and state.mem[0]["n_mag_rejected"] == 1
    # and a good one is fused
    assert mag_step(state, 9.0, reading(q)) == MAG_FUSED


def test_no_heading_no_field_and_readings_closer_than_the_interval_skipped() -> None:
    q = quat.IDENTITY.copy()
    state = flying_state(q)
    state.mem[0]["yaw_aligned"] = YAW_DECOUPLED
    assert mag_step(state, 1.0, reading(q)) == MAG_SKIPPED and state.mem[0]["mag_on"] == 0
    state.mem[0]["yaw_aligned"] = 1
    assert mag_step(state, 1.0, reading(q)) == MAG_STARTED
    assert mag_step(state, 1.0 + 0.5 * FilterParams().mag_interval_s, reading(q)) == MAG_SKIPPED
    assert mag_step(state, 1.0 + 1.01 * FilterParams().mag_interval_s, reading(q)) == MAG_FUSED


def test_a_magnetometer_whose_readings_keep_failing_the_gate_is_given_up() -> None:
    # GIVEN a started magnetometer whose readings then stop fitting (a field 90° off in heading,
    # as axes other than the IMU's would give while the rocket turns)
    q = quat.exp(np.array([0.05, 0.02, 1.0]))
    state = flying_state(q)
    assert mag_step(state, 1.0, reading(q)) == MAG_STARTED
    turned = quat.multiply(quat.exp(np.array([0.0, 0.0, math.pi / 2])), q)
    interval = 1.01 * FilterParams().mag_interval_s
    codes = [mag_step(state, 2.0 + k * interval, reading(turned, hard=np.zeros(3))) for k in range(40)]
    # THEN after a few rejections it is given up for the flight, and a good reading is no longer fused
    m = state.mem[0]
    assert m["mag_on"] == MAG_GIVEN_UP and m["n_mag_given_up"] == 1
    # its states marginalised out: the filter is one without a magnetometer again
    assert not state.P[DMN].any() and not state.P[:, DMB].any()
    assert active_size(state.P) == DMN.start
    assert codes.count(MAG_REJECTED) < 25 and codes[-1] == MAG_SKIPPED
    x0 = state.x.copy()
    assert mag_step(state, 20.0, reading(q)) == MAG_SKIPPED
    assert np.array_equal(state.x, x0)
