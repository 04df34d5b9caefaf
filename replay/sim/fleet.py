"""Several vehicles in one recording: each flight simulated on its own, their packets interleaved.

A two-stage flight carries two flight computers (booster and sustainer), each with its own
MAVLink system id, heard by one ground station; so do two rockets launched from neighbouring
pads. :func:`simulate_fleet` simulates each :class:`FleetMember` (a preset, changed as asked),
writes its tlog with its own system id (:func:`replay.mavio.encode.write_sensor_log`) and merges
them in time order (:func:`replay.mavio.tlog.merge_tlogs`); every flight's vehicle time starts at
0 s, so the records interleave as a receiver would have heard them. :func:`booster_and_sustainer`
is the pair the tests fly.
"""

from __future__ import annotations

import dataclasses
import math
import os
from dataclasses import dataclass
from pathlib import Path

from replay.mavio.encode import write_sensor_log
from replay.mavio.tlog import merge_tlogs
from replay.sim.rocket_config import load_preset
from replay.sim.simulate import SimulatedFlight, simulate

EARTH_RADIUS_M = 6_371_000.0


@dataclass(frozen=True, slots=True)
class FleetMember:
    """One vehicle of a fleet: which flight, which sender."""

    name: str
    system_id: int
    preset: str = "model"
    seed: int = 0
    dry_mass_kg: float | None = None
    """The rocket's dry mass (kg); None = the preset's (heavier: a lower apogee)."""
    pad_time_s: float = 10.0
    """Time on the pad before ignition (s): a later ignition, events apart."""
    pad_east_m: float = 0.0
    """The pad this far east of the preset's (m): the rockets side by side."""
    component_id: int = 1


@dataclass(frozen=True, slots=True)
class Fleet:
    """A fleet's recording and each vehicle's simulated flight (its truth)."""

    tlog: Path
    flights: dict[tuple[int, int], SimulatedFlight]
    """(system id, component id) → the flight, the truth beside its log."""
    names: dict[tuple[int, int], str]


def simulate_fleet(
    members: list[FleetMember], out: str | os.PathLike[str], *, imu_rate_hz: float = 100.0
) -> Fleet:
    """Simulate each member and write one tlog holding them all, interleaved in time.

    Raises:
        ValueError: two members with the same (system id, component id), or what
            :func:`replay.sim.simulate.simulate` raises.
    """
    keys = [(m.system_id, m.component_id) for m in members]
    if len(set(keys)) != len(keys):
        raise ValueError(f"simulate_fleet: members share a (system id, component id): {keys}")
    out = Path(out)
    flights, names, parts = {}, {}, []
    for member, key in zip(members, keys, strict=True):
        config = load_preset(member.preset)
        rocket = config.rocket
        if member.dry_mass_kg is not None:
            rocket = dataclasses.replace(rocket, dry_mass_kg=member.dry_mass_kg)
        launch = config.launch
        if member.pad_east_m:
            metres_per_deg = math.radians(1.0) * EARTH_RADIUS_M * math.cos(math.radians(launch.pad_lat_deg))
            lon = launch.pad_lon_deg + member.pad_east_m / metres_per_deg
            launch = dataclasses.replace(launch, pad_lon_deg=lon)
        config = dataclasses.replace(config, rocket=rocket, launch=launch)
        flight = simulate(config, seed=member.seed, imu_rate_hz=imu_rate_hz, pad_time_s=member.pad_time_s)
        part = out.with_name(f"{out.stem}.{member.name}.tlog")
        write_sensor_log(flight.log, part, system_id=member.system_id, component_id=member.component_id)
        flights[key], names[key] = flight, member.name
        parts.append(part)
    merge_tlogs(parts, out)
    for part in parts:
        part.unlink()
    return Fleet(out, flights, names)


def booster_and_sustainer(out: str | os.PathLike[str], *, imu_rate_hz: float = 100.0) -> Fleet:
    """Two model rockets heard at once: the "sustainer" (system 1, the preset's, lit at 10 s) and
    the "booster" (system 2: 60 % heavier, so lower, lit 2 s later from a pad 12 m east)."""
    return simulate_fleet(
        [
            FleetMember("sustainer", system_id=1, seed=1),
            FleetMember("booster", system_id=2, seed=2, dry_mass_kg=0.72, pad_time_s=12.0, pad_east_m=12.0),
        ],
        out,
        imu_rate_hz=imu_rate_hz,
    )
