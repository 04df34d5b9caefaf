"""A two-stage flight through an importer: the second boost after a coast is recognised as a stage.

No real multi-stage flight is at hand, so the simulator's ``two-stage`` preset (booster burnout,
1.5 s coast, sustainer) is written in the CATS file layout, imported with the CATS importer,
carried through a tlog and estimated — the path a real CATS flight takes. Truth: the simulator's
own events.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from estimator.run import run
from replay.importers import OnboardReference, import_flight, write_imported_tlog
from replay.importers.cats import write_cats
from replay.importers.common import phase_array
from replay.mavio.decode import read_sensor_log
from replay.sim.simulate import simulate

BURNOUT_TOL_S = 0.5
APOGEE_REL_TOL = 0.02


@pytest.mark.slow
def test_second_boost_is_a_stage_through_the_cats_importer(tmp_path: Path) -> None:
    sim = simulate("two-stage", seed=0, imu_rate_hz=100.0, pad_time_s=3.0)
    truth = sim.truth
    nan = np.full(len(truth.time_s), np.nan)
    reference = OnboardReference(
        truth.time_s, -truth.pos_ned_m[:, 2], -truth.vel_ned_mps[:, 2], nan, nan, phase_array([""] * len(nan))
    )
    # CATS counts from liftoff: shift so liftoff is at ts = 0, as a real export
    write_cats(sim.log, tmp_path / "cats", reference=reference, time_shift_s=-truth.events["liftoff_s"])
    flight = import_flight("cats", [tmp_path / "cats"])
    shift = flight.report.time_offset_s - truth.events["liftoff_s"]
    tlog = tmp_path / "two-stage.tlog"
    write_imported_tlog(flight, tlog)
    est = run(read_sensor_log(tlog))
    ours = est.events
    expected = [b + shift for b in truth.events["burnout_s"]]
    assert len(ours.burnout_s) == 2, f"burnouts ours {ours.burnout_s}, truth {expected}"
    for got, want in zip(ours.burnout_s, expected, strict=True):
        assert abs(got - want) <= BURNOUT_TOL_S, f"burnout ours {got:.2f} s vs truth {want:.2f} s"
    assert ours.apogee_m == pytest.approx(truth.events["apogee_m"], rel=APOGEE_REL_TOL), (
        f"apogee ours {ours.apogee_m:.0f} m vs truth {truth.events['apogee_m']:.0f} m"
    )
