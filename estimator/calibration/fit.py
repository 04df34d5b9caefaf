"""Accelerometer and gyro calibration from static poses (the seed's six-position method and least squares).

Model (the seed's, in SI, :mod:`estimator.calibration.sensor_models`)::

    a_m = G a + b        accelerometer, a = true specific force (|a| = g when static)
    ω_m = ω + b_g        gyro

A static pose gives one mean reading ``a_m,k = g G u_k + b`` with ``u_k`` the unit "up"
vector in body axes.

Six-position (the seed): each body axis up and then down, so ``u = ±e_i`` are known:
``b = (a_up + a_down)/2`` and ``G e_i = (a_up − a_down)/(2g)`` — G's i-th column, in g.

Least squares (any N static poses, unknown orientations): find G, b with
``|G⁻¹(a_m,k − b)| = g`` for all k. What is observable: with the orientations unknown,
G can only be found up to a rotation on the right — G and G·Q (Q a rotation) fit the
same readings, the Q being absorbed into the unknown poses. Only G Gᵀ (6 numbers) and
b (3) are observable, so the full fit needs N >= 9 well-spread poses (nine work when
they are the six axis poses plus three 45° "edge" poses; 12 or more, spread over the
sphere, are safer: nine badly placed poses leave G poorly determined). The rotation gauge
is fixed by a convention, named in the result:

- ``gauge="symmetric"`` (default): G symmetric positive-definite — the symmetric factor
  S of G's polar decomposition G = S·U (S = (G Gᵀ)^½); the body axes are defined as
  those in which the misalignment has no rotational part.
- ``gauge="triangular"``: G lower-triangular with a positive diagonal — the
  accelerometer's x sensing axis defines body x and its x–y sensing plane the body x–y
  plane (row i of G is sensing axis i).

With 6 <= N < 9 poses only a diagonal G (three scale factors, no misalignment) and b are
fitted (``gauge="diagonal"``); say so rather than pretend.

Local gravity enters every scale factor: the default is standard gravity 9.80665 m/s²;
local g differs by up to ±0.3 %, so pass ``gravity_mps2`` for sub-percent scale factors.
"""

from __future__ import annotations

import json
import math
import os
from collections.abc import Mapping
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any, Literal

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.optimize import least_squares

from estimator.calibration.sensor_models import check_scale_matrix, correct_accel, correct_gyro
from estimator.math.constants import STANDARD_GRAVITY_MPS2
from estimator.samples import ImuSample, SensorLog

FloatArray = NDArray[np.float64]

Gauge = Literal["symmetric", "triangular", "diagonal", "six-position"]
MODEL = "a_m = G a + b; w_m = w + b_g"
"""The ``model`` string of cal.json (docs/contracts.md)."""

POSES: tuple[str, ...] = ("+x", "-x", "+y", "-y", "+z", "-z")
"""Six-position pose names: the body axis pointing up."""

FULL_FIT_MIN_POSES = 9
MIN_POSES = 6


def _finite(value: ArrayLike, name: str, shape: tuple[int, ...] | None = None) -> FloatArray:
    arr = np.asarray(value, dtype=np.float64)
    if shape is not None and arr.shape != shape:
        raise ValueError(f"{name}: expected shape {shape}, got {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name}: contains NaN or inf")
    return arr


def _check_gravity(gravity_mps2: float) -> None:
    if not math.isfinite(gravity_mps2) or not 9.7 < gravity_mps2 < 9.9:
        raise ValueError(f"gravity_mps2 = {gravity_mps2!r}: expected local gravity in (9.7, 9.9) m/s²")


def pose_residuals_mg(
    means_mps2: ArrayLike, g_matrix: ArrayLike, bias_mps2: ArrayLike, gravity_mps2: float
) -> FloatArray:
    """Per-pose residual of the norm constraint, milli-g: ``(|G⁻¹(a_m − b)| − g) / g · 1000``."""
    corrected = correct_accel(means_mps2, g_matrix, bias_mps2)
    return (np.linalg.norm(corrected, axis=-1) - gravity_mps2) / gravity_mps2 * 1000.0


