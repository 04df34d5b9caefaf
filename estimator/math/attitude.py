"""Attitude propagation from body rates: the seed's first-order model and accurate updates.

All functions propagate ``q_nb`` (body → NED, Hamilton, scalar first) with body-frame
gyro rates ω_b (rad/s): ``q̇ = ½ q ⊗ (0, ω_b) = ½ Ω(ω_b) q``. Body increments compose on
the right: ``q_k = q_{k−1} ⊗ Δq_k``.

Three updates, from the seed's to the accurate one:

- :func:`propagate_first_order` — the seed's Kalman model ``A = I + Δt/2 · Ω(p, q, r)``, then
  normalised. First order: the step's rotation angle is 2·atan(|ω|Δt/2) instead of
  |ω|Δt, so a 1000 °/s roll at 100 Hz loses 0.025° of roll per step (51° in 20 s of pure
  roll); with a 10 °/s pitch added, 30° attitude and 28° tilt error in 20 s.
- :func:`propagate_exact` — the exact exponential of the mid-point (trapezoid) rate,
  optionally with the two-sample coning term ``Δt²/12 · ω_{k−1} × ω_k``. Exact for a
  constant rate; for a spinning rocket whose transverse rate rotates with the roll
  (coning) its error is second order in (roll rate · Δt): ~1° (0.5° with the coning term)
  in the 1000 °/s + 10 °/s pitch, 100 Hz, 20 s test (tests/unit/test_attitude.py).
- :func:`propagate_cubic` / :func:`integrate_gyro` (``method="exact"``) — the rotation
  vector over each interval from Bortz's equation, integrated with RK4 over the cubic
  through the last four rate samples (causal: uses samples k−3..k for the interval
  k−1 → k). Fourth order in Δt; 0.005° in the same test.

Reference: J. E. Bortz, "A New Mathematical Formulation for Strapdown Inertial
Navigation", IEEE Trans. AES-7 (1971); P. G. Savage, "Strapdown Inertial Navigation
Integration Algorithm Design Part 1: Attitude Algorithms", JGCD 21(1) (1998), eq. 33;
J. Solà, arXiv:1711.02508, §4.6 (quaternion integration).
"""

from __future__ import annotations

from typing import Literal

import numpy as np
from numpy.typing import ArrayLike, NDArray

from estimator.math import quaternion as quat

FloatArray = NDArray[np.float64]

Method = Literal["exact", "coning", "midpoint", "seed"]
METHODS: tuple[str, ...] = ("exact", "coning", "midpoint", "seed")

CUBIC_SAMPLES = 4
"""Rate samples the cubic update uses (k−3..k)."""

_RK4_SUBSTEPS = 4
_MAX_STEP_ANGLE_RAD = np.pi


def _rates(gyro_rps: ArrayLike, name: str = "gyro_rps") -> FloatArray:
    arr = np.asarray(gyro_rps, dtype=np.float64)
    if arr.shape[-1:] != (3,):
        raise ValueError(f"{name}: expected shape (..., 3) in rad/s, got {arr.shape}")
    if not np.all(np.isfinite(arr)):
        bad = np.argwhere(~np.isfinite(arr))[0]
        raise ValueError(f"{name}: NaN or inf at index {tuple(int(i) for i in bad)}")
    return arr


def _dt(dt_s: ArrayLike) -> FloatArray:
    dt = np.asarray(dt_s, dtype=np.float64)
    if not np.all(np.isfinite(dt)) or np.any(dt < 0):
        raise ValueError(f"dt_s: must be finite and >= 0 s, got {dt_s!r}")
    return dt


def _check_step_angle(rotvec: FloatArray) -> None:
    angle = np.linalg.norm(rotvec, axis=-1)
    if np.any(angle > _MAX_STEP_ANGLE_RAD):
        raise ValueError(
            f"gyro: {float(np.degrees(angle.max())):.0f}° of rotation in one sample interval "
            "(> 180°): the rate is aliased; sample the gyro faster"
        )


def omega_matrix(gyro_rps: ArrayLike) -> FloatArray:
    """Ω(ω) with ``q̇ = ½ Ω(ω) q`` for body rates ω = (p, q, r), shape (..., 4, 4).

    Implements (right multiplication by the pure quaternion (0, ω): Ω(ω) q = q ⊗ (0, ω))::

            | 0  −p  −q  −r |
        Ω = | p   0   r  −q |
            | q  −r   0   p |
            | r   q  −p   0 |
    """
    w = _rates(gyro_rps)
    p, q, r = np.moveaxis(w, -1, 0)
    z = np.zeros_like(p)
    rows = [[z, -p, -q, -r], [p, z, r, -q], [q, -r, z, p], [r, q, -p, z]]
    return np.stack([np.stack(row, axis=-1) for row in rows], axis=-2)


