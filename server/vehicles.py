"""The vehicles of a station beyond the primary: each its feed, sample history, estimator and publisher.

Every (system, component) that sends IMU is estimated on its own (a two-stage flight carries two
flight computers: booster and sustainer). The primary — the first to send IMU — is the station's
own ingest feed, worker and publisher, exactly as with one vehicle. Each other vehicle is an
:class:`OtherVehicle`: the :class:`~server.ingest.VehicleFeed` the dispatcher fills, its
:class:`~server.worker.SampleHistory` (live: the feed's; replay: the file's,
:attr:`server.replay_control.ReplayControl.other_histories`), an
:class:`~server.worker.EstimatorWorker` process of its own (the filter holds the GIL: one process
per vehicle keeps them from delaying each other and the receive threads) and a
:class:`~server.publish.Publisher` whose frames carry ``vehicle`` and whose scene is a companion
rocket. At most :data:`server.ingest.MAX_VEHICLES` in all (four processes, ~230 MB resident each).
``docs/vehicles.md`` describes the design for users.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from server.ingest import MAX_VEHICLES, VehicleFeed
from server.publish import Publisher
from server.worker import EstimatorWorker, SampleHistory

__all__ = ["MAX_VEHICLES", "OtherVehicle", "vehicle_label", "vehicle_status"]


_WORKER_KEYS = ("alive", "pid", "states", "restarts", "errors")


def vehicle_label(key: tuple[int, int] | None) -> str:
    """How the page and the 3D view name a vehicle: ``"1/1"`` (system/component)."""
    return "–" if key is None else f"{key[0]}/{key[1]}"


@dataclass(slots=True)
class OtherVehicle:
    """A vehicle other than the primary, estimated on its own."""

    key: tuple[int, int]
    feed: VehicleFeed
    history: SampleHistory
    publisher: Publisher
    worker: EstimatorWorker | None = None

    def stop(self) -> None:
        if self.worker is not None:
            self.worker.stop()


def vehicle_status(
    key: tuple[int, int] | None,
    *,
    primary: bool,
    feed: Any,
    publisher: Publisher,
    worker: EstimatorWorker | None,
    samples: int,
) -> dict:
    """One row of ``/api/status`` ``vehicles[]``."""
    state = publisher.latest_state
    return {
        "system_id": None if key is None else key[0],
        "component_id": None if key is None else key[1],
        "label": vehicle_label(key),
        "primary": primary,
        "phase": None if state is None else str(state.phase),
        "time_s": None if state is None else state.time_s,
        "altitude_m": None if state is None else -float(state.pos_ned_m[2]),
        "max_altitude_m": publisher.max_altitude_m,
        "events": publisher.events,
        "input_check": feed.check.verdict(),
        "gps": feed.gps,
        "samples": samples,
        "worker": None if worker is None else {k: v for k, v in worker.status().items() if k in _WORKER_KEYS},
    }
