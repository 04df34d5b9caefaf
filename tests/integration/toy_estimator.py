"""A small deterministic estimator for the worker-machinery tests (restart, checkpoints, seek).

It is not a filter: it integrates the IMU's specific force minus gravity (NED, body = NED) so that
its state depends on every sample fed before — exactly what makes a stale state after a seek or a
restart visible. The real estimator (estimator.filter.Estimator) is tested through the station.
"""

from __future__ import annotations

import os
import time

import numpy as np

from estimator.samples import ImuSample
from estimator.state import FlightState, Phase


class ToyEstimator:
    def __init__(self, config=None) -> None:
        self.vel = np.zeros(3)
        self.pos = np.zeros(3)
        self.count = 0
        self.last_t: float | None = None
        self.rocket_axis_b = (0.0, 0.0, -1.0)
        config = config or {}
        self.die_at = config.get("die_at")
        self.die_once_file = config.get("die_once_file")
        self.stepped_here = 0
        """Samples stepped since this object was made or unpickled (not in checkpoints): how much a
        seek had to run."""

    def __getstate__(self) -> dict:
        return {k: v for k, v in self.__dict__.items() if k != "stepped_here"}

    def __setstate__(self, state: dict) -> None:
        self.__dict__.update(state, stepped_here=0)

    @classmethod
    def warm_up(cls, config=None) -> None:
        """The worker's warm-up hook (the real estimator loads its kernels here): ``warm_up_s``."""
        time.sleep((config or {}).get("warm_up_s", 0.0))

    def step(self, sample):
        if not isinstance(sample, ImuSample):
            return None
        self.count += 1
        self.stepped_here += 1
        if self.count == self.die_at and self.die_once_file and os.path.exists(self.die_once_file):
            os.remove(self.die_once_file)
            os._exit(3)  # a crash in the middle of a flight (once)
        if self.last_t is not None:
            dt = sample.time_s - self.last_t
            a = np.asarray(sample.accel_mps2) + np.array([0.0, 0.0, 9.80665])
            self.vel = self.vel + a * dt
            self.pos = self.pos + self.vel * dt
        self.last_t = sample.time_s
        phase = Phase.PAD if self.vel[2] > -1.0 else Phase.BOOST
        return FlightState(
            time_s=sample.time_s,
            q_nb=np.array([1.0, 0.0, 0.0, 0.0]),
            pos_ned_m=self.pos.copy(),
            vel_ned_mps=self.vel.copy(),
            phase=phase,
            tilt_deg=0.0,
        )

    @property
    def events(self):
        return {"liftoff_s": None, "samples": self.count, "stepped_here": self.stepped_here}