def propagate_first_order(q_nb: ArrayLike, gyro_rps: ArrayLike, dt_s: ArrayLike) -> FloatArray:
    """The seed's discrete model: ``q⁺ = normalise((I + Δt/2 · Ω(ω)) q)``.

    Implements: A = I + Δt/2 Ω(p, q, r) (first-order truncation of exp(Δt/2 Ω)), then
    renormalisation (A does not preserve the norm: |A q| = sqrt(1 + |ω|²Δt²/4)).

    Args:
        q_nb: unit attitude, shape (..., 4).
        gyro_rps: body rate used over the step (rad/s), shape (..., 3).
        dt_s: step (s), >= 0.
    """
    q = quat.check_unit(q_nb)
    dt = _dt(dt_s)
    a = np.eye(4) + (dt[..., None, None] / 2) * omega_matrix(gyro_rps)
    return quat.normalize(np.einsum("...ij,...j->...i", a, q))


def coning_rotation_vector(gyro_prev_rps: ArrayLike, gyro_now_rps: ArrayLike, dt_s: ArrayLike) -> FloatArray:
    """Rotation vector over one interval for a rate linear in time (second order).

    Implements: φ = (ω₀ + ω₁)/2 · Δt + Δt²/12 · ω₀ × ω₁ — Bortz's φ̇ = ω + ½ φ × ω
    integrated with ω(t) linear between the samples (Savage 1998, eq. 33 for rates).
    """
    w0 = _rates(gyro_prev_rps, "gyro_prev_rps")
    w1 = _rates(gyro_now_rps, "gyro_now_rps")
    dt = _dt(dt_s)[..., None]
    return (w0 + w1) / 2 * dt + dt * dt / 12 * np.cross(w0, w1)


def propagate_exact(
    q_nb: ArrayLike,
    gyro_prev_rps: ArrayLike,
    gyro_now_rps: ArrayLike,
    dt_s: ArrayLike,
    *,
    coning: bool = False,
) -> FloatArray:
    """Exact exponential of the mid-point rate: ``q⁺ = q ⊗ Exp((ω_prev + ω_now)/2 · Δt)``.

    Implements: Solà eq. 214 (zeroth-order integration with the mid-point rate), exact
    for a constant rate. With ``coning=True`` adds the two-sample coning term
    Δt²/12 · ω_prev × ω_now (:func:`coning_rotation_vector`).

    Args:
        q_nb: unit attitude, shape (..., 4).
        gyro_prev_rps, gyro_now_rps: body rates at the start and end of the step (rad/s).
        dt_s: step (s), >= 0.
    """
    q = quat.check_unit(q_nb)
    if coning:
        rotvec = coning_rotation_vector(gyro_prev_rps, gyro_now_rps, dt_s)
    else:
        w0 = _rates(gyro_prev_rps, "gyro_prev_rps")
        w1 = _rates(gyro_now_rps, "gyro_now_rps")
        rotvec = (w0 + w1) / 2 * _dt(dt_s)[..., None]
    _check_step_angle(rotvec)
    return quat.normalize(quat.multiply(q, quat.exp(rotvec)))


def _bortz_rate(phi: FloatArray, omega: FloatArray) -> FloatArray:
    """φ̇ = ω + ½ φ×ω + c(|φ|) φ×(φ×ω), c = (1 − (|φ|/2) cot(|φ|/2)) / |φ|²  (Bortz 1971)."""
    n = np.linalg.norm(phi, axis=-1, keepdims=True)
    small = n < 0.1
    safe = np.where(small, 1.0, n)
    exact = (1.0 - (safe / 2) / np.tan(safe / 2)) / safe**2
    n2 = n * n
    c = np.where(small, 1.0 / 12 + n2 / 720 + n2 * n2 / 30240, exact)
    phi_x_w = np.cross(phi, omega)
    return omega + 0.5 * phi_x_w + c * np.cross(phi, phi_x_w)


