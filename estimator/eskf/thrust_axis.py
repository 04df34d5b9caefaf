"""The rocket axis in the IMU's frame, refined from the boost: thrust is along the rocket's axis.

A flight computer is mounted a degree or two off the airframe's axis (a sled in a coupler, a board
on standoffs). The named body axis (``+x``, ``-z`` …) the tilt is measured along is then that far
from the rocket's: on the simulated real-world flights (boards turned by N(0, 1°) per axis) the
tilt error RMS was 0.61° median with the named axis, 0.26° with the true one.

In the boost the specific force is the thrust's, along the thrust line, plus a little aerodynamic
normal force: its mean direction over the boost is the rocket axis in the body frame,

    â = Σ f_b / |Σ f_b|     over boost samples with |f_b| > THRUST_AXIS_MIN_G · g, none clipped

taken at burnout when it is between :data:`MIN_MOUNTING_DEG` and :data:`MAX_MOUNTING_DEG` from the
axis in use and at least :data:`MIN_SAMPLES` samples were summed. Below, it is the estimate's own
error: the aerodynamic normal force in the boost turns â by 0.05–0.5° (0.2° typical) on the
simulated flights whose IMU is exactly on the axis. A larger angle is not a mounting: an IMU off the roll
axis of a spinning rocket reads a centripetal ω²r across it (the Kairos TeleMega: 25 m/s² beside
95 m/s², a 10° "axis"), so the axis is then kept.
"""

from __future__ import annotations

import math

import numpy as np

from estimator.eskf.filter_state import FilterState
from estimator.jit import njit

THRUST_AXIS_MIN_G = 3.0
"""Boost samples with a specific force above this many g are summed (the thrust dominates)."""
MIN_MOUNTING_DEG = 0.5
"""A smaller angle between the named axis and the thrust's is left: it is within â's own error."""
MAX_MOUNTING_DEG = 3.0
"""The largest angle between the named axis and the thrust's that is taken for a mounting error."""
MIN_SAMPLES = 20
"""Fewer summed samples than this say nothing about the axis."""


@njit(cache=True)
def sum_thrust_direction(mem: np.ndarray, f_b: np.ndarray, clipped: bool) -> None:
    """Add one boost sample's specific force (body, bias-corrected) to the sum (module docstring)."""
    m = mem[0]
    if clipped:
        return
    f = math.sqrt(f_b[0] ** 2 + f_b[1] ** 2 + f_b[2] ** 2)
    if not f > THRUST_AXIS_MIN_G * m.g0:
        return
    for i in range(3):
        m.thrust_f_sum[i] += f_b[i]
    m.thrust_f_n += 1


@njit(cache=True)
def settle_rocket_axis(state: FilterState) -> bool:
    """At burnout: the axis in use ← â when MIN_MOUNTING_DEG to MAX_MOUNTING_DEG from it (module docstring);
    returns whether it was taken."""
    m = state.mem[0]
    if m.thrust_f_n < MIN_SAMPLES:
        return False
    s = m.thrust_f_sum
    n = math.sqrt(s[0] ** 2 + s[1] ** 2 + s[2] ** 2)
    if not n > 0.0:
        return False
    a = state.axis_b
    cos_angle = (s[0] * a[0] + s[1] * a[1] + s[2] * a[2]) / n
    if not math.cos(math.radians(MAX_MOUNTING_DEG)) <= cos_angle <= math.cos(math.radians(MIN_MOUNTING_DEG)):
        return False
    for i in range(3):
        a[i] = s[i] / n
    return True
