"""One GNSS fix as the fusion takes it (estimator/eskf/fuse_gps.py, gps_lag.py)."""

from __future__ import annotations

from typing import NamedTuple

import numpy as np


class GpsFix(NamedTuple):
    """One fix as the fusion takes it: converted to NED from the pad, with its 1σ."""

    pos_ned_m: np.ndarray
    """(3,) position from the pad (m)."""
    vel_ned_mps: np.ndarray
    """(3,) receiver velocity (m/s); NaN when it sends none."""
    sigma_h_m: float
    sigma_v_m: float
    sigma_vel_mps: float
    horizontal_only: bool
    """A 2-D fix (no altitude): only the N/E position and velocity are fused."""
    vel_derived_ne_mps: np.ndarray
    """(2,) N/E velocity from consecutive fixes when the receiver sends none (NaN when none):
    used for the heading reset and fused as the N/E velocity."""
    sigma_vel_derived_mps: float
    vel_derived_age_s: float
    """… valid this long before the fix."""
