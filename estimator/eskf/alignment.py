"""Pad alignment: is the rocket still, which way is its nose, and how is it oriented.

On a still pad the accelerometer reads the reaction to gravity, ``f_b = R(q_nb)ᵀ (0, 0, −g)``
(≈ 9.81 m/s² "up"), and the gyro reads its bias (the seed's gyro model ω_m = ω + b with
ω = 0). So:

- gyro bias = mean pad rate;
- NED up in body axes = mean pad specific force / its norm → the tilt (two angles);
- the rocket axis, when not configured, is the body axis nearest to that up vector
  (snapped to ±x/±y/±z: the rail may lean 5–15°, so the raw vector is not the axis);
- heading (rotation about the vertical) is not observable from gravity: it comes from the
  configured launch azimuth (the direction the rail leans), otherwise it is left uncertain
  and reset in flight from GPS velocity (:mod:`estimator.eskf.fuse_gps`).
"""

from __future__ import annotations

import math

import numpy as np

from estimator.jit import njit
from estimator.math.constants import STANDARD_GRAVITY_MPS2
from estimator.rocket_axis import parse_axis

MIN_LEAN_FOR_AZIMUTH_RAD = math.radians(1.0)
"""Below this rail lean the launch azimuth does not fix the heading (a vertical rail)."""


def detect_axis(f_pad_b: np.ndarray) -> np.ndarray:
    """Rocket axis from the mean pad specific force: the nearest of ±x/±y/±z to "up".

    Implements: a = sign(f_k) e_k with k = argmax |f_k|.

    Raises:
        ValueError: if the specific force is not finite or (near) zero.
    """
    f = np.asarray(f_pad_b, dtype=np.float64)
    if f.shape != (3,) or not np.all(np.isfinite(f)) or np.linalg.norm(f) < 1.0:
        raise ValueError(f"detect_axis: pad specific force {f!r} is not a finite ~9.8 m/s² vector")
    out = np.empty(3)
    detect_axis_kernel(f, out)
    return out


@njit(cache=True)
def detect_axis_kernel(f: np.ndarray, out: np.ndarray) -> None:
    k = 0
    for i in range(1, 3):
        if abs(f[i]) > abs(f[k]):
            k = i
    out[0] = 0.0
    out[1] = 0.0
    out[2] = 0.0
    out[k] = 1.0 if f[k] > 0 else -1.0


@njit(cache=True)
def quat_from_matrix_kernel(R: np.ndarray, q: np.ndarray) -> None:
    """Shepperd's method (largest pivot), w >= 0."""
    tr = R[0, 0] + R[1, 1] + R[2, 2]
    if tr >= R[0, 0] and tr >= R[1, 1] and tr >= R[2, 2]:
        s = 2.0 * math.sqrt(1.0 + tr)
        q[0] = 0.25 * s
        q[1] = (R[2, 1] - R[1, 2]) / s
        q[2] = (R[0, 2] - R[2, 0]) / s
        q[3] = (R[1, 0] - R[0, 1]) / s
    elif R[0, 0] >= R[1, 1] and R[0, 0] >= R[2, 2]:
        s = 2.0 * math.sqrt(1.0 + R[0, 0] - R[1, 1] - R[2, 2])
        q[0] = (R[2, 1] - R[1, 2]) / s
        q[1] = 0.25 * s
        q[2] = (R[0, 1] + R[1, 0]) / s
        q[3] = (R[0, 2] + R[2, 0]) / s
    elif R[1, 1] >= R[2, 2]:
        s = 2.0 * math.sqrt(1.0 - R[0, 0] + R[1, 1] - R[2, 2])
        q[0] = (R[0, 2] - R[2, 0]) / s
        q[1] = (R[0, 1] + R[1, 0]) / s
        q[2] = 0.25 * s
        q[3] = (R[1, 2] + R[2, 1]) / s
    else:
        s = 2.0 * math.sqrt(1.0 - R[0, 0] - R[1, 1] + R[2, 2])
        q[0] = (R[1, 0] - R[0, 1]) / s
        q[1] = (R[0, 2] + R[2, 0]) / s
        q[2] = (R[1, 2] + R[2, 1]) / s
        q[3] = 0.25 * s
    if q[0] < 0:
        for i in range(4):
            q[i] = -q[i]
    n = math.sqrt(q[0] ** 2 + q[1] ** 2 + q[2] ** 2 + q[3] ** 2)
    for i in range(4):
        q[i] /= n


