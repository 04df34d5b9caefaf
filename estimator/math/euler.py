"""ZYX (yaw–pitch–roll) Euler angles, the seed's Euler-rate matrix L, and tilt.

Convention: aerospace ZYX. ``q_nb = q_z(yaw) ⊗ q_y(pitch) ⊗ q_x(roll)`` rotates body
vectors into NED: yaw ψ about NED down, then pitch θ about the new y, then roll φ about
the body x. Angles in radians; roll and yaw in (−π, π], pitch in [−π/2, π/2].

A ZYX set is singular at pitch = ±90° (body x vertical — a nose-forward rocket on the
pad): roll and yaw then turn about the same axis and only their difference (θ = +90°)
or sum (θ = −90°) is defined. :func:`euler_from_quat` then returns **roll = 0** and puts
the whole rotation about the vertical into yaw (``yaw = atan2(−R01, R11)``, = ψ − φ at
+90°, ψ + φ at −90°), and :func:`euler_rate_matrix` raises. Use :func:`tilt_deg` for a
rocket's attitude; the filter never holds Euler angles.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from estimator.math import quaternion as quat

FloatArray = NDArray[np.float64]

GIMBAL_LOCK_COS = 1e-6
"""|cos(pitch)| below which :func:`euler_from_quat` treats the attitude as gimbal-locked
(|pitch| within 1e-6 rad ≈ 0.2″ of 90°)."""

NED_UP: FloatArray = np.array([0.0, 0.0, -1.0])
"""Up in NED."""


def _angles(value: ArrayLike, name: str) -> FloatArray:
    arr = np.asarray(value, dtype=np.float64)
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name}: contains NaN or inf")
    return arr


def _unit_quat(q_nb: ArrayLike) -> FloatArray:
    """Finite, unit (within quaternion.check_unit's tolerance), renormalised to remove rounding."""
    return quat.normalize(quat.check_unit(q_nb))


def quat_from_euler(roll_rad: ArrayLike, pitch_rad: ArrayLike, yaw_rad: ArrayLike) -> FloatArray:
    """Quaternion ``q_nb`` of ZYX Euler angles (broadcast together), shape (..., 4).

    Implements the seed's half-angle product q = q_z(ψ) ⊗ q_y(θ) ⊗ q_x(φ), with
    c• = cos(•/2), s• = sin(•/2)::

        q0 = cφ cθ cψ + sφ sθ sψ
        q1 = sφ cθ cψ − cφ sθ sψ
        q2 = cφ sθ cψ + sφ cθ sψ
        q3 = cφ cθ sψ − sφ sθ cψ
    """
    phi = _angles(roll_rad, "roll_rad")
    theta = _angles(pitch_rad, "pitch_rad")
    psi = _angles(yaw_rad, "yaw_rad")
    cr, sr = np.cos(phi / 2), np.sin(phi / 2)
    cp, sp = np.cos(theta / 2), np.sin(theta / 2)
    cy, sy = np.cos(psi / 2), np.sin(psi / 2)
    return np.stack(
        np.broadcast_arrays(
            cr * cp * cy + sr * sp * sy,
            sr * cp * cy - cr * sp * sy,
            cr * sp * cy + sr * cp * sy,
            cr * cp * sy - sr * sp * cy,
        ),
        axis=-1,
    )


def euler_from_quat(q_nb: ArrayLike) -> FloatArray:
    """ZYX Euler angles ``[roll, pitch, yaw]`` (rad) of a unit quaternion, shape (..., 3).

    Implements the seed's formulas, with atan2 where the seed's atan loses the quadrant::

        roll  = atan2(2(q0q1 + q2q3), 1 − 2(q1² + q2²))
        pitch = −π/2 + 2 atan(sqrt((1 + s) / (1 − s))),  s = 2(q0q2 − q1q3)
              = −π/2 + 2 atan2(sqrt(1 + s), sqrt(1 − s))      (no division by 0 at s = ±1)
        yaw   = atan2(2(q0q3 + q1q2), 1 − 2(q2² + q3²))

    At gimbal lock (cos pitch < :data:`GIMBAL_LOCK_COS`): roll = 0 and
    yaw = atan2(−R01, R11) = atan2(−2(q1q2 − q0q3), 1 − 2(q1² + q3²)), see the module docstring.

    Raises:
        ValueError: NaN/inf or a non-unit quaternion.
    """
    q = _unit_quat(q_nb)
    q0, q1, q2, q3 = np.moveaxis(q, -1, 0)
    roll_num = 2 * (q0 * q1 + q2 * q3)
    roll_den = 1 - 2 * (q1 * q1 + q2 * q2)
    s = np.clip(2 * (q0 * q2 - q1 * q3), -1.0, 1.0)
    pitch = -np.pi / 2 + 2 * np.arctan2(np.sqrt(1 + s), np.sqrt(1 - s))
    roll = np.arctan2(roll_num, roll_den)
    yaw = np.arctan2(2 * (q0 * q3 + q1 * q2), 1 - 2 * (q2 * q2 + q3 * q3))
    locked = np.hypot(roll_num, roll_den) < GIMBAL_LOCK_COS
    if np.any(locked):
        yaw_locked = np.arctan2(-2 * (q1 * q2 - q0 * q3), 1 - 2 * (q1 * q1 + q3 * q3))
        roll = np.where(locked, 0.0, roll)
        yaw = np.where(locked, yaw_locked, yaw)
    return np.stack([roll, pitch, yaw], axis=-1)


def is_gimbal_locked(q_nb: ArrayLike, *, min_cos_pitch: float = GIMBAL_LOCK_COS) -> NDArray[np.bool_]:
    """True where |cos(pitch)| < ``min_cos_pitch``: roll and yaw not separable there."""
    q = _unit_quat(q_nb)
    q0, q1, q2, q3 = np.moveaxis(q, -1, 0)
    return np.hypot(2 * (q0 * q1 + q2 * q3), 1 - 2 * (q1 * q1 + q2 * q2)) < min_cos_pitch


def euler_rate_matrix(
    roll_rad: ArrayLike, pitch_rad: ArrayLike, *, min_cos_pitch: float = 1e-3
) -> FloatArray:
    """The seed's Euler-rate matrix L(φ, θ): ``[φ̇, θ̇, ψ̇] = L · [p, q, r]``, shape (..., 3, 3).

    Implements::

            | 1   sin φ tan θ   cos φ tan θ |
        L = | 0   cos φ         −sin φ      |
            | 0   sin φ / cos θ cos φ / cos θ |

    with body rates (p, q, r) in rad/s.

    Raises:
        ValueError: where |cos θ| < ``min_cos_pitch`` (default 1e-3, |θ| within 0.057° of
            90°): L is singular there — the Euler rates are unbounded at gimbal lock.
    """
    phi = _angles(roll_rad, "roll_rad")
    theta = _angles(pitch_rad, "pitch_rad")
    phi, theta = np.broadcast_arrays(phi, theta)
    c_theta = np.cos(theta)
    if np.any(np.abs(c_theta) < min_cos_pitch):
        worst = float(np.degrees(theta.flat[int(np.argmin(np.abs(c_theta)))]))
        raise ValueError(
            f"euler_rate_matrix: pitch = {worst:.4f}° is at the ZYX singularity (|cos pitch| < "
            f"{min_cos_pitch:g}); Euler rates are undefined there — use quaternion rates"
        )
    sf, cf = np.sin(phi), np.cos(phi)
    t_theta = np.tan(theta)
    one, zero = np.ones_like(phi), np.zeros_like(phi)
    rows = [
        [one, sf * t_theta, cf * t_theta],
        [zero, cf, -sf],
        [zero, sf / c_theta, cf / c_theta],
    ]
    return np.stack([np.stack(r, axis=-1) for r in rows], axis=-2)


def tilt_deg(q_nb: ArrayLike, rocket_axis_b: ArrayLike) -> FloatArray | float:
    """Tilt (°): angle between the rocket axis rotated into NED and NED up (0° = vertical).

    Implements: a_n = R(q_nb) a_b / |a_b|;  tilt = atan2(|a_n × up|, a_n · up),
    up = (0, 0, −1) — accurate near 0° and 180°, unlike acos.

    Args:
        q_nb: attitude(s), shape (..., 4), unit.
        rocket_axis_b: the nose direction in body axes, shape (3,) or broadcastable (..., 3);
            normalised here (any non-zero length).

    Returns:
        Tilt in degrees, shape (...) (a float for a single quaternion).
    """
    q = _unit_quat(q_nb)
    axis = np.asarray(rocket_axis_b, dtype=np.float64)
    if axis.shape[-1:] != (3,) or not np.all(np.isfinite(axis)):
        raise ValueError(f"rocket_axis_b: expected a finite (3,) vector, got {rocket_axis_b!r}")
    norm = np.linalg.norm(axis, axis=-1, keepdims=True)
    if np.any(norm < 1e-9):
        raise ValueError("rocket_axis_b: zero vector; give the nose direction, e.g. (1, 0, 0)")
    axis_n = quat.rotate(q, np.broadcast_to(axis / norm, q.shape[:-1] + (3,)))
    up_component = axis_n @ NED_UP
    horizontal = np.linalg.norm(np.cross(axis_n, NED_UP), axis=-1)
    out = np.degrees(np.arctan2(horizontal, up_component))
    return float(out) if out.ndim == 0 else out
