"""What every fuse step shares: the gated scalar Kalman update, the error injection, FuseResult.

A measurement vector is fused as a sequence of scalar updates (Bierman; valid because each
sensor's noise is diagonal), which needs no matrix inverse:

    y  = z − h(x) − H δx          innovation against the running error estimate δx
    S  = H P Hᵀ + r               innovation variance
    test_ratio = y² / (gate² S)   PX4 EKF2's form: accepted when test_ratio <= 1
    K  = P Hᵀ / S,   δx ← δx + K y,   P ← P − K (P Hᵀ)ᵀ

then the error is injected into the nominal state and reset (Solà §6.2, §6.3):

    q ← Exp(δθ) ⊗ q   (δθ in NED),   v, p, b_g, b_a, s, b_baro, k_baro, m_n, h_mag ← + δ…,   δx ← 0
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from estimator.eskf.state_layout import (
    BA_I,
    BB_I,
    BG_I,
    DBA_I,
    DBB_I,
    DBG_I,
    DKB_I,
    DMB_I,
    DMN_I,
    DP_I,
    DSG_I,
    DTHETA_I,
    DV_I,
    KB_I,
    MB_I,
    MN_I,
    NE,
    P_I,
    Q_I,
    SG_I,
    V_I,
)
from estimator.jit import njit
from estimator.math import nbmath

RESULT_FIELDS = 4
"""Columns of a fuse-result row: innovation, innovation_var, test_ratio, accepted (0/1)."""


@dataclass(frozen=True, slots=True)
class FuseResult:
    """The outcome of fusing one scalar measurement (PX4 EKF2's innovation diagnostics)."""

    innovation: float
    """y = z − h(x), in the measurement's unit."""
    innovation_var: float
    """S = H P Hᵀ + R, in the measurement's unit squared."""
    test_ratio: float
    """y² / (gate² S): <= 1 passes the gate."""
    accepted: bool

    @classmethod
    def from_row(cls, row: np.ndarray) -> FuseResult:
        return cls(float(row[0]), float(row[1]), float(row[2]), bool(row[3] > 0.5))


@njit(cache=True, inline="always")
def active_size(P: np.ndarray) -> int:
    """The rows of P in use: NE, or the states before the magnetometer's (DMN_I) while those are
    not started — their rows and columns are then all zero, and every product with them is zero
    (the cost of a step falls by (24/18)² on a flight without a magnetometer)."""
    if P[DMN_I, DMN_I] == 0.0 and P[DMB_I, DMB_I] == 0.0:
        return DMN_I
    return NE


@njit(cache=True)
def scalar_test_ratio(
    P: np.ndarray, dx: np.ndarray, h_idx: np.ndarray, h_val: np.ndarray, y: float, r: float, gate: float
) -> tuple[float, float, float]:
    """(y_eff, S, test_ratio) of a scalar measurement with sparse row H (indices, values)."""
    y_eff = y
    s = r
    for a in range(h_idx.shape[0]):
        ia = h_idx[a]
        y_eff -= h_val[a] * dx[ia]
        for b in range(h_idx.shape[0]):
            s += h_val[a] * P[ia, h_idx[b]] * h_val[b]
    if not s > 0.0:
        return y_eff, s, math.inf
    return y_eff, s, y_eff * y_eff / (gate * gate * s)


@njit(cache=True)
def scalar_update(
    P: np.ndarray, dx: np.ndarray, h_idx: np.ndarray, h_val: np.ndarray, y_eff: float, s: float
) -> None:
    """δx ← δx + K y, P ← P − K (P Hᵀ)ᵀ with K = P Hᵀ / S (in place), over P's rows in use."""
    n = active_size(P)
    pht = np.zeros(n)
    for a in range(h_idx.shape[0]):
        ia = h_idx[a]
        ha = h_val[a]
        for i in range(n):
            pht[i] += P[i, ia] * ha
    inv_s = 1.0 / s
    for i in range(n):
        dx[i] += pht[i] * inv_s * y_eff
    for i in range(n):
        ki = pht[i] * inv_s
        for j in range(n):
            P[i, j] -= ki * pht[j]
    for i in range(n):
        if P[i, i] < 1e-18:
            P[i, i] = 1e-18


@njit(cache=True)
def fuse_scalar(
    P: np.ndarray,
    dx: np.ndarray,
    h_idx: np.ndarray,
    h_val: np.ndarray,
    y: float,
    r: float,
    gate: float,
    res: np.ndarray,
) -> bool:
    """Gate and fuse one scalar; writes (innovation, S, test_ratio, accepted) into ``res`` (4,)."""
    y_eff, s, ratio = scalar_test_ratio(P, dx, h_idx, h_val, y, r, gate)
    res[0] = y_eff
    res[1] = s
    res[2] = ratio
    ok = ratio <= 1.0
    res[3] = 1.0 if ok else 0.0
    if ok:
        scalar_update(P, dx, h_idx, h_val, y_eff, s)
    return ok


@njit(cache=True)
def inject(x: np.ndarray, dx: np.ndarray) -> None:
    """Fold the error estimate into the nominal state and zero it (Solà eq. 282-283, global δθ)."""
    dq = np.empty(4)
    nbmath.q_exp(dx[DTHETA_I], dx[DTHETA_I + 1], dx[DTHETA_I + 2], dq)
    q = x[Q_I : Q_I + 4].copy()
    qn = np.empty(4)
    nbmath.q_mul(dq, q, qn)
    nbmath.q_normalize(qn)
    for i in range(4):
        x[Q_I + i] = qn[i]
    for i in range(3):
        x[V_I + i] += dx[DV_I + i]
        x[P_I + i] += dx[DP_I + i]
        x[BG_I + i] += dx[DBG_I + i]
        x[BA_I + i] += dx[DBA_I + i]
    x[SG_I] += dx[DSG_I]
    x[BB_I] += dx[DBB_I]
    x[KB_I] += dx[DKB_I]
    for i in range(3):
        x[MN_I + i] += dx[DMN_I + i]
        x[MB_I + i] += dx[DMB_I + i]
    for i in range(NE):
        dx[i] = 0.0


@njit(cache=True)
def unit_row(index: int) -> tuple[np.ndarray, np.ndarray]:
    """H = e_index as a sparse row."""
    h_idx = np.empty(1, dtype=np.int64)
    h_idx[0] = index
    h_val = np.ones(1)
    return h_idx, h_val