def _lagrange(nodes_tau: FloatArray, nodes_w: FloatArray, tau: FloatArray) -> FloatArray:
    """Evaluate the polynomial through (nodes_tau (M,K), nodes_w (M,K,3)) at tau (M,) → (M,3)."""
    k = nodes_tau.shape[1]
    out = np.zeros(nodes_w.shape[:1] + (3,))
    for j in range(k):
        basis = np.ones_like(tau)
        for m in range(k):
            if m != j:
                basis = basis * (tau - nodes_tau[:, m]) / (nodes_tau[:, j] - nodes_tau[:, m])
        out += basis[:, None] * nodes_w[:, j, :]
    return out


def _check_times(time_s: ArrayLike, n: int) -> FloatArray:
    t = np.asarray(time_s, dtype=np.float64)
    if t.shape != (n,):
        raise ValueError(f"time_s: expected shape ({n},) to match gyro_rps, got {t.shape}")
    if not np.all(np.isfinite(t)):
        raise ValueError(f"time_s: NaN or inf at index {int(np.argmax(~np.isfinite(t)))}")
    steps = np.diff(t)
    if np.any(steps <= 0):
        i = int(np.argmax(steps <= 0))
        raise ValueError(f"time_s: not strictly increasing at index {i + 1} ({t[i]!r} s then {t[i + 1]!r} s)")
    return t


def _bortz_over_polynomial(t: FloatArray, w: FloatArray, end: FloatArray, k_nodes: int) -> FloatArray:
    """φ for the intervals ``end−1 → end`` with ω = the polynomial through samples end−k_nodes+1..end."""
    idx = (end - (k_nodes - 1))[:, None] + np.arange(k_nodes)[None, :]
    t0 = t[end - 1]
    h = t[end] - t0
    # Times relative to the interval start, in units of its length (well conditioned).
    nodes_tau = (t[idx] - t0[:, None]) / h[:, None]
    nodes_w = w[idx]
    m = len(end)
    phi = np.zeros((m, 3))
    sub = 1.0 / _RK4_SUBSTEPS
    hs = (h * sub)[:, None]
    for s in range(_RK4_SUBSTEPS):
        tau = np.full(m, s * sub)
        w_a = _lagrange(nodes_tau, nodes_w, tau)
        w_m = _lagrange(nodes_tau, nodes_w, tau + sub / 2)
        w_b = _lagrange(nodes_tau, nodes_w, tau + sub)
        k1 = _bortz_rate(phi, w_a)
        k2 = _bortz_rate(phi + hs / 2 * k1, w_m)
        k3 = _bortz_rate(phi + hs / 2 * k2, w_m)
        k4 = _bortz_rate(phi + hs * k3, w_b)
        phi = phi + hs / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    return phi


def cubic_rotation_vectors(time_s: ArrayLike, gyro_rps: ArrayLike) -> FloatArray:
    """Rotation vector of every sample interval, fourth order, causal; shape (N−1, 3).

    Implements: for the interval k−1 → k, Bortz's equation
    φ̇ = ω + ½ φ×ω + c(|φ|) φ×(φ×ω), φ(t_{k−1}) = 0, integrated with 4 RK4 sub-steps,
    ω(t) = the cubic through the samples k−3..k (at the start of the series the line
    through samples 0, 1 and the parabola through 0..2 — causal throughout). Exact for
    constant rates, and for rates that are cubic in time up to the RK4 error.

    Args:
        time_s: sample times (s), strictly increasing, shape (N,).
        gyro_rps: body rates at those times (rad/s), shape (N, 3).
    """
    w = _rates(gyro_rps)
    if w.ndim != 2:
        raise ValueError(f"gyro_rps: expected shape (N, 3), got {w.shape}")
    n = len(w)
    t = _check_times(time_s, n)
    if n < 2:
        return np.zeros((0, 3))
    phi = np.zeros((n - 1, 3))
    end = np.arange(1, n)  # interval k−1 → k, k = end
    for k_nodes in range(2, CUBIC_SAMPLES + 1):
        # Intervals ending at k use samples max(0, k−3)..k: 2, 3 nodes for the first two.
        sel = end >= k_nodes - 1 if k_nodes == CUBIC_SAMPLES else end == k_nodes - 1
        if np.any(sel):
            phi[sel] = _bortz_over_polynomial(t, w, end[sel], k_nodes)
    _check_step_angle(phi)
    return phi


