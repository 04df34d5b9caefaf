"""Scalar, allocation-light twins of :mod:`estimator.math.quaternion` for the filter's numba kernels.

Same conventions (Hamilton, scalar first, ``q_nb`` maps body → NED); no argument checks
(the kernels check their inputs once, at the edge). ``tests/unit/test_nbmath.py`` checks
each against :mod:`estimator.math.quaternion`.
"""

from __future__ import annotations

import math

import numpy as np

from estimator.jit import njit

SMALL_ANGLE_RAD = 1e-6


@njit(cache=True, fastmath=False)
def q_mul(p: np.ndarray, q: np.ndarray, out: np.ndarray) -> None:
    """out = p ⊗ q (Solà eq. 12); ``out`` may not alias ``p`` or ``q``."""
    pw, px, py, pz = p[0], p[1], p[2], p[3]
    qw, qx, qy, qz = q[0], q[1], q[2], q[3]
    out[0] = pw * qw - px * qx - py * qy - pz * qz
    out[1] = pw * qx + px * qw + py * qz - pz * qy
    out[2] = pw * qy - px * qz + py * qw + pz * qx
    out[3] = pw * qz + px * qy - py * qx + pz * qw


@njit(cache=True)
def q_exp(rx: float, ry: float, rz: float, out: np.ndarray) -> None:
    """out = Exp(θ) = [cos(|θ|/2), sin(|θ|/2) θ/|θ|] (Solà eq. 101), Taylor below 1e-6 rad."""
    a2 = rx * rx + ry * ry + rz * rz
    a = math.sqrt(a2)
    if a < SMALL_ANGLE_RAD:
        w = 1.0 - a2 / 8.0
        k = 0.5 - a2 / 48.0
    else:
        w = math.cos(0.5 * a)
        k = math.sin(0.5 * a) / a
    out[0] = w
    out[1] = k * rx
    out[2] = k * ry
    out[3] = k * rz


@njit(cache=True)
def q_normalize(q: np.ndarray) -> None:
    """q ← q / |q| in place."""
    n = math.sqrt(q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3])
    q[0] /= n
    q[1] /= n
    q[2] /= n
    q[3] /= n


@njit(cache=True)
def q_to_R(q: np.ndarray, R: np.ndarray) -> None:
    """R(q) with R @ v = q ⊗ v ⊗ q* (Solà eq. 115), into the 3×3 ``R``."""
    w, x, y, z = q[0], q[1], q[2], q[3]
    R[0, 0] = 1.0 - 2.0 * (y * y + z * z)
    R[0, 1] = 2.0 * (x * y - w * z)
    R[0, 2] = 2.0 * (x * z + w * y)
    R[1, 0] = 2.0 * (x * y + w * z)
    R[1, 1] = 1.0 - 2.0 * (x * x + z * z)
    R[1, 2] = 2.0 * (y * z - w * x)
    R[2, 0] = 2.0 * (x * z - w * y)
    R[2, 1] = 2.0 * (y * z + w * x)
    R[2, 2] = 1.0 - 2.0 * (x * x + y * y)


@njit(cache=True)
def mat_vec(R: np.ndarray, v: np.ndarray, out: np.ndarray) -> None:
    """out = R v (3×3 times 3)."""
    for i in range(3):
        out[i] = R[i, 0] * v[0] + R[i, 1] * v[1] + R[i, 2] * v[2]


@njit(cache=True)
def skew(v: np.ndarray, out: np.ndarray) -> None:
    """out = [v]×, the cross-product matrix: [v]× w = v × w."""
    out[0, 0] = 0.0
    out[0, 1] = -v[2]
    out[0, 2] = v[1]
    out[1, 0] = v[2]
    out[1, 1] = 0.0
    out[1, 2] = -v[0]
    out[2, 0] = -v[1]
    out[2, 1] = v[0]
    out[2, 2] = 0.0


@njit(cache=True)
def mat_t_vec(R: np.ndarray, v: np.ndarray, out: np.ndarray) -> None:
    """out = Rᵀ v (3×3 transposed times 3)."""
    for i in range(3):
        out[i] = R[0, i] * v[0] + R[1, i] * v[1] + R[2, i] * v[2]


@njit(cache=True)
def tilt_rad(R: np.ndarray, axis_b: np.ndarray) -> float:
    """Angle between the rocket axis (body) and NED up: acos(−(R a)_d)."""
    up = -(R[2, 0] * axis_b[0] + R[2, 1] * axis_b[1] + R[2, 2] * axis_b[2])
    up = min(1.0, max(-1.0, up))
    return math.acos(up)


@njit(cache=True)
def rotate_about_down(q: np.ndarray, angle_rad: float, out: np.ndarray) -> None:
    """out = Exp(angle·ẑ_ned) ⊗ q: turn the whole attitude about NED down (a yaw change)."""
    qz = np.empty(4)
    q_exp(0.0, 0.0, angle_rad, qz)
    q_mul(qz, q, out)
