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
rocket. :class:`OtherVehicles` keeps them for the :class:`~server.station.Station`, which calls it
at its own steps (start, seek, housekeeping, stop, status). At most
:data:`server.ingest.MAX_VEHICLES` in all (four processes, ~230 MB resident each).
``docs/vehicles.md`` describes the design for users.
"""

from __future__ import annotations

from collections.abc import Callable, Iterator
from dataclasses import dataclass
from typing import Any

from server.ingest import MAX_VEHICLES, Ingest, VehicleFeed
from server.publish import Publisher
from server.worker import EstimatorWorker, SampleHistory

__all__ = ["MAX_VEHICLES", "OtherVehicle", "OtherVehicles", "vehicle_label", "vehicle_status"]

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


class OtherVehicles:
    """The station's other vehicles (a mapping key → :class:`OtherVehicle`, in the order first heard).

    Args:
        make_worker: ``make_worker(history, publisher, limit, wait)`` → a started worker with the
            station's estimator settings (no calibration: a cal.json is the primary's IMU's).
        primary_pad: the primary's pad (each other rocket is drawn from its own pad, placed there).
        rocket_axis_b: the configured nose direction, as for the primary.
    """

    def __init__(
        self,
        make_worker: Callable[..., EstimatorWorker],
        primary_pad: Callable[[], dict | None],
        *,
        rocket_axis_b: tuple[float, float, float] | None = None,
    ) -> None:
        self._make_worker = make_worker
        self._primary_pad = primary_pad
        self._axis_b = rocket_axis_b
        self._vehicles: dict[tuple[int, int], OtherVehicle] = {}
        self.hub = None
        self.scene = None
        self.replay = None
        self.outputs: list = []
        """The outputs beside the hub every vehicle's publisher gets (:meth:`add_output`)."""

    # -- a mapping of the vehicles -----------------------------------------------------------------
    def __getitem__(self, key: tuple[int, int]) -> OtherVehicle:
        return self._vehicles[key]

    def __contains__(self, key: object) -> bool:
        return key in self._vehicles

    def __iter__(self) -> Iterator[tuple[int, int]]:
        return iter(list(self._vehicles))

    def __len__(self) -> int:
        return len(self._vehicles)

    def values(self) -> list[OtherVehicle]:
        return list(self._vehicles.values())

    # -- the station's steps -------------------------------------------------------------------------
    def attach_hub(self, hub) -> None:
        self.hub = hub
        for other in self.values():
            other.publisher.attach_hub(hub)

    def add_output(self, output) -> None:
        """An output (MQTT) for every vehicle's frames, those here and those added later."""
        self.outputs.append(output)
        for other in self.values():
            other.publisher.outputs.append(output)

    def attach_scene(self, scene) -> None:
        self.scene = scene
        for other in self.values():
            other.publisher.scene = self._companion(other.key)

    def from_replay(self, ingest: Ingest, replay) -> None:
        """A replay's other vehicles (all known from the file): feeds and publishers now."""
        self.replay = replay
        for key, history in replay.other_histories.items():
            feed = ingest.add_vehicle(key)
            if feed is not None:
                self._add(key, feed, history)

    def start_workers(self) -> None:
        """The replay's vehicles' estimators (started beside the primary's)."""
        for other in self.values():
            if other.worker is None:
                other.worker = self._worker(other)

    def adopt(self, ingest: Ingest) -> None:
        """Live: each vehicle the dispatcher started feeding gets its estimator (housekeeping)."""
        for key, feed in list(ingest.others.items()):
            if key not in self._vehicles and feed.history is not None:
                other = self._add(key, feed, feed.history)
                other.worker = self._worker(other)

    def housekeeping(self, ingest: Ingest, link_brief: dict) -> None:
        """Every 0.2 s: live vehicles adopted, the link summary handed on, the primary named in 3D."""
        if self.replay is None:
            self.adopt(ingest)
        for other in self.values():
            other.publisher.link_brief = link_brief
        if self._vehicles and self.scene is not None and hasattr(self.scene, "set_label"):
            self.scene.set_label(vehicle_label(ingest.decoder.vehicle))

    def seek(self, cursor_s: float) -> None:
        """After a replay seek: each vehicle's estimator to the samples before the cursor."""
        for other in self.values():
            if other.worker is not None:
                other.worker.seek(other.history.count_until(cursor_s))
            other.publisher.publish_history()

    def stop(self) -> None:
        """Stop every worker and take the rockets out of the scene (the station stops, or another
        file is replayed)."""
        for other in self.values():
            if other.worker is not None:
                other.worker.stop()
            if self.scene is not None and hasattr(self.scene, "remove_companion"):
                self.scene.remove_companion(other.key)
        self._vehicles = {}
        self.replay = None
        if self.scene is not None and hasattr(self.scene, "set_label"):
            self.scene.set_label("")

    def rows(self) -> list[dict]:
        """Their rows of ``/api/status`` ``vehicles[]``."""
        return [
            vehicle_status(
                o.key,
                primary=False,
                feed=o.feed,
                publisher=o.publisher,
                worker=o.worker,
                samples=len(o.history),
            )
            for o in self.values()
        ]

    # -- parts -----------------------------------------------------------------------------------------
    def _add(self, key: tuple[int, int], feed: VehicleFeed, history: SampleHistory) -> OtherVehicle:
        publisher = Publisher(
            feed, None, rocket_axis_b=self._axis_b, vehicle=key, reference_pad=self._primary_pad
        )
        publisher.outputs.extend(self.outputs)
        if self.hub is not None:
            publisher.attach_hub(self.hub)
        if self.scene is not None:
            publisher.scene = self._companion(key)
        other = OtherVehicle(key, feed, history, publisher)
        self._vehicles = {**self._vehicles, key: other}  # replaced whole: readers iterate without a lock
        return other

    def _worker(self, other: OtherVehicle) -> EstimatorWorker:
        replay, history = self.replay, other.history
        if replay is None:
            return self._make_worker(history, other.publisher, None, None)
        return self._make_worker(
            history,
            other.publisher,
            lambda: replay.worker_limit(history),
            lambda n: replay.worker_wait(n, history),
        )

    def _companion(self, key: tuple[int, int]):
        """The scene's rocket for another vehicle (None when the scene has none)."""
        make = getattr(self.scene, "companion", None)
        return None if make is None else make(key, vehicle_label(key))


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


def vehicle_limit(ingest: Ingest) -> dict:
    """``/api/status`` ``vehicle_limit``: the cap, the senders of IMU beyond it, and a message."""
    refused = dict(ingest.refused)
    return {
        "max": MAX_VEHICLES,
        "refused": [{"system_id": k[0], "component_id": k[1], "messages": n} for k, n in refused.items()],
        "message": None
        if not refused
        else (
            f"{len(refused)} more vehicle(s) send IMU beyond the {MAX_VEHICLES} estimated "
            f"at once: {', '.join(vehicle_label(k) for k in refused)} not estimated"
        ),
    }
