"""The filter's whole state as one object the numba kernels take: :class:`FilterState`.

A named tuple of arrays (numba takes it as one argument and lets a kernel write into its arrays in
place): the nominal state ``x`` and its error covariance ``P`` (:mod:`estimator.eskf.state_layout`),
the memory record (:mod:`estimator.eskf.memory`), the history ring (:mod:`estimator.eskf.history`),
the params record (:meth:`FilterParams.to_record`), the rocket axis, the launch azimuth and the
scratch the kernels use instead of allocating per sample.

:func:`new_filter_state` is the one place a filter is set up: the live
:class:`~estimator.filter.Estimator` and the headless :func:`~estimator.run.run` both start from it.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from estimator.config import EstimatorConfig
from estimator.eskf.history import new_history
from estimator.eskf.memory import new_memory
from estimator.eskf.params import FilterParams
from estimator.eskf.state_layout import NE, NX, Q_I
from estimator.math.constants import STANDARD_GRAVITY_MPS2


class FilterState(NamedTuple):
    """What the filter carries from one sample to the next (every array is changed in place)."""

    x: np.ndarray
    """(NX,) nominal state: q_nb, v_ned, p_ned, b_g, b_a, s, b_baro, k_baro."""
    P: np.ndarray
    """(NE, NE) covariance of the error state δx."""
    mem: np.ndarray
    """One-row memory record: the previous sample, pad means, origin, phases, events, counters."""
    hist: np.ndarray
    """(HISTORY_LEN, HISTORY_COLS) ring of past (t, p, v) for delayed measurements."""
    prm: np.ndarray
    """One-row params record (FilterParams.to_record())."""
    axis_b: np.ndarray
    """(3,) rocket axis, unit, body; zeros until detected on the pad."""
    azimuth_rad: float
    """Launch azimuth (rad from north towards east); NaN = unknown."""
    ws_m: np.ndarray
    """Scratch: four 3×3 matrices (:func:`workspace`)."""
    ws_v: np.ndarray
    """Scratch: 18 4-vectors (rows 0-11 predict_kernel, 12-17 imu_step)."""


def workspace() -> tuple[np.ndarray, np.ndarray]:
    """Scratch: four 3×3 matrices, 18 4-vectors (rows 0-11 for predict_kernel, 12-17 for imu_step)."""
    return np.empty((4, 3, 3)), np.empty((18, 4))


def _filter_state(params: FilterParams, axis_b: np.ndarray, azimuth_rad: float) -> FilterState:
    x = np.zeros(NX)
    x[Q_I] = 1.0
    ws_m, ws_v = workspace()
    return FilterState(
        x=x,
        P=np.eye(NE),
        mem=new_memory(),
        hist=new_history(),
        prm=params.to_record(),
        axis_b=np.ascontiguousarray(axis_b, dtype=np.float64).copy(),
        azimuth_rad=float(azimuth_rad),
        ws_m=ws_m,
        ws_v=ws_v,
    )


def new_filter_state(config: EstimatorConfig) -> FilterState:
    """A filter before its first sample, as ``config`` sets it up (the params the kernels run with,
    the configured axis or zeros = detect, the launch azimuth or NaN)."""
    return _filter_state(config.kernel_params(), config.axis_b(), config.azimuth_rad())


def filter_state_around(
    x: np.ndarray,
    P: np.ndarray,
    params: FilterParams,
    *,
    axis_b: np.ndarray | None = None,
    g0: float = STANDARD_GRAVITY_MPS2,
) -> FilterState:
    """A state holding copies of ``x``, ``P`` with a fresh memory (gravity ``g0``), for the pure forms
    of the kernels (``predict``, ``fuse_gps`` …). ``axis_b`` defaults to +x.

    Raises:
        ValueError: ``x`` is not (NX,) or ``P`` not (NE, NE).
    """
    x = np.array(x, dtype=np.float64)
    P = np.array(P, dtype=np.float64)
    if x.shape != (NX,) or P.shape != (NE, NE):
        raise ValueError(f"x must be ({NX},) and P ({NE}, {NE}); got {x.shape} and {P.shape}")
    axis = np.array([1.0, 0.0, 0.0]) if axis_b is None else np.asarray(axis_b, dtype=np.float64)
    state = _filter_state(params, axis, math.nan)._replace(x=x, P=P)
    state.mem[0]["g0"] = g0
    return state
