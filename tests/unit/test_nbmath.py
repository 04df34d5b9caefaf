"""estimator.math.nbmath: the numba scalar twins agree with estimator.math.quaternion (independent code)."""

from __future__ import annotations

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from estimator.eskf.alignment import quat_from_matrix_kernel
from estimator.math import nbmath
from estimator.math import quaternion as quat

finite = st.floats(-3.0, 3.0, allow_nan=False)


@settings(max_examples=60, deadline=None)
@given(st.tuples(finite, finite, finite), st.tuples(finite, finite, finite))
def test_twins_agree_with_the_quaternion_module(r1, r2) -> None:
    p = quat.exp(np.array(r1))
    q = quat.exp(np.array(r2))
    out = np.empty(4)
    nbmath.q_mul(p, q, out)
    assert np.allclose(out, quat.multiply(p, q), atol=1e-12)
    nbmath.q_exp(*r1, out)
    assert np.allclose(out, quat.exp(np.array(r1)), atol=1e-12)
    R = np.empty((3, 3))
    nbmath.q_to_R(q, R)
    assert np.allclose(R, quat.to_matrix(q), atol=1e-12)
    back = np.empty(4)
    quat_from_matrix_kernel(R, back)
    assert quat.angle_between(back, q) < 1e-6
    v = np.array([0.3, -1.2, 2.0])
    mv = np.empty(3)
    nbmath.mat_vec(R, v, mv)
    assert np.allclose(mv, quat.rotate(q, v), atol=1e-12)
    nbmath.mat_t_vec(R, mv, out[:3])
    assert np.allclose(out[:3], v, atol=1e-12)


def test_skew_is_the_cross_product() -> None:
    rng = np.random.default_rng(4)
    for _ in range(20):
        v, w = rng.normal(size=3), rng.normal(size=3)
        S = np.empty((3, 3))
        nbmath.skew(v, S)
        assert np.allclose(S @ w, np.cross(v, w), atol=1e-12)
        assert np.allclose(S, -S.T)
