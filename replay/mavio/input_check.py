"""Can the estimator use this vehicle's input? The IMU's rate and the vehicle's own HEARTBEAT decide.

The estimator integrates the IMU (strapdown): it needs the samples the flight computer measured,
not a telemetry stream decimated to a few per second, and it models a rocket's flight (pad, boost,
coast, apogee, canopies). Two inputs defeat it, and the station then shows the vehicle's own
estimate (ATTITUDE, GLOBAL_POSITION_INT) as QGroundControl would, with a warning, instead of ours:

- **IMU too slow**: the median interval of the vehicle's IMU samples (their own ``time_usec`` /
  ``time_boot_ms``, not the arrival times a radio bunches) is longer than 1 / :data:`MIN_IMU_RATE_HZ`.
  ArduPilot's telemetry streams RAW_IMU at 2–10 Hz by default (a 4 Hz SITL QuadPlane, a 2 Hz
  copter radio log): integrated at that rate, a 1 °/s wobble is a degree of attitude error per
  sample and the "boost" detector fires on the autopilot's own manoeuvres.
- **Not a rocket**: the HEARTBEAT's ``type`` is one of :data:`NOT_ROCKET_TYPES` — an aircraft or a
  vehicle that flies (or drives) by its own control: fixed wing, multirotors, helicopters, VTOLs,
  airships, balloons, kites, parafoils, ground, surface and underwater vehicles.

Everything else is taken for a rocket: ``MAV_TYPE_ROCKET`` (our simulator, our importers and the
Arduino/ESP32 rocket altimeters that speak MAVLink send it), ``MAV_TYPE_GENERIC`` (a generic
autopilot that does not say what it flies), no HEARTBEAT at all (a logger that sends only sensor
messages), and the component types (onboard controller, IMU, GPS, …) a flight computer may report
itself as. A rocket flight computer that claims to be a quadrotor (it happens: copied example
code) is shown with its own estimate and the warning naming the type it sent — the warning says
what to change. ``docs/vehicles.md`` states the rule for users.

Pure bookkeeping: the ingest feeds the IMU times and the HEARTBEAT type, the publishers read
:meth:`InputCheck.verdict`.
"""

from __future__ import annotations

import math
from collections import deque
from typing import Any

MIN_IMU_RATE_HZ = 20.0
"""Below this IMU rate (Hz) the estimator's strapdown integration is not used."""
RATE_SAMPLES = 8
"""IMU samples needed before the rate is judged (2 s at 4 Hz)."""
RATE_WINDOW = 64
"""The rate is the median over the newest this many IMU intervals."""

NOT_ROCKET_TYPES: dict[int, str] = {
    1: "fixed wing",
    2: "quadrotor",
    3: "coaxial helicopter",
    4: "helicopter",
    7: "airship",
    8: "free balloon",
    10: "ground rover",
    11: "surface boat",
    12: "submarine",
    13: "hexarotor",
    14: "octorotor",
    15: "tricopter",
    16: "flapping wing",
    17: "kite",
    19: "VTOL duorotor",
    20: "VTOL quadrotor",
    21: "VTOL tiltrotor",
    22: "VTOL",
    23: "VTOL",
    24: "VTOL",
    25: "VTOL",
    28: "parafoil",
    29: "dodecarotor",
    35: "decarotor",
    43: "multirotor",
    46: "ground quadruped",
    47: "VTOL gyrodyne",
}
"""MAVLink MAV_TYPE values (common.xml) of vehicles that are not rockets, with a short name."""

_EVERY = 16
"""The rate is measured again every this many samples (a sort of 64 intervals: not on each one)."""

ROCKET_TYPE = 9
"""MAV_TYPE_ROCKET."""


class InputCheck:
    """One vehicle's input, judged for the estimator (see the module docstring).

    Kept through a replay's seeks (the vehicle does not change): :meth:`restart` forgets the IMU
    times of the old cursor but keeps the rate measured.
    """

    def __init__(self) -> None:
        self._imu_t: deque[float] = deque(maxlen=RATE_WINDOW + 1)
        self.imu_rate_hz: float | None = None
        """The IMU's rate (Hz): 1 / the median interval of its vehicle times; None until known."""
        self.mav_type: int | None = None
        """The vehicle's HEARTBEAT ``type``; None before one is heard."""
        self.autopilot: int | None = None
        """The vehicle's HEARTBEAT ``autopilot``."""
        self._since = 0

    def imu(self, time_s: float) -> None:
        """An IMU sample of the vehicle (its vehicle time, s)."""
        times = self._imu_t
        if times and not time_s > times[-1]:
            times.clear()  # a jump back (a seek, a reboot): intervals across it mean nothing
        times.append(time_s)
        self._since += 1
        if len(times) > RATE_SAMPLES and (self.imu_rate_hz is None or self._since >= _EVERY):
            self._since = 0
            gaps = sorted(b - a for a, b in zip(times, list(times)[1:], strict=False))
            median = gaps[len(gaps) // 2]
            if median > 0:
                self.imu_rate_hz = 1.0 / median

    def heartbeat(self, mav_type: int, autopilot: int) -> None:
        """The vehicle's HEARTBEAT."""
        self.mav_type = int(mav_type)
        self.autopilot = int(autopilot)

    def restart(self) -> None:
        """After a seek: the IMU times start over; the rate and the type are kept."""
        self._imu_t.clear()

    def verdict(self) -> dict[str, Any]:
        """``{usable, reasons[{code, text}], imu_rate_hz, mav_type, mav_type_name, autopilot}``.

        ``usable`` is False when a reason says the estimate cannot be trusted (``imu_too_slow``,
        ``not_a_rocket``); True while nothing says so (before the rate is known, too).
        """
        reasons = []
        rate = self.imu_rate_hz
        if rate is not None and math.isfinite(rate) and rate < MIN_IMU_RATE_HZ:
            reasons.append(
                {
                    "code": "imu_too_slow",
                    "text": f"IMU at {rate:.1f} Hz: too slow for strapdown integration "
                    f"(needs at least {MIN_IMU_RATE_HZ:.0f} Hz)",
                }
            )
        name = type_name(self.mav_type)
        if self.mav_type in NOT_ROCKET_TYPES:
            reasons.append(
                {
                    "code": "not_a_rocket",
                    "text": f"the vehicle says it is a {name} (HEARTBEAT type {self.mav_type}), not a rocket",
                }
            )
        return {
            "usable": not reasons,
            "reasons": reasons,
            "imu_rate_hz": None if rate is None else round(rate, 2),
            "mav_type": self.mav_type,
            "mav_type_name": name,
            "autopilot": self.autopilot,
        }


def type_name(mav_type: int | None) -> str | None:
    """A short name of a MAV_TYPE: "rocket", "fixed wing", …; "generic" for 0; None for None."""
    if mav_type is None:
        return None
    if mav_type == ROCKET_TYPE:
        return "rocket"
    if mav_type == 0:
        return "generic"
    return NOT_ROCKET_TYPES.get(mav_type, f"type {mav_type}")
