"""The seed's point-mass rocket dynamics in the body frame.

The seed writes the rocket's acceleration as ``(thrust + "Coriolis" + gravity) / m(t)``.
Here it is with its frame and assumptions spelt out; it is a named model and a
diagnostic (the ``seed_accel_mps2`` telemetry), not the flight estimator's model.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

FloatArray = NDArray[np.float64]

"""g0 (m/s²), the conventional standard gravity."""


def _vec(value: ArrayLike, name: str) -> FloatArray:
    arr = np.asarray(value, dtype=np.float64)
    if arr.shape[-1:] != (3,):
        raise ValueError(f"{name}: expected shape (..., 3), got {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name}: contains NaN or inf")
    return arr


def baseline_body_acceleration(
    thrust_b_n: ArrayLike,
    mass_kg: ArrayLike,
    omega_b_rps: ArrayLike,
    v_b_mps: ArrayLike,
    gravity_b_mps2: ArrayLike,
) -> FloatArray:
    """Rate of change of the body-frame velocity components, the seed's body acceleration.

    Implements (the seed's "(thrust + Coriolis + gravity) / m(t)")::

        v̇_b = (T_b + F_cor + m g_b) / m,   F_cor = −m (ω_b × v_b)
            =  T_b / m  −  ω_b × v_b  +  g_b

    Frame and assumptions:
        - ``v_b`` is the velocity of the rocket relative to a non-rotating, flat Earth
          (local NED taken as inertial: Earth rate and curvature neglected), written in
          body axes: ``v_b = R(q_nb)ᵀ v_ned``. The result is ``d(v_b)/dt`` — the derivative
          of those components, not the inertial acceleration; the ``−ω × v`` term is the
          transport term of the rotating body axes, which the seed calls "Coriolis".
        - ``gravity_b_mps2`` is gravity as an acceleration in body axes,
          ``R(q_nb)ᵀ (0, 0, g)``; it is multiplied by m inside the bracket, so m cancels.
        - Point mass: no aerodynamic force (no drag, no lift), no jet damping or
          thrust from mass flow beyond ``T_b``, constant g.
        - The accelerometer would read the specific force ``T_b / m`` only (see
          :func:`baseline_specific_force`), never the ``−ω×v`` or gravity terms.

    Args:
        thrust_b_n: thrust vector in body axes (N), shape (..., 3).
        mass_kg: current mass m(t) (kg), > 0, scalar or shape (...).
        omega_b_rps: body angular rate ω_b (rad/s), shape (..., 3).
        v_b_mps: velocity in body axes (m/s), shape (..., 3).
        gravity_b_mps2: gravity in body axes (m/s²), shape (..., 3).

    Returns:
        ``d(v_b)/dt`` (m/s²), shape (..., 3) (``(3,)`` for single vectors).

    Raises:
        ValueError: non-finite input, wrong shape, or mass <= 0.
    """
    thrust = _vec(thrust_b_n, "thrust_b_n")
    omega = _vec(omega_b_rps, "omega_b_rps")
    v = _vec(v_b_mps, "v_b_mps")
    g = _vec(gravity_b_mps2, "gravity_b_mps2")
    m = np.asarray(mass_kg, dtype=np.float64)
    if not np.all(np.isfinite(m)) or np.any(m <= 0):
        raise ValueError(f"mass_kg: must be finite and > 0, got {mass_kg!r}")
    m = m[..., None]
    coriolis_n = -m * np.cross(omega, v)
    return (thrust + coriolis_n + m * g) / m


def baseline_specific_force(thrust_b_n: ArrayLike, mass_kg: ArrayLike) -> FloatArray:
    """What an ideal accelerometer reads under the seed's model: ``f_b = T_b / m`` (m/s²).

    Implements: f = a_inertial − g = T/m for a drag-free point mass (the gravity and
    transport terms of :func:`baseline_body_acceleration` are not sensed).
    """
    thrust = _vec(thrust_b_n, "thrust_b_n")
    m = np.asarray(mass_kg, dtype=np.float64)
    if not np.all(np.isfinite(m)) or np.any(m <= 0):
        raise ValueError(f"mass_kg: must be finite and > 0, got {mass_kg!r}")
    return thrust / m[..., None]