@dataclass(frozen=True, slots=True, eq=False)
class AccelCalibration:
    """An accelerometer calibration ``a_m = G a + b`` and how it was found."""

    g_matrix: FloatArray
    """G (3×3, dimensionless), as in the model — not its inverse."""
    bias_mps2: FloatArray
    """b (m/s², shape (3,))."""
    method: str
    """``"six-position"`` or ``"least-squares"``."""
    gauge: str
    """How the unobservable rotation of G is fixed (see the module docstring)."""
    gravity_mps2: float
    """Local gravity used (m/s²)."""
    residuals_mg: FloatArray = field(default_factory=lambda: np.zeros(0))
    """Per-pose norm residuals (mg), in the order of the poses given."""

    @property
    def rms_residual_mg(self) -> float:
        """RMS of the pose residuals (mg); NaN without residuals."""
        r = self.residuals_mg
        return float(np.sqrt(np.mean(r * r))) if len(r) else math.nan

    def correct(self, accel_measured_mps2: ArrayLike) -> FloatArray:
        """a = G⁻¹ (a_m − b) for (3,) or (N, 3) readings."""
        return correct_accel(accel_measured_mps2, self.g_matrix, self.bias_mps2)


def six_position_calibration(
    means_mps2: Mapping[str, ArrayLike], *, gravity_mps2: float = STANDARD_GRAVITY_MPS2
) -> AccelCalibration:
    """The seed's six-position calibration from the static mean of each pose.

    Implements, for each body axis i with readings a_up (axis i up) and a_down (axis i down)::

        G e_i = (a_up − a_down) / (2 g)       column i of G, in g
        b_i   = (a_up + a_down) / 2           one estimate of b per axis pair

    and b = the mean of the three pair estimates (each pair alone already gives all three
    components of b; the seed's per-axis b_i is the i-th component of the i-th pair's).

    Args:
        means_mps2: mean accelerometer reading (m/s², (3,)) of each pose, keyed
            ``"+x"`` (x up), ``"-x"`` (x down), ``"+y"``, ``"-y"``, ``"+z"``, ``"-z"``.
        gravity_mps2: local gravity (m/s²).

    Raises:
        ValueError: a pose missing or unknown, a non-finite mean, or a G that is singular.
    """
    _check_gravity(gravity_mps2)
    missing = [p for p in POSES if p not in means_mps2]
    unknown = [p for p in means_mps2 if p not in POSES]
    if missing or unknown:
        raise ValueError(
            f"six-position calibration needs the poses {', '.join(POSES)}"
            + (f"; missing {', '.join(missing)}" if missing else "")
            + (f"; unknown {', '.join(map(str, unknown))}" if unknown else "")
        )
    means = {p: _finite(means_mps2[p], f"pose {p}", (3,)) for p in POSES}
    columns = []
    pair_bias = []
    for axis in "xyz":
        up, down = means[f"+{axis}"], means[f"-{axis}"]
        columns.append((up - down) / (2 * gravity_mps2))
        pair_bias.append((up + down) / 2)
    g_matrix = check_scale_matrix(np.column_stack(columns))
    bias = np.mean(pair_bias, axis=0)
    stacked = np.stack([means[p] for p in POSES])
    return AccelCalibration(
        g_matrix=g_matrix,
        bias_mps2=bias,
        method="six-position",
        gauge="six-position",
        gravity_mps2=gravity_mps2,
        residuals_mg=pose_residuals_mg(stacked, g_matrix, bias, gravity_mps2),
    )


_TRI_INDEX = ((1, 0), (2, 0), (2, 1))
_SYM_INDEX = ((0, 1), (0, 2), (1, 2))


def _m_from_params(params: FloatArray, gauge: str) -> FloatArray:
    m = np.diag(params[:3])
    if gauge == "symmetric":
        for value, (i, j) in zip(params[3:6], _SYM_INDEX, strict=True):
            m[i, j] = m[j, i] = value
    elif gauge == "triangular":
        for value, (i, j) in zip(params[3:6], _TRI_INDEX, strict=True):
            m[i, j] = value
    return m