def propagate_cubic(q_nb: ArrayLike, time_s: ArrayLike, gyro_rps: ArrayLike) -> FloatArray:
    """Propagate over the last interval of a short rate history, fourth order, causal.

    The live form of ``integrate_gyro(..., method="exact")``: keep the last four IMU
    samples; ``q_k = propagate_cubic(q_{k−1}, time_s[k−3:k+1], gyro_rps[k−3:k+1])``.

    Implements: q⁺ = q ⊗ Exp(φ), φ from :func:`cubic_rotation_vectors` for the interval
    between the last two samples.

    Args:
        q_nb: unit attitude at ``time_s[-2]``, shape (4,).
        time_s: the last 2–4 sample times (s), strictly increasing.
        gyro_rps: the rates at those times (rad/s), shape (len(time_s), 3).
    """
    q = quat.check_unit(q_nb)
    w = _rates(gyro_rps)
    if w.ndim != 2 or not 2 <= len(w) <= CUBIC_SAMPLES:
        raise ValueError(f"gyro_rps: expected 2 to {CUBIC_SAMPLES} samples of shape (3,), got {w.shape}")
    phi = cubic_rotation_vectors(time_s, w)[-1]
    return quat.normalize(quat.multiply(q, quat.exp(phi)))


def _cumulative_product(q0: FloatArray, steps: FloatArray) -> FloatArray:
    """q_k = q0 ⊗ d_1 ⊗ … ⊗ d_k for k = 0..M, as an (M+1, 4) array.

    A Hillis–Steele prefix scan (log₂ M vectorised levels); the product is associative,
    and partial products are combined left-before-right, so order is kept.
    """
    prefix = steps.copy()
    shift = 1
    while shift < len(prefix):
        prefix[shift:] = quat.multiply(prefix[:-shift], prefix[shift:])
        prefix /= np.linalg.norm(prefix, axis=-1, keepdims=True)
        shift *= 2
    out = np.empty((len(steps) + 1, 4))
    out[0] = q0
    if len(steps):
        out[1:] = quat.normalize(quat.multiply(q0, prefix))
    return out


def integrate_gyro(
    q0_nb: ArrayLike,
    time_s: ArrayLike,
    gyro_rps: ArrayLike,
    method: Method = "exact",
) -> FloatArray:
    """Attitude at every sample of a gyro series, starting from ``q0_nb`` at ``time_s[0]``.

    Methods (each step k−1 → k, Δt = t_k − t_{k−1}):
        ``"exact"``: :func:`cubic_rotation_vectors` (fourth order, causal);
        ``"coning"``: Exp((ω_{k−1} + ω_k)/2 Δt + Δt²/12 ω_{k−1} × ω_k);
        ``"midpoint"``: Exp((ω_{k−1} + ω_k)/2 Δt) — :func:`propagate_exact`;
        ``"seed"``: (I + Δt/2 Ω(ω_k)) then normalise — :func:`propagate_first_order` with the
        sample that has just arrived. Since (I + Δt/2 Ω(ω)) q = q ⊗ (1, ωΔt/2) and
        normalising commutes with the product, the seed's step is q ⊗ normalise(1, ωΔt/2).

    Args:
        q0_nb: unit attitude at ``time_s[0]``, shape (4,).
        time_s: strictly increasing sample times (s), shape (N,).
        gyro_rps: body rates (rad/s), shape (N, 3).
        method: one of ``"exact"``, ``"coning"``, ``"midpoint"``, ``"seed"``.

    Returns:
        ``q_nb`` at every sample, shape (N, 4); row 0 is ``q0_nb``.
    """
    if method not in METHODS:
        raise ValueError(f"method = {method!r}: choose one of {', '.join(METHODS)}")
    q0 = quat.normalize(quat.check_unit(q0_nb))
    if q0.shape != (4,):
        raise ValueError(f"q0_nb: expected one quaternion of shape (4,), got {q0.shape}")
    w = _rates(gyro_rps)
    if w.ndim != 2:
        raise ValueError(f"gyro_rps: expected shape (N, 3), got {w.shape}")
    t = _check_times(time_s, len(w))
    if len(w) == 0:
        raise ValueError("gyro_rps: empty series")
    dt = np.diff(t)[:, None]
    if method == "exact":
        steps = quat.exp(cubic_rotation_vectors(t, w))
    elif method == "seed":
        steps = quat.normalize(np.concatenate([np.ones_like(dt), w[1:] * dt / 2], axis=-1))
    else:
        rotvec = (w[:-1] + w[1:]) / 2 * dt
        if method == "coning":
            rotvec = rotvec + dt * dt / 12 * np.cross(w[:-1], w[1:])
        _check_step_angle(rotvec)
        steps = quat.exp(rotvec)
    return _cumulative_product(q0, steps)
