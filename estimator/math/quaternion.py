"""Quaternion algebra: Hamilton convention, scalar first ``(w, x, y, z)``.

``q_nb`` rotates body-frame vectors into the navigation (NED) frame:
``v_n = q_nb ⊗ (0, v_b) ⊗ q_nb*``, equivalently ``v_n = R(q_nb) @ v_b``.

Every function works on a single quaternion of shape ``(4,)`` or on a stack of
shape ``(..., 4)``; vectors likewise ``(3,)`` or ``(..., 3)``.

Reference: J. Solà, "Quaternion kinematics for the error-state Kalman filter"
(arXiv:1711.02508), §3 (Hamilton product, exponential and logarithm maps).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

FloatArray = NDArray[np.float64]

IDENTITY: FloatArray = np.array([1.0, 0.0, 0.0, 0.0])
"""The identity rotation ``(1, 0, 0, 0)``."""

_SMALL_ANGLE_RAD = 1e-6
_UNIT_TOLERANCE = 1e-6


def _as_quat(q: ArrayLike, name: str = "q") -> FloatArray:
    arr = np.asarray(q, dtype=np.float64)
    if arr.shape[-1:] != (4,):
        raise ValueError(f"{name}: expected shape (..., 4), got {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name}: quaternion contains NaN or inf")
    return arr


def _as_vec(v: ArrayLike, name: str = "v") -> FloatArray:
    arr = np.asarray(v, dtype=np.float64)
    if arr.shape[-1:] != (3,):
        raise ValueError(f"{name}: expected shape (..., 3), got {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name}: vector contains NaN or inf")
    return arr


def multiply(p: ArrayLike, q: ArrayLike) -> FloatArray:
    """Hamilton product ``p ⊗ q``.

    Implements: (Solà eq. 12)
        [pw qw - pv·qv,  pw qv + qw pv + pv × qv]
    """
    p = _as_quat(p, "p")
    q = _as_quat(q, "q")
    pw, px, py, pz = np.moveaxis(p, -1, 0)
    qw, qx, qy, qz = np.moveaxis(q, -1, 0)
    return np.stack(
        [
            pw * qw - px * qx - py * qy - pz * qz,
            pw * qx + px * qw + py * qz - pz * qy,
            pw * qy - px * qz + py * qw + pz * qx,
            pw * qz + px * qy - py * qx + pz * qw,
        ],
        axis=-1,
    )


def conjugate(q: ArrayLike) -> FloatArray:
    """Conjugate ``q* = (w, -x, -y, -z)``; the inverse of a unit quaternion."""
    q = _as_quat(q)
    return q * np.array([1.0, -1.0, -1.0, -1.0])


def normalize(q: ArrayLike) -> FloatArray:
    """Scale ``q`` to unit norm.

    Raises:
        ValueError: if ``q`` holds NaN/inf or has (near) zero norm.
    """
    q = _as_quat(q)
    norm = np.linalg.norm(q, axis=-1, keepdims=True)
    if np.any(norm < 1e-12):
        raise ValueError("q: cannot normalise a zero quaternion")
    return q / norm


def check_unit(q: ArrayLike, *, tolerance: float = _UNIT_TOLERANCE) -> FloatArray:
    """Return ``q`` as an array after checking it is a finite unit quaternion.

    Raises:
        ValueError: naming the largest norm error if ``| |q| - 1 | > tolerance``.
    """
    q = _as_quat(q)
    err = np.abs(np.linalg.norm(q, axis=-1) - 1.0)
    if np.any(err > tolerance):
        raise ValueError(
            f"q: not a unit quaternion (| |q| - 1 | = {float(np.max(err)):.3g} > {tolerance:g}); "
            "normalise it first"
        )
    return q


def rotate(q: ArrayLike, v: ArrayLike) -> FloatArray:
    """Rotate vector ``v`` by unit quaternion ``q``: ``q ⊗ (0, v) ⊗ q*``.

    With ``q = q_nb`` this maps a body-frame vector into NED.

    Implements: v' = v + 2 w (u × v) + 2 u × (u × v), with q = (w, u).
    """
    q = _as_quat(q)
    v = _as_vec(v)
    w = q[..., :1]
    u = q[..., 1:]
    t = 2.0 * np.cross(u, v)
    return v + w * t + np.cross(u, t)


def to_matrix(q: ArrayLike) -> FloatArray:
    """Rotation matrix ``R(q)`` with ``R @ v == rotate(q, v)`` (Solà eq. 115)."""
    q = check_unit(q)
    w, x, y, z = np.moveaxis(q, -1, 0)
    r = np.stack(
        [
            1 - 2 * (y * y + z * z),
            2 * (x * y - w * z),
            2 * (x * z + w * y),
            2 * (x * y + w * z),
            1 - 2 * (x * x + z * z),
            2 * (y * z - w * x),
            2 * (x * z - w * y),
            2 * (y * z + w * x),
            1 - 2 * (x * x + y * y),
        ],
        axis=-1,
    )
    return r.reshape(q.shape[:-1] + (3, 3))


def from_matrix(r: ArrayLike) -> FloatArray:
    """Unit quaternion (``w >= 0``) of a rotation matrix.

    Implements Shepperd's method: pick the largest of 4w², 4x², 4y², 4z² as the
    pivot so that no division is by a small number.

    Raises:
        ValueError: if ``r`` is not (close to) a proper rotation matrix.
    """
    r = np.asarray(r, dtype=np.float64)
    if r.shape[-2:] != (3, 3):
        raise ValueError(f"r: expected shape (..., 3, 3), got {r.shape}")
    if not np.all(np.isfinite(r)):
        raise ValueError("r: matrix contains NaN or inf")
    orth = np.abs(np.einsum("...ji,...jk->...ik", r, r) - np.eye(3)).max(axis=(-2, -1))
    if np.any(orth > 1e-6) or np.any(np.linalg.det(r) < 0):
        raise ValueError("r: not a rotation matrix (RᵀR ≠ I or det R < 0)")
    flat = r.reshape(-1, 3, 3)
    out = np.empty((flat.shape[0], 4))
    for i, m in enumerate(flat):
        tr = m[0, 0] + m[1, 1] + m[2, 2]
        pivots = (tr, m[0, 0], m[1, 1], m[2, 2])
        k = int(np.argmax(pivots))
        if k == 0:
            s = 2.0 * np.sqrt(1.0 + tr)
            qv = (0.25 * s, (m[2, 1] - m[1, 2]) / s, (m[0, 2] - m[2, 0]) / s, (m[1, 0] - m[0, 1]) / s)
        elif k == 1:
            s = 2.0 * np.sqrt(1.0 + m[0, 0] - m[1, 1] - m[2, 2])
            qv = ((m[2, 1] - m[1, 2]) / s, 0.25 * s, (m[0, 1] + m[1, 0]) / s, (m[0, 2] + m[2, 0]) / s)
        elif k == 2:
            s = 2.0 * np.sqrt(1.0 - m[0, 0] + m[1, 1] - m[2, 2])
            qv = ((m[0, 2] - m[2, 0]) / s, (m[0, 1] + m[1, 0]) / s, 0.25 * s, (m[1, 2] + m[2, 1]) / s)
        else:
            s = 2.0 * np.sqrt(1.0 - m[0, 0] - m[1, 1] + m[2, 2])
            qv = ((m[1, 0] - m[0, 1]) / s, (m[0, 2] + m[2, 0]) / s, (m[1, 2] + m[2, 1]) / s, 0.25 * s)
        out[i] = qv
    out *= np.where(out[:, :1] < 0, -1.0, 1.0)
    out /= np.linalg.norm(out, axis=-1, keepdims=True)
    return out.reshape(r.shape[:-2] + (4,))


def exp(rotvec: ArrayLike) -> FloatArray:
    """Quaternion of a rotation vector ``θ`` (axis × angle, rad).

    Implements: q = Exp(θ) = [cos(|θ|/2), sin(|θ|/2) θ/|θ|]  (Solà eq. 101),
    with the Taylor series [1 - |θ|²/8, θ/2 (1 - |θ|²/24)] below 1e-6 rad.
    """
    v = _as_vec(rotvec, "rotvec")
    angle = np.linalg.norm(v, axis=-1, keepdims=True)
    small = angle < _SMALL_ANGLE_RAD
    safe = np.where(small, 1.0, angle)
    half = 0.5 * angle
    w = np.where(small, 1.0 - angle**2 / 8.0, np.cos(half))
    k = np.where(small, 0.5 - angle**2 / 48.0, np.sin(half) / safe)
    return np.concatenate([w, k * v], axis=-1)


def log(q: ArrayLike) -> FloatArray:
    """Rotation vector of a unit quaternion, angle in ``[0, π]``.

    Implements: θ = Log(q) = 2 atan2(|u|, w) u/|u|  (Solà eq. 105), taking the
    shorter of ``q`` and ``-q`` so that the angle never exceeds π.
    """
    q = check_unit(q)
    q = np.where(q[..., :1] < 0, -q, q)
    w = q[..., :1]
    u = q[..., 1:]
    n = np.linalg.norm(u, axis=-1, keepdims=True)
    small = n < _SMALL_ANGLE_RAD
    safe = np.where(small, 1.0, n)
    k = np.where(small, 2.0 / np.maximum(w, 0.5), 2.0 * np.arctan2(n, w) / safe)
    return k * u


def angle_between(p: ArrayLike, q: ArrayLike) -> FloatArray:
    """Angle (rad, ``[0, π]``) of the rotation taking ``p`` to ``q``: ``|Log(p* ⊗ q)|``."""
    d = multiply(conjugate(p), q)
    return 2.0 * np.arctan2(np.linalg.norm(d[..., 1:], axis=-1), np.abs(d[..., 0]))