def fit_accel_calibration(
    means_mps2: ArrayLike,
    *,
    gravity_mps2: float = STANDARD_GRAVITY_MPS2,
    gauge: Literal["symmetric", "triangular"] = "symmetric",
) -> AccelCalibration:
    """Least-squares calibration from N >= 6 static poses of unknown orientation.

    Implements: minimise Σ_k (|M (a_m,k − b)| − g)² over b and M = G⁻¹ (Gauss–Newton /
    Levenberg–Marquardt, scipy ``least_squares(method="lm")``), with M symmetric or lower
    triangular (the gauge, see the module docstring) for N >= 9, diagonal for N < 9.
    Residuals are reported per pose in mg.

    Args:
        means_mps2: static mean readings (m/s²), shape (N, 3), one per pose.
        gravity_mps2: local gravity (m/s²).
        gauge: ``"symmetric"`` or ``"triangular"`` (used when N >= 9).

    Raises:
        ValueError: fewer than 6 poses, non-finite input, readings far from 1 g (wrong
            units?), or poses too alike to determine the unknowns.
    """
    _check_gravity(gravity_mps2)
    if gauge not in ("symmetric", "triangular"):
        raise ValueError(f"gauge = {gauge!r}: choose 'symmetric' or 'triangular'")
    a = _finite(means_mps2, "means_mps2")
    if a.ndim != 2 or a.shape[1] != 3:
        raise ValueError(f"means_mps2: expected shape (N, 3), got {a.shape}")
    n = len(a)
    if n < MIN_POSES:
        raise ValueError(f"least-squares calibration needs >= {MIN_POSES} static poses, got {n}")
    norms = np.linalg.norm(a, axis=1)
    if np.any(np.abs(norms / gravity_mps2 - 1) > 0.2):
        k = int(np.argmax(np.abs(norms / gravity_mps2 - 1)))
        raise ValueError(
            f"pose {k}: |a| = {norms[k]:.4g}, not within 20 % of g = {gravity_mps2} m/s² "
            "(readings must be static and in m/s²)"
        )
    used_gauge = gauge if n >= FULL_FIT_MIN_POSES else "diagonal"
    n_m = 6 if used_gauge != "diagonal" else 3

    def residuals(p: FloatArray) -> FloatArray:
        m = _m_from_params(p[3:], used_gauge)
        return np.linalg.norm((a - p[:3]) @ m.T, axis=1) - gravity_mps2

    p0 = np.zeros(3 + n_m)
    p0[3:6] = gravity_mps2 / float(np.median(norms))
    sol = least_squares(residuals, p0, method="lm", xtol=1e-15, ftol=1e-15, gtol=1e-15, max_nfev=2000)
    sv = np.linalg.svd(sol.jac, compute_uv=False)
    if sv[-1] <= 1e-9 * sv[0]:
        raise ValueError(
            f"the {n} poses are too alike to determine G and b ({used_gauge} gauge); "
            "use well-spread orientations (each axis up and down at least)"
        )
    m = _m_from_params(sol.x[3:], used_gauge)
    # M and D·M (D = diag(±1)) fit equally: choose the branch with a positive diagonal
    # (symmetric: positive-definite).
    if used_gauge == "symmetric":
        w, v = np.linalg.eigh(m)
        m = (v * np.abs(w)) @ v.T
    else:
        m = np.diag(np.sign(np.diag(m))) @ m
    g_matrix = check_scale_matrix(np.linalg.inv(m))
    if used_gauge == "symmetric":
        g_matrix = (g_matrix + g_matrix.T) / 2
    elif used_gauge == "triangular":
        g_matrix = np.tril(g_matrix)
    else:
        g_matrix = np.diag(np.diag(g_matrix))
    bias = sol.x[:3].copy()
    return AccelCalibration(
        g_matrix=g_matrix,
        bias_mps2=bias,
        method="least-squares",
        gauge=used_gauge,
        gravity_mps2=gravity_mps2,
        residuals_mg=pose_residuals_mg(a, g_matrix, bias, gravity_mps2),
    )


