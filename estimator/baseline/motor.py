"""Rocket motor models: the seed's piecewise thrust and linear mass, and RASP ``.eng`` curves.

Times are seconds from motor ignition (``t_s = 0`` at ignition); thrust in newtons,
mass in kilograms. Every ``thrust_n``/``mass_kg`` accepts a scalar (returns a float)
or an array (returns an array of the same shape). No file I/O here: :func:`parse_eng`
takes the file's text; callers read the file.

RASP format (as used by wRASP, OpenRocket, RocketPy, ThrustCurve.org)::

    ; comment lines start with a semicolon
    NAME DIAMETER_MM LENGTH_MM DELAYS PROPELLANT_MASS_KG TOTAL_MASS_KG MAKER
    t0 F0
    t1 F1
    ...
    tK 0.0

The curve implicitly starts at ``(0 s, 0 N)`` and ends at the last point (normally
zero thrust); thrust is linear between points.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

FloatArray = NDArray[np.float64]

_IMPULSE_CLASSES = "ABCDEFGHIJKLMNOPQRSTUVWXYZ"


def _time_input(t_s: ArrayLike) -> tuple[FloatArray, bool]:
    t = np.asarray(t_s, dtype=np.float64)
    if not np.all(np.isfinite(t)):
        raise ValueError("t_s: time contains NaN or inf")
    return t, t.ndim == 0


def _out(values: FloatArray, scalar: bool) -> float | FloatArray:
    return float(values) if scalar else values


def _finite_positive(name: str, value: float, *, allow_zero: bool = False) -> None:
    if not math.isfinite(value) or value < 0 or (value == 0 and not allow_zero):
        allowed = ">= 0" if allow_zero else "> 0"
        raise ValueError(f"{name} = {value!r}: must be finite and {allowed}")


def impulse_class(total_impulse_ns: float) -> str:
    """NAR/TRA motor class letter of a total impulse.

    Implements: class A is (1.25, 2.5] N·s and every next letter doubles the range:
    letter index n = ceil(log2(I / 1.25)), A = 1 (so K is (1280, 2560] N·s).
    Impulses of 1.25 N·s or less return ``"1/2A"`` and below.
    """
    if not math.isfinite(total_impulse_ns) or total_impulse_ns <= 0:
        raise ValueError(f"total_impulse_ns = {total_impulse_ns!r}: must be finite and > 0")
    n = math.ceil(math.log2(total_impulse_ns / 1.25) - 1e-12)
    if n <= 0:
        return f"1/{2 ** (1 - n)}A"
    if n > len(_IMPULSE_CLASSES):
        raise ValueError(f"total_impulse_ns = {total_impulse_ns:g}: beyond class Z")
    return _IMPULSE_CLASSES[n - 1]


@dataclass(frozen=True, slots=True)
class PiecewiseThrustCurve:
    """The seed's piecewise thrust F(t): linear ramp, constant hold, linear decay.

    Implements (the seed's model, with f = ``peak_thrust_n``, t1 = ``ramp_end_s``,
    t2 = ``hold_end_s``, m = ``decay_n_per_s``)::

        F(t) = 0                     t < 0
        F(t) = f · t / t1            0 <= t < t1     (ramp 0 -> f)
        F(t) = f                     t1 <= t < t2    (hold)
        F(t) = max(0, f - m·(t - t2)) t >= t2        (decay, never below zero)

    The seed writes the decay as ``f − m·t``. Read literally (absolute t) that drops by
    m·t2 at t2 — a discontinuity no motor has — so the decay clock is taken to start at
    t2, which makes F continuous; with ``t2 = 0`` both readings coincide. ``burnout_s``
    is where the decay reaches zero: ``t2 + f/m``.
    """

    peak_thrust_n: float
    """f: thrust during the hold (N), > 0."""
    ramp_end_s: float
    """t1: end of the linear ramp from 0 N (s), >= 0 (0 = thrust starts at f)."""
    hold_end_s: float
    """t2: end of the constant-thrust hold (s), >= t1."""
    decay_n_per_s: float
    """m: slope of the decay after t2 (N/s), > 0."""

    def __post_init__(self) -> None:
        _finite_positive("PiecewiseThrustCurve.peak_thrust_n", self.peak_thrust_n)
        _finite_positive("PiecewiseThrustCurve.ramp_end_s", self.ramp_end_s, allow_zero=True)
        _finite_positive("PiecewiseThrustCurve.hold_end_s", self.hold_end_s, allow_zero=True)
        _finite_positive("PiecewiseThrustCurve.decay_n_per_s", self.decay_n_per_s)
        if self.hold_end_s < self.ramp_end_s:
            raise ValueError(
                f"PiecewiseThrustCurve: hold_end_s = {self.hold_end_s} must be >= "
                f"ramp_end_s = {self.ramp_end_s}"
            )

    @property
    def burnout_s(self) -> float:
        """Time the thrust reaches zero (s): t2 + f/m."""
        return self.hold_end_s + self.peak_thrust_n / self.decay_n_per_s

    @property
    def total_impulse_ns(self) -> float:
        """∫F dt (N·s) in closed form: f·t1/2 + f·(t2 − t1) + f²/(2m)."""
        f, t1, t2, m = self.peak_thrust_n, self.ramp_end_s, self.hold_end_s, self.decay_n_per_s
        return f * t1 / 2 + f * (t2 - t1) + f * f / (2 * m)

    def thrust_n(self, t_s: ArrayLike) -> float | FloatArray:
        """Thrust F(t) (N) at ``t_s`` seconds after ignition (see the class docstring)."""
        t, scalar = _time_input(t_s)
        f, t1, t2, m = self.peak_thrust_n, self.ramp_end_s, self.hold_end_s, self.decay_n_per_s
        ramp = f * (np.clip(t, 0.0, t1) / t1) if t1 > 0 else np.full_like(t, f)
        decay = np.maximum(0.0, f - m * (t - t2))
        out = np.where(t < 0, 0.0, np.where(t < t1, ramp, np.where(t < t2, f, decay)))
        return _out(out, scalar)


@dataclass(frozen=True, slots=True)
class LinearMass:
    """The seed's linear mass m(t): from M at ignition to m0 at t3, constant outside.

    Implements::

        m(t) = M                         t < 0
        m(t) = M − (M − m0) · t / t3     0 <= t < t3
        m(t) = m0                        t >= t3
    """

    initial_kg: float
    """M: lift-off mass with full propellant (kg), > 0."""
    final_kg: float
    """m0: mass after burnout (kg), 0 < m0 <= M."""
    burnout_s: float
    """t3: time the propellant is gone (s), > 0."""

    def __post_init__(self) -> None:
        _finite_positive("LinearMass.initial_kg", self.initial_kg)
        _finite_positive("LinearMass.final_kg", self.final_kg)
        _finite_positive("LinearMass.burnout_s", self.burnout_s)
        if self.final_kg > self.initial_kg:
            raise ValueError(
                f"LinearMass: final_kg = {self.final_kg} must be <= initial_kg = {self.initial_kg}"
            )

    @property
    def mass_flow_kgps(self) -> float:
        """ṁ = (M − m0)/t3 (kg/s) while burning."""
        return (self.initial_kg - self.final_kg) / self.burnout_s

    def mass_kg(self, t_s: ArrayLike) -> float | FloatArray:
        """Mass m(t) (kg) at ``t_s`` seconds after ignition."""
        t, scalar = _time_input(t_s)
        frac = np.clip(t / self.burnout_s, 0.0, 1.0)
        return _out(self.initial_kg - (self.initial_kg - self.final_kg) * frac, scalar)


@dataclass(frozen=True, slots=True, eq=False)
class EngMotor:
    """A motor from a RASP ``.eng`` file: header data and the thrust curve.

    ``time_s``/``thrust_n_points`` are the file's points with the implicit ``(0, 0)``
    start prepended when the file's first time is > 0, so ``time_s[0] == 0``.
    """

    name: str
    """Motor designation as in the file (``"M1520-BS"``)."""
    diameter_mm: float
    length_mm: float
    delays: str
    """Ejection delays as the file writes them (``"14-13-12"``, ``"P"`` = plugged, ``"0"``)."""
    propellant_mass_kg: float
    total_mass_kg: float
    """Loaded motor mass (kg), propellant included."""
    maker: str
    time_s: FloatArray
    """Curve times from ignition (s), strictly increasing, shape (K,)."""
    thrust_n_points: FloatArray
    """Thrust at ``time_s`` (N), >= 0, shape (K,)."""

    @property
    def burnout_s(self) -> float:
        """Time of the last curve point (s), where thrust ends."""
        return float(self.time_s[-1])

    @property
    def total_impulse_ns(self) -> float:
        """∫F dt of the piecewise-linear curve (N·s), exact for linear interpolation."""
        dt = np.diff(self.time_s)
        return float(np.sum(dt * (self.thrust_n_points[1:] + self.thrust_n_points[:-1]) / 2))

    @property
    def average_thrust_n(self) -> float:
        """Total impulse / burn time (N)."""
        return self.total_impulse_ns / self.burnout_s

    @property
    def impulse_class(self) -> str:
        """Class letter of the total impulse (``"M"`` for 5120–10240 N·s), see :func:`impulse_class`."""
        return impulse_class(self.total_impulse_ns)

    @property
    def dry_mass_kg(self) -> float:
        """Motor mass after burnout (kg): total − propellant."""
        return self.total_mass_kg - self.propellant_mass_kg

    def thrust_n(self, t_s: ArrayLike) -> float | FloatArray:
        """Thrust (N): linear between points, 0 before ignition and after burnout."""
        t, scalar = _time_input(t_s)
        return _out(np.interp(t, self.time_s, self.thrust_n_points, left=0.0, right=0.0), scalar)

    def mass_model(self, *, airframe_mass_kg: float = 0.0) -> LinearMass:
        """The seed's linear m(t) for this motor in a rocket of ``airframe_mass_kg`` (without motor).

        M = airframe + total mass, m0 = airframe + dry motor mass, t3 = burnout.
        """
        _finite_positive("airframe_mass_kg", airframe_mass_kg, allow_zero=True)
        return LinearMass(
            initial_kg=airframe_mass_kg + self.total_mass_kg,
            final_kg=airframe_mass_kg + self.dry_mass_kg,
            burnout_s=self.burnout_s,
        )


def _float_field(text: str, what: str, where: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise ValueError(f"{where}: {what} {text!r} is not a number") from None
    if not math.isfinite(value):
        raise ValueError(f"{where}: {what} {text!r} is not finite")
    return value


def parse_eng(text: str, *, source: str = "<eng>") -> EngMotor:
    """Parse one motor from the text of a RASP ``.eng`` file.

    Comment lines (``;``) and blank lines are skipped, as is anything after a ``;`` on
    a line. The first other line is the 7-field header, the rest are ``time thrust``
    pairs (times strictly increasing, thrust >= 0).

    Args:
        text: the whole file's text.
        source: a name for the text (its path), used in error messages.

    Raises:
        ValueError: ``"{source}:{line}: ..."`` naming the line and what is wrong
            (missing header, wrong field count, a non-number, a time not after the
            previous one, a negative thrust, a second motor, no points).
    """
    header: tuple[int, list[str]] | None = None
    times: list[float] = []
    thrusts: list[float] = []
    for lineno, raw in enumerate(text.splitlines(), start=1):
        line = raw.split(";", 1)[0].strip()
        if not line:
            continue
        where = f"{source}:{lineno}"
        fields = line.split()
        if header is None:
            if len(fields) != 7:
                raise ValueError(
                    f"{where}: header needs 7 fields (name diameter_mm length_mm delays "
                    f"propellant_kg total_kg maker), got {len(fields)}: {line!r}"
                )
            header = (lineno, fields)
            continue
        if len(fields) == 7 and times:
            raise ValueError(f"{where}: a second motor header; one motor per text is supported")
        if len(fields) != 2:
            raise ValueError(f"{where}: expected 'time_s thrust_n', got {len(fields)} fields: {line!r}")
        t = _float_field(fields[0], "time", where)
        f = _float_field(fields[1], "thrust", where)
        if t < 0:
            raise ValueError(f"{where}: time {t} s is negative")
        if times and t <= times[-1]:
            raise ValueError(f"{where}: time {t} s is not after the previous point ({times[-1]} s)")
        if f < 0:
            raise ValueError(f"{where}: thrust {f} N is negative")
        times.append(t)
        thrusts.append(f)
    if header is None:
        raise ValueError(f"{source}: no motor header line found (file empty or only comments)")
    hline, h = header
    hwhere = f"{source}:{hline}"
    diameter = _float_field(h[1], "diameter_mm", hwhere)
    length = _float_field(h[2], "length_mm", hwhere)
    prop = _float_field(h[4], "propellant_mass_kg", hwhere)
    total = _float_field(h[5], "total_mass_kg", hwhere)
    if diameter <= 0 or length <= 0:
        raise ValueError(f"{hwhere}: diameter {diameter} mm and length {length} mm must be > 0")
    if prop < 0 or total <= 0 or prop > total:
        raise ValueError(
            f"{hwhere}: propellant mass {prop} kg and total mass {total} kg must satisfy 0 <= prop <= total"
        )
    if not times:
        raise ValueError(f"{source}: header on line {hline} but no 'time thrust' points")
    if times[0] > 0:
        times.insert(0, 0.0)
        thrusts.insert(0, 0.0)
    if len(times) < 2 or not any(thrusts):
        raise ValueError(f"{source}: thrust curve has no positive thrust")
    return EngMotor(
        name=h[0],
        diameter_mm=diameter,
        length_mm=length,
        delays=h[3],
        propellant_mass_kg=prop,
        total_mass_kg=total,
        maker=h[6],
        time_s=np.array(times),
        thrust_n_points=np.array(thrusts),
    )
