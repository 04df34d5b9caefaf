"""The seed's IMU error models and their inverses (body frame, SI units).

Gyro:           ω_m = ω + b_g                       (rad/s)
Accelerometer:  a_m = G a + b_a                     (m/s²)

``a`` is the true specific force (what a perfect accelerometer reads: +g up on a still
pad), ``G`` the 3×3 scale-factor/misalignment matrix (identity for a perfect sensor),
``b`` the biases. Every function takes a single vector ``(3,)`` or a series ``(N, 3)``
(any ``(..., 3)``); ``G`` and ``b`` are shared by all rows.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.linalg import lu_factor

FloatArray = NDArray[np.float64]

MAX_CONDITION = 1e6
"""Largest condition number of G accepted: beyond it G⁻¹ amplifies noise by > 10⁶."""


def _vec(value: ArrayLike, name: str) -> FloatArray:
    arr = np.asarray(value, dtype=np.float64)
    if arr.shape[-1:] != (3,):
        raise ValueError(f"{name}: expected shape (3,) or (N, 3), got {arr.shape}")
    if not np.all(np.isfinite(arr)):
        bad = np.argwhere(~np.isfinite(arr))[0]
        raise ValueError(f"{name}: NaN or inf at index {tuple(int(i) for i in bad)}")
    return arr


def _bias(value: ArrayLike, name: str) -> FloatArray:
    arr = _vec(value, name)
    if arr.shape != (3,):
        raise ValueError(f"{name}: expected one bias vector of shape (3,), got {arr.shape}")
    return arr


def check_scale_matrix(g_matrix: ArrayLike) -> FloatArray:
    """Return G as a (3, 3) array after checking it is finite and invertible.

    Raises:
        ValueError: wrong shape, NaN/inf, or condition number > :data:`MAX_CONDITION`.
    """
    g = np.asarray(g_matrix, dtype=np.float64)
    if g.shape != (3, 3):
        raise ValueError(f"G: expected a 3x3 matrix, got shape {g.shape}")
    if not np.all(np.isfinite(g)):
        raise ValueError("G: contains NaN or inf")
    cond = np.linalg.cond(g)
    if not np.isfinite(cond) or cond > MAX_CONDITION:
        raise ValueError(f"G: singular or ill-conditioned (condition number {cond:.3g} > {MAX_CONDITION:g})")
    return g


def gyro_measurement(omega_true_rps: ArrayLike, bias_rps: ArrayLike) -> FloatArray:
    """What the gyro reads. Implements: ω_m = ω + b_g."""
    return _vec(omega_true_rps, "omega_true_rps") + _bias(bias_rps, "bias_rps")


def correct_gyro(omega_measured_rps: ArrayLike, bias_rps: ArrayLike) -> FloatArray:
    """Rate from a gyro reading. Implements: ω = ω_m − b_g."""
    return _vec(omega_measured_rps, "omega_measured_rps") - _bias(bias_rps, "bias_rps")


def accel_measurement(
    specific_force_mps2: ArrayLike, g_matrix: ArrayLike, bias_mps2: ArrayLike
) -> FloatArray:
    """What the accelerometer reads. Implements: a_m = G a + b_a (row-wise for (N, 3))."""
    a = _vec(specific_force_mps2, "specific_force_mps2")
    g = check_scale_matrix(g_matrix)
    return a @ g.T + _bias(bias_mps2, "bias_mps2")


def correct_accel(accel_measured_mps2: ArrayLike, g_matrix: ArrayLike, bias_mps2: ArrayLike) -> FloatArray:
    """Specific force from an accelerometer reading. Implements: a = G⁻¹ (a_m − b_a).

    Solved with G's LU factors (no explicit inverse), by :func:`solve_3x3_rows`: a reading gives
    the same bits alone as within a series (the live worker corrects one sample at a time, the
    headless estimate a whole log).
    """
    a_m = _vec(accel_measured_mps2, "accel_measured_mps2")
    g = check_scale_matrix(g_matrix)
    return solve_3x3_rows(g, a_m - _bias(bias_mps2, "bias_mps2"))


def solve_3x3_rows(m: FloatArray, rhs: FloatArray) -> FloatArray:
    """x with M x = r for each row r of ``rhs`` ((3,) or (..., 3)); M (3, 3) invertible.

    Implements: P M = L U (LAPACK getrf, partial pivoting), then L y = P r and U x = y by
    substitution, written out per component so that every row takes the same operations in
    the same order whatever the number of rows (a LAPACK solve with many right-hand sides
    blocks them and may differ from a single one in the last bit).
    """
    lu, piv = lu_factor(m, check_finite=False)
    r = np.array(rhs, dtype=np.float64, copy=True)
    c = [r[..., 0], r[..., 1], r[..., 2]]
    for i, p in enumerate(piv):  # the row interchanges, in order
        c[i], c[p] = c[p], c[i]
    y0 = c[0]
    y1 = c[1] - lu[1, 0] * y0
    y2 = c[2] - lu[2, 0] * y0 - lu[2, 1] * y1
    x2 = y2 / lu[2, 2]
    x1 = (y1 - lu[1, 2] * x2) / lu[1, 1]
    x0 = (y0 - lu[0, 1] * x1 - lu[0, 2] * x2) / lu[0, 0]
    return np.stack([x0, x1, x2], axis=-1)
