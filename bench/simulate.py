"""Simulating a 5-minute flight at 400 Hz IMU: Apogee's fixed-step RK4 against scipy's RK45.

Times, in the same run:

- ``replay.sim.simulate.simulate`` on the high-power preset with a larger drogue, so that the log
  (60 s on the pad + the flight + 20 s landed) lasts about 5 minutes; goal <= 10 s, reported
  with the ratio to real time;
- the peer: the same free flight (rail exit → touchdown, same gusts, same equations of motion
  from :func:`replay.sim.simulate.flight_model`) integrated by ``scipy.integrate.solve_ivp`` (RK45,
  adaptive, rtol 1e-8) with events for apogee, main deployment and touchdown — the usual way
  to write a rocket simulator in Python (RocketPy does the same with LSODA). Its apogee and
  landing point are printed beside ours as a check of both.

Run: ``python -m bench simulate`` (or ``python -m bench.simulate --imu-rate 400``).
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import time

import numpy as np
from scipy.integrate import solve_ivp

from replay.sim.rocket_config import load_preset
from replay.sim.simulate import flight_model, simulate, stage_schedule, thrust_and_mass


def _bench_config():
    config = load_preset("high-power")
    # a larger drogue (~14 m/s) makes the log about 5 minutes
    return dataclasses.replace(config, recovery=dataclasses.replace(config.recovery, drogue_cd_area_m2=0.75))


def _peer(config, sim, *, rtol: float) -> dict[str, float]:
    """solve_ivp RK45 from the first IMU sample after rail exit to touchdown."""
    truth = sim.truth
    rail_len = config.launch.rail_length_m
    along = truth.pos_ned_m @ np.array(_rail_dir(config))
    i0 = int(np.flatnonzero(along > rail_len + 0.5)[0])
    t0 = float(truth.time_s[i0])
    y0 = np.concatenate([truth.pos_ned_m[i0], truth.vel_ned_mps[i0], truth.q_nb[i0], truth.omega_b_rps[i0]])
    rng_wind = np.random.default_rng(np.random.SeedSequence(0).spawn(4)[0])
    model = flight_model(config, rng_wind)
    stages = stage_schedule(config, config.launch.pad_time_s)
    grid = np.arange(config.launch.pad_time_s, stages[-1].burnout_s + 0.01, 1e-4)
    thrust_tab, mass_tab = thrust_and_mass(config, stages, grid)
    state = {"drogue_s": None, "main_s": None}
    free, environment, canopy = model.free, model.environment, model.canopy_cda
    calls = [0]

    def rhs(t: float, y: np.ndarray) -> np.ndarray:
        calls[0] += 1
        yl = y.tolist()
        rho, _, wn, we, cd = environment(t, yl)
        thrust = float(np.interp(t, grid, thrust_tab, right=0.0))
        mass = float(np.interp(t, grid, mass_tab))
        dy, _ = free(yl, thrust, mass, rho, wn, we, cd, canopy(t, state["drogue_s"], state["main_s"]))
        return np.array(dy)

    def apogee(t, y):
        return y[5] if t > stages[-1].burnout_s else -1.0

    apogee.terminal, apogee.direction = True, 1

    def main_alt(t, y):
        return -y[2] - config.recovery.main_alt_m

    main_alt.terminal, main_alt.direction = True, -1

    def touchdown(t, y):
        return y[2]

    touchdown.terminal, touchdown.direction = True, 1

    imu_t = truth.time_s

    def run(t_a: float, t_b: float, y: np.ndarray, events):
        # the truth at the IMU times too, as ours gives (dense output, evaluated at t_eval)
        t_eval = imu_t[(imu_t >= t_a) & (imu_t <= t_b)]
        return solve_ivp(
            rhs, (t_a, t_b), y, method="RK45", rtol=rtol, atol=1e-6, events=events, t_eval=t_eval
        )

    out = run(t0, t0 + 600, y0, [apogee])
    t_ap = float(out.t_events[0][0])
    y = out.y_events[0][0]
    apogee_m = -float(y[2])
    state["drogue_s"] = t_ap + config.recovery.drogue_delay_s
    out = run(t_ap, state["drogue_s"], y, None)
    out = run(state["drogue_s"], t_ap + 3600, out.y[:, -1], [main_alt, touchdown])
    state["main_s"] = float(out.t_events[0][0])
    out = run(state["main_s"], state["main_s"] + 3600, out.y_events[0][0], [touchdown])
    t_land = float(out.t_events[0][0])
    y_land = out.y_events[0][0]
    return {
        "apogee_s": t_ap,
        "apogee_m": apogee_m,
        "landing_s": t_land,
        "landing_north_m": float(y_land[0]),
        "landing_east_m": float(y_land[1]),
        "rhs_calls": calls[0],
        "flight_s": t_land - t0,
    }


def _rail_dir(config) -> tuple[float, float, float]:
    inc, head = math.radians(config.launch.inclination_deg), math.radians(config.launch.heading_deg)
    return (math.sin(inc) * math.cos(head), math.sin(inc) * math.sin(head), -math.cos(inc))


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m bench.simulate", description=__doc__.splitlines()[0])
    parser.add_argument("--imu-rate", type=float, default=400.0)
    parser.add_argument("--repeat", type=int, default=1, help="runs of ours; the best is reported")
    parser.add_argument("--rtol", type=float, default=1e-8, help="the peer's relative tolerance")
    args = parser.parse_args(argv)
    config = _bench_config()

    best = best_cpu = math.inf
    sim = None
    for _ in range(max(1, args.repeat)):
        t, c = time.perf_counter(), time.process_time()
        sim = simulate(config, seed=0, imu_rate_hz=args.imu_rate, axis="+x")
        best = min(best, time.perf_counter() - t)
        best_cpu = min(best_cpu, time.process_time() - c)
    assert sim is not None
    log_s = float(sim.log.imu_time_s[-1])
    ev = sim.truth.events
    flight_s = ev["landing_s"] - ev["liftoff_s"]
    substeps = math.ceil(config.sensors.integration_rate_hz / args.imu_rate)
    steps = flight_s * args.imu_rate * substeps
    print(
        f"apogee simulate: {log_s:.1f} s log ({flight_s:.1f} s of flight, "
        f"{len(sim.log.imu_time_s)} IMU samples at {args.imu_rate:g} Hz, "
        f"RK4 at {args.imu_rate * substeps:g} Hz) in {best:.2f} s wall, {best_cpu:.2f} s CPU: "
        f"{log_s / best:.0f}x real time, {steps / best / 1e3:.0f}k RK4 steps/s (goal <= 10 s: "
        f"{'met' if best <= 10 else 'NOT met'})"
    )

    t, c = time.perf_counter(), time.process_time()
    peer = _peer(config, sim, rtol=args.rtol)
    peer_s, peer_cpu = time.perf_counter() - t, time.process_time() - c
    print(
        f"peer scipy solve_ivp RK45 (rtol {args.rtol:g}), free flight only ({peer['flight_s']:.1f} s, "
        f"{peer['rhs_calls']} derivative calls): {peer_s:.2f} s wall, {peer_cpu:.2f} s CPU -> ours is "
        f"{peer_cpu / best_cpu:.2f}x the peer's speed (CPU), for the whole flight with sensors"
    )
    d_land = math.hypot(
        peer["landing_north_m"] - ev["landing_north_m"], peer["landing_east_m"] - ev["landing_east_m"]
    )
    print(
        f"agreement: apogee {ev['apogee_m']:.2f} m vs peer {peer['apogee_m']:.2f} m "
        f"(Δ {ev['apogee_m'] - peer['apogee_m']:+.3f} m), "
        f"apogee time Δ {ev['apogee_s'] - peer['apogee_s']:+.4f} s, "
        f"landing time Δ {ev['landing_s'] - peer['landing_s']:+.3f} s, landing point Δ {d_land:.2f} m"
    )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