def gyro_bias_from_static(gyro_rps: ArrayLike) -> FloatArray:
    """Gyro bias from a still interval: b_g = mean(ω_m) (rad/s, shape (3,)).

    Implements: ω_m = ω + b_g with ω = 0 when still (Earth rate, ≤ 7.3e-5 rad/s, is
    left in the bias — below consumer-gyro noise).
    """
    w = _finite(gyro_rps, "gyro_rps")
    if w.ndim != 2 or w.shape[1] != 3 or len(w) == 0:
        raise ValueError(f"gyro_rps: expected shape (N, 3) with N >= 1, got {w.shape}")
    return w.mean(axis=0)


@dataclass(frozen=True, slots=True, eq=False)
class Calibration:
    """An IMU calibration, as cal.json stores it: ``a_m = G a + b; w_m = w + b_g``."""

    accel: AccelCalibration
    gyro_bias_rps: FloatArray = field(default_factory=lambda: np.zeros(3))
    """b_g (rad/s, shape (3,))."""
    extra: Mapping[str, Any] = field(default_factory=dict)
    """Further cal.json keys (provenance, per-pose tables), kept as given."""

    @staticmethod
    def identity(*, gravity_mps2: float = STANDARD_GRAVITY_MPS2) -> Calibration:
        """A perfect IMU: G = I, b = 0, b_g = 0."""
        return Calibration(AccelCalibration(np.eye(3), np.zeros(3), "identity", "none", gravity_mps2))

    def correct_accel(self, accel_measured_mps2: ArrayLike) -> FloatArray:
        """a = G⁻¹ (a_m − b)."""
        return self.accel.correct(accel_measured_mps2)

    def correct_gyro(self, gyro_measured_rps: ArrayLike) -> FloatArray:
        """ω = ω_m − b_g."""
        return correct_gyro(gyro_measured_rps, self.gyro_bias_rps)

    def correct_imu(
        self, accel_measured_mps2: ArrayLike, gyro_measured_rps: ArrayLike
    ) -> tuple[FloatArray, FloatArray]:
        """The one IMU correction, live and headless: a = G⁻¹ (a_m − b), ω = ω_m − b_g.

        ``(3,)`` readings or ``(N, 3)`` series; a reading gives the same bits alone as in a
        series (:func:`~estimator.calibration.sensor_models.solve_3x3_rows`), so the live
        estimate of a flight is corrected exactly as its headless estimate.
        """
        return self.correct_accel(accel_measured_mps2), self.correct_gyro(gyro_measured_rps)

    def correct_sample(self, sample: Any) -> Any:
        """One sample as the live estimator gets it: an :class:`ImuSample` corrected (:meth:`correct_imu`),
        any other sample unchanged."""
        if not isinstance(sample, ImuSample):
            return sample
        accel, gyro = self.correct_imu(sample.accel_mps2, sample.gyro_rps)
        return replace(sample, accel_mps2=accel, gyro_rps=gyro)

    def apply_to(self, log: SensorLog) -> SensorLog:
        """The flight's IMU samples corrected by :meth:`correct_imu` (the rest as is): the headless path."""
        if len(log.imu_time_s) == 0:
            return log
        accel, gyro = self.correct_imu(log.accel_mps2, log.gyro_rps)
        return replace(log, accel_mps2=accel, gyro_rps=gyro)

    def save(
        self, path: Path, *, source: str | None = None, session: Mapping[str, Any] | None = None
    ) -> Path:
        """Write cal.json atomically (a temporary file renamed over ``path``): the one writer.

        Args:
            path: the file to write (its folder must exist).
            source: where the calibration came from (a recording's name, "live session").
            session: the solve's poses and method (:meth:`SessionResult.cal_json_session
                <estimator.calibration.session.SessionResult.cal_json_session>`).

        Raises:
            ValueError: a value JSON cannot hold (NaN); OSError from the file system.
        """
        data = self.to_dict()
        if source is not None:
            data["source"] = source
        if session is not None:
            data["session"] = dict(session)
        text = json.dumps(data, indent=2, allow_nan=False) + "\n"
        path = Path(path)
        tmp = path.with_name(path.name + ".tmp")
        tmp.write_text(text)
        os.replace(tmp, path)
        return path

    def to_dict(self) -> dict[str, Any]:
        """The cal.json object (docs/contracts.md): SI units, G and b as in the model."""
        out: dict[str, Any] = {
            "model": MODEL,
            "accel": {
                "G": self.accel.g_matrix.tolist(),
                "bias_mps2": self.accel.bias_mps2.tolist(),
                "method": self.accel.method,
                "gauge": self.accel.gauge,
                "gravity_mps2": self.accel.gravity_mps2,
                "residuals_mg": self.accel.residuals_mg.tolist(),
            },
            "gyro": {"bias_rps": self.gyro_bias_rps.tolist()},
        }
        for key, value in self.extra.items():
            out.setdefault(key, value)
        return out

    @staticmethod
    def read_json(path: str | os.PathLike[str]) -> dict:
        """Read cal.json at ``path`` and check it (:meth:`from_dict`); the JSON object as read.

        Raises:
            OSError: it cannot be read. ValueError: not JSON, or not a calibration (naming the file).
        """
        try:
            data = json.loads(Path(path).read_text())
        except json.JSONDecodeError as exc:
            raise ValueError(f"{path}: not JSON ({exc})") from None
        except UnicodeDecodeError:
            raise ValueError(f"{path}: not a text file") from None
        Calibration.from_dict(data, source=str(path))
        return data

    @staticmethod
    def from_dict(data: Mapping[str, Any], *, source: str = "cal.json") -> Calibration:
        """Read the cal.json object; ValueError naming ``source`` and the key on bad input."""
        if not isinstance(data, Mapping):
            raise ValueError(f"{source}: expected a JSON object, got {type(data).__name__}")
        if data.get("model") != MODEL:
            raise ValueError(f"{source}: model must be {MODEL!r}, got {data.get('model')!r}")
        accel = data.get("accel")
        gyro = data.get("gyro")
        if not isinstance(accel, Mapping) or not isinstance(gyro, Mapping):
            raise ValueError(f"{source}: needs objects 'accel' (G, bias_mps2) and 'gyro' (bias_rps)")

        def array(obj: Mapping[str, Any], key: str, where: str, shape: tuple[int, ...]) -> FloatArray:
            if key not in obj:
                raise ValueError(f"{source}: {where}.{key} is missing")
            try:
                arr = np.asarray(obj[key], dtype=np.float64)
            except (TypeError, ValueError):
                raise ValueError(f"{source}: {where}.{key} must be numbers of shape {shape}") from None
            if arr.shape != shape or not np.all(np.isfinite(arr)):
                raise ValueError(f"{source}: {where}.{key} must be finite numbers of shape {shape}")
            return arr

        g_matrix = array(accel, "G", "accel", (3, 3))
        try:
            check_scale_matrix(g_matrix)
        except ValueError as exc:
            raise ValueError(f"{source}: accel.{exc}") from None
        bias = array(accel, "bias_mps2", "accel", (3,))
        gyro_bias = array(gyro, "bias_rps", "gyro", (3,))
        try:
            residuals = np.asarray(accel.get("residuals_mg", []), dtype=np.float64).reshape(-1)
            gravity = float(accel.get("gravity_mps2", STANDARD_GRAVITY_MPS2))
        except (TypeError, ValueError):
            raise ValueError(f"{source}: accel.residuals_mg and accel.gravity_mps2 must be numbers") from None
        try:
            _check_gravity(gravity)
        except ValueError as exc:
            raise ValueError(f"{source}: accel.{exc}") from None
        extra = {k: v for k, v in data.items() if k not in ("model", "accel", "gyro")}
        return Calibration(
            accel=AccelCalibration(
                g_matrix=g_matrix,
                bias_mps2=bias,
                method=str(accel.get("method", "unknown")),
                gauge=str(accel.get("gauge", "unknown")),
                gravity_mps2=gravity,
                residuals_mg=residuals,
            ),
            gyro_bias_rps=gyro_bias,
            extra=extra,
        )