@njit(cache=True)
def initial_attitude_kernel(f_b: np.ndarray, axis_b: np.ndarray, azimuth_rad: float, q: np.ndarray) -> bool:
    """q_nb from the pad specific force and, if finite, the launch azimuth; returns "heading known".

    Implements: D_b = −f/|f| (NED down in body axes); ĥ = the rail lean, the rocket axis minus
    its vertical part, normalised; with the azimuth α of the lean (from north, towards east):
    N_b = cos α ĥ − sin α (D_b × ĥ), E_b = D_b × N_b; R_nb = [N_bᵀ; E_bᵀ; D_bᵀ].
    Without an azimuth (or with a rail within 1° of vertical) α = 0 is used and the heading
    is reported unknown.
    """
    fn = math.sqrt(f_b[0] ** 2 + f_b[1] ** 2 + f_b[2] ** 2)
    d = np.empty(3)
    for i in range(3):
        d[i] = -f_b[i] / fn
    up_dot = -(axis_b[0] * d[0] + axis_b[1] * d[1] + axis_b[2] * d[2])
    h = np.empty(3)
    for i in range(3):
        h[i] = axis_b[i] + up_dot * d[i]  # axis − (axis·up) up, with up = −d
    hn = math.sqrt(h[0] ** 2 + h[1] ** 2 + h[2] ** 2)
    known = math.isfinite(azimuth_rad) and hn > math.sin(MIN_LEAN_FOR_AZIMUTH_RAD)
    if hn < 1e-6:
        # rail exactly vertical: any horizontal body direction will do
        k = 0
        for i in range(1, 3):
            if abs(d[i]) < abs(d[k]):
                k = i
        for i in range(3):
            h[i] = -d[k] * d[i]
        h[k] += 1.0
        hn = math.sqrt(h[0] ** 2 + h[1] ** 2 + h[2] ** 2)
    for i in range(3):
        h[i] /= hn
    alpha = azimuth_rad if known else 0.0
    dxh = np.empty(3)
    dxh[0] = d[1] * h[2] - d[2] * h[1]
    dxh[1] = d[2] * h[0] - d[0] * h[2]
    dxh[2] = d[0] * h[1] - d[1] * h[0]
    ca = math.cos(alpha)
    sa = math.sin(alpha)
    R = np.empty((3, 3))
    for i in range(3):
        R[0, i] = ca * h[i] - sa * dxh[i]
        R[1, i] = sa * h[i] + ca * dxh[i]
        R[2, i] = d[i]
    quat_from_matrix_kernel(R, q)
    return known


def initial_attitude(
    f_pad_b: np.ndarray, axis_b: np.ndarray, *, launch_azimuth_deg: float | None = None
) -> tuple[np.ndarray, bool]:
    """Pure form of :func:`initial_attitude_kernel`: ``(q_nb, heading_known)``.

    Args:
        f_pad_b: mean pad specific force, body (m/s²).
        axis_b: rocket axis, unit, body.
        launch_azimuth_deg: direction the rail leans, degrees from north towards east.
    """
    f = np.asarray(f_pad_b, dtype=np.float64)
    if f.shape != (3,) or not np.all(np.isfinite(f)) or np.linalg.norm(f) < 1.0:
        raise ValueError(f"initial_attitude: pad specific force {f!r} is not a finite ~9.8 m/s² vector")
    a = parse_axis(axis_b, where="axis_b")
    q = np.empty(4)
    az = math.nan if launch_azimuth_deg is None else math.radians(float(launch_azimuth_deg))
    known = initial_attitude_kernel(f, a, az, q)
    return q, bool(known)


def static_mask(
    accel_mps2: np.ndarray,
    gyro_rps: np.ndarray,
    *,
    gravity_mps2: float = STANDARD_GRAVITY_MPS2,
    accel_tol_mps2: float = 1.0,
    gyro_max_rps: float = math.radians(5.0),
) -> np.ndarray:
    """Per-sample "could be still": | |f| − g | <= tol and |ω| <= max (shape (N,) bool)."""
    f = np.linalg.norm(np.asarray(accel_mps2, dtype=np.float64), axis=-1)
    w = np.linalg.norm(np.asarray(gyro_rps, dtype=np.float64), axis=-1)
    return (np.abs(f - gravity_mps2) <= accel_tol_mps2) & (w <= gyro_max_rps)


def pad_window(
    time_s: np.ndarray, accel_mps2: np.ndarray, gyro_rps: np.ndarray, *, min_duration_s: float = 1.0, **kw
) -> tuple[int, int] | None:
    """The first run of still samples lasting at least ``min_duration_s``: ``(start, stop)`` indices."""
    mask = static_mask(accel_mps2, gyro_rps, **kw)
    start = None
    for i, still in enumerate(mask):
        if still and start is None:
            start = i
        elif not still and start is not None:
            if time_s[i - 1] - time_s[start] >= min_duration_s:
                return start, i
            start = None
    if start is not None and time_s[-1] - time_s[start] >= min_duration_s:
        return start, len(mask)
    return None
