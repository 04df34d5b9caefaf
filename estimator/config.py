"""What the estimator is told about a flight: :class:`EstimatorConfig`.

Everything else it works out on the pad (the rocket axis, the gyro bias, the tilt) or from
GPS in flight (the heading, when no launch azimuth is given).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from typing import Protocol

import numpy as np

from estimator.eskf.params import ATTITUDE_FIRST_ORDER, FilterParams
from estimator.rocket_axis import parse_axis

FILTERS = ("eskf", "seed", "gyro")
"""``eskf``: the flight estimator. ``seed``: the design as written (A = I + Δt/2·Ω, the
accelerometer as a gravity sensor after the seed's thrust model). ``gyro``: pad alignment,
then gyro integration only (no GPS, baro or accelerometer corrections) — a reference."""


class ThrustModel(Protocol):
    def thrust_n(self, t_s: float | np.ndarray) -> float | np.ndarray: ...


class MassModel(Protocol):
    def mass_kg(self, t_s: float | np.ndarray) -> float | np.ndarray: ...


@dataclass(frozen=True)
class EstimatorConfig:
    """Configuration of one estimator run (live or headless)."""

    axis: str | tuple[float, float, float] | None = None
    """Rocket axis in the IMU frame (``"+x"`` … or a vector); None = detect on the pad."""
    launch_azimuth_deg: float | None = None
    """Direction the rail leans, from north towards east (°); None = heading unknown."""
    launch_inclination_deg: float | None = None
    """Rail angle from vertical (°), informational (the pad gravity measures it)."""
    filter: str = "eskf"
    """One of :data:`FILTERS`."""
    params: FilterParams = field(default_factory=FilterParams)
    thrust: ThrustModel | None = None
    """The seed's thrust model F(t) (t from liftoff), for the seed diagnostic and filter."""
    mass: MassModel | None = None
    """The seed's mass model m(t) (t from liftoff)."""

    def __post_init__(self) -> None:
        if self.filter not in FILTERS:
            raise ValueError(f"EstimatorConfig.filter = {self.filter!r} is not one of {', '.join(FILTERS)}")
        if self.axis is not None:
            parse_axis(self.axis, where="EstimatorConfig.axis")
        if self.launch_azimuth_deg is not None and not math.isfinite(float(self.launch_azimuth_deg)):
            raise ValueError(
                f"EstimatorConfig.launch_azimuth_deg = {self.launch_azimuth_deg!r} must be finite"
            )
        if (self.thrust is None) != (self.mass is None):
            raise ValueError("EstimatorConfig: give both thrust and mass models, or neither")

    def axis_b(self) -> np.ndarray:
        """The configured axis as a unit vector, or zeros (= detect on the pad)."""
        return np.zeros(3) if self.axis is None else parse_axis(self.axis, where="EstimatorConfig.axis")

    def azimuth_rad(self) -> float:
        return math.nan if self.launch_azimuth_deg is None else math.radians(float(self.launch_azimuth_deg))

    def kernel_params(self) -> FilterParams:
        """The params the kernels run with: the ``gyro`` reference turns every correction off in flight."""
        if self.filter == "gyro":
            return replace(self.params, use_gps=0.0, use_baro=0.0)
        if self.filter == "seed":
            return replace(self.params, attitude_model=float(ATTITUDE_FIRST_ORDER))
        return self.params
