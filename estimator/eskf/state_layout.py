"""Where each quantity lives in the filter's state vectors: named slices, no magic indices.

Two vectors (Solà, "Quaternion kinematics for the error-state Kalman filter", §5):

- the **nominal state** ``x`` (length :data:`NX`): attitude quaternion ``q_nb``, velocity
  and position in local NED from the pad, gyro bias, accelerometer bias, the roll-axis gyro
  scale factor, the barometer's altitude bias and its scale error, the Earth's magnetic field in
  NED and the magnetometer's hard iron;
- the **error state** ``δx`` (length :data:`NE`, the covariance ``P`` is ``NE × NE``): the same
  quantities, with the attitude error a 3-vector ``δθ`` in the *navigation* frame,
  ``q_true = Exp(δθ) ⊗ q_nb`` (a global error: its dynamics do not contain the 1000 °/s roll rate).

Each block has an integer start (``*_I``, for the numba kernels) and a slice (for Python).
"""

from __future__ import annotations

# --- nominal state x -------------------------------------------------------------------------
Q_I = 0
"""q_nb (w, x, y, z), body → NED."""
V_I = 4
"""v_ned (m/s)."""
P_I = 7
"""p_ned from the pad (m)."""
BG_I = 10
"""gyro bias, body (rad/s): ω_m = ω + b_g."""
BA_I = 13
"""accelerometer bias, body (m/s²): f_m = f + b_a."""
SG_I = 16
"""roll-axis gyro scale factor s (dimensionless): ω_m·a = (1 + s) ω·a."""
BB_I = 17
"""barometric altitude bias (m): h_baro = (1 + k_baro)(−p_d) + b_baro."""
KB_I = 18
"""barometric altitude scale error k_baro (dimensionless): the ISA's error on a day that is not the
ISA's (±30 K is ±10 %), learnt against GPS height and the inertial solution."""
MN_I = 19
"""the Earth's magnetic field in NED (gauss): m_b = Rᵀ m_n + h_mag (estimator/eskf/fuse_mag.py)."""
MB_I = 22
"""the magnetometer's hard iron, body (gauss): the board's own field, fixed in the body."""
NX = 25

Q = slice(Q_I, Q_I + 4)
V = slice(V_I, V_I + 3)
POS = slice(P_I, P_I + 3)
BG = slice(BG_I, BG_I + 3)
BA = slice(BA_I, BA_I + 3)
SG = SG_I
BB = BB_I
KB = KB_I
MN = slice(MN_I, MN_I + 3)
MB = slice(MB_I, MB_I + 3)

# --- error state δx (and the rows/columns of P) ----------------------------------------------
DTHETA_I = 0
"""δθ, attitude error in NED (rad)."""
DV_I = 3
DP_I = 6
DBG_I = 9
DBA_I = 12
DSG_I = 15
DBB_I = 16
DKB_I = 17
DMN_I = 18
DMB_I = 21
NE = 24

DTHETA = slice(DTHETA_I, DTHETA_I + 3)
DV = slice(DV_I, DV_I + 3)
DP = slice(DP_I, DP_I + 3)
DBG = slice(DBG_I, DBG_I + 3)
DBA = slice(DBA_I, DBA_I + 3)
DSG = DSG_I
DBB = DBB_I
DKB = DKB_I
DMN = slice(DMN_I, DMN_I + 3)
DMB = slice(DMB_I, DMB_I + 3)

ERROR_NAMES: tuple[str, ...] = (
    "dtheta_n",
    "dtheta_e",
    "dtheta_d",
    "dv_n",
    "dv_e",
    "dv_d",
    "dp_n",
    "dp_e",
    "dp_d",
    "dbg_x",
    "dbg_y",
    "dbg_z",
    "dba_x",
    "dba_y",
    "dba_z",
    "dscale_roll",
    "dbaro_bias",
    "dbaro_scale",
    "dmag_n",
    "dmag_e",
    "dmag_d",
    "dhard_iron_x",
    "dhard_iron_y",
    "dhard_iron_z",
)
"""A name for each row of the covariance, for messages and plots."""
assert len(ERROR_NAMES) == NE
