"""The rocket axis: a unit vector in the IMU's body frame pointing to the nose (docs/conventions.md).

One home for the six named axes and for reading an axis from a config, the command line or the
API: ``"+x"``, ``"-z"`` … (``"x"`` means ``"+x"``), or a 3-vector (normalised).
"""

from __future__ import annotations

import numpy as np

AXIS_NAMES = {
    "+x": (1.0, 0.0, 0.0),
    "-x": (-1.0, 0.0, 0.0),
    "+y": (0.0, 1.0, 0.0),
    "-y": (0.0, -1.0, 0.0),
    "+z": (0.0, 0.0, 1.0),
    "-z": (0.0, 0.0, -1.0),
}


def parse_axis(value: str | tuple[float, float, float] | np.ndarray, *, where: str = "axis") -> np.ndarray:
    """A rocket axis from ``"+x"``, ``"-z"``, ... or a 3-vector, as a unit vector in the body frame.

    Raises:
        ValueError: naming ``where``, the value and the allowed forms.
    """
    if isinstance(value, str):
        key = value.strip().lower()
        if key in ("x", "y", "z"):
            key = "+" + key
        if key not in AXIS_NAMES:
            raise ValueError(f"{where} = {value!r} is not one of {' '.join(AXIS_NAMES)} (or a 3-vector)")
        return np.array(AXIS_NAMES[key])
    arr = np.asarray(value, dtype=np.float64)
    if arr.shape != (3,) or not np.all(np.isfinite(arr)) or np.linalg.norm(arr) < 1e-9:
        raise ValueError(f"{where} = {value!r}: a vector axis must be 3 finite numbers, not all zero")
    return arr / np.linalg.norm(arr)


def axis_name(axis_b: np.ndarray) -> str:
    """``"+x"`` etc. for an axis along a body axis, else the vector as text."""
    for name, v in AXIS_NAMES.items():
        if np.allclose(axis_b, v, atol=1e-9):
            return name
    return "[" + ", ".join(f"{c:.4f}" for c in axis_b) + "]"
