"""Estimator accuracy: a Monte Carlo of simulated flights, the flight estimator beside the seed's
filter as written, gyro-only integration, and ahrs's EKF and Madgwick as peers.

Flights: presets × seeds × IMU 100/400 Hz × wind (×0, ×1, ×2 of the preset's) × mounting +x/+z,
2 s on the pad, recovery cut short (a small drogue, no main) to keep the run short. Metrics,
liftoff → apogee against the simulator's truth: tilt error RMS / max, full attitude error
RMS / max, rocket-axis pointing error at apogee, apogee altitude and time error, landing error,
and the attitude NEES (δθᵀ P⁻¹ δθ, mean; 3 = consistent). The landing error is also measured with
the launch azimuth withheld (``land m, no az``: the headless estimate as for a flight computer whose
log says nothing of the rail's direction — the heading then comes from GPS, or never, and the
horizontal channel is GPS-driven; see estimator/eskf/fuse_gps.py).

Peers get what they can use: the IMU (the accelerometer negated, as ahrs expects gravity, not
specific force), 1/Δt, and the same pad attitude as a start (q0), so the comparison is the
filter, not the alignment.

The **real-world set** (issue 13): 20 flights of the same presets, each with the day, the static
port, the GPS, the IMU and the telemetry drawn at random from what real flights show
(replay/sim/real_world.py: ISA ± 30 K, other lapse rates and pad pressures, a transonic static-port
error, GPS lock loss, latency and outliers, a clipping low-g accelerometer beside a high-g one, a
turned IMU board, a magnetometer, rows at 20–100 Hz with jitter and gaps), fixed seeds. Both sets
report the headless estimate and the live (causal) filter side by side: tilt RMS / max liftoff →
apogee, pointing at apogee, apogee altitude (% of the geometric truth) and time.

Run: ``python -m bench estimator_accuracy`` (``--quick`` for 8 flights of each set; ``--set today``
or ``--set real-world`` for one). PNGs go to bench/out/.
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

from estimator.eskf.alignment import initial_attitude
from estimator.estimate import Estimate
from estimator.math import quaternion as quat
from estimator.run import run
from replay.estimate import estimator_config_from_rocket
from replay.sim.real_world import SIM_IMU_RATE_HZ, real_world
from replay.sim.rocket_config import load_preset
from replay.sim.simulate import SimulatedFlight, simulate

OUT = Path(__file__).resolve().parent / "out"
PRESETS = ("high-power", "two-stage", "gentle", "model")
VARIANTS = (  # (imu rate, axis, wind scale)
    (100.0, "+x", 1.0),
    (400.0, "+z", 1.0),
    (100.0, "+z", 2.0),
    (400.0, "+x", 2.0),
    (100.0, "+x", 0.0),
)
METHODS = ("eskf", "eskf-causal", "seed", "gyro", "ahrs-EKF", "Madgwick")
"""eskf = the headless estimate (hindsight pass); eskf-causal = the live filter (one causal pass)."""


def flights(quick: bool) -> list[tuple[str, int, float, str, float]]:
    out = []
    for p_i, preset in enumerate(PRESETS):
        for v_i, (rate, axis, wind) in enumerate(VARIANTS[: 2 if quick else len(VARIANTS)]):
            out.append((preset, 100 + 10 * p_i + v_i, rate, axis, wind))
    return out


def _bench_config(preset: str, wind: float):
    cfg = load_preset(preset)
    return replace(
        cfg,
        recovery=replace(cfg.recovery, drogue_cd_area_m2=0.02, main_cd_area_m2=0.0, landed_time_s=3.0),
        wind=replace(
            cfg.wind, speed_mps=cfg.wind.speed_mps * wind, gust_sigma_mps=cfg.wind.gust_sigma_mps * wind
        ),
    )


def make_flight(preset: str, seed: int, rate: float, axis: str, wind: float) -> SimulatedFlight:
    return simulate(_bench_config(preset, wind), seed=seed, imu_rate_hz=rate, pad_time_s=2.0, axis=axis)


REAL_WORLD_AXES = ("+x", "+z", "-y", "+x", "-z")
REAL_WORLD_METHODS = ("eskf", "eskf-causal")


def real_world_flights(quick: bool) -> list[tuple[str, int, float, str, float]]:
    """(preset, seed, rate, axis, wind) of the real-world set: the seed also seeds the draw."""
    n = 2 if quick else 5
    return [
        (preset, 500 + 10 * p_i + k, SIM_IMU_RATE_HZ, REAL_WORLD_AXES[k], 1.0 + 0.5 * (k % 3))
        for p_i, preset in enumerate(PRESETS)
        for k in range(n)
    ]


def make_real_world_flight(preset: str, seed: int, rate: float, axis: str, wind: float) -> SimulatedFlight:
    cfg = real_world(_bench_config(preset, wind), np.random.default_rng(seed))
    return simulate(cfg, seed=seed, imu_rate_hz=rate, pad_time_s=2.0, axis=axis)


def _nose(q: np.ndarray, axis_b: np.ndarray) -> np.ndarray:
    return quat.rotate(q, np.broadcast_to(axis_b, (len(q), 3)))


def _tilt_deg(q: np.ndarray, axis_b: np.ndarray) -> np.ndarray:
    return np.degrees(np.arccos(np.clip(-_nose(q, axis_b)[:, 2], -1.0, 1.0)))


def peers(sim: SimulatedFlight, q0: np.ndarray, stop: int) -> dict[str, np.ndarray]:
    """ahrs EKF and Madgwick attitudes (q_nb) from the first sample to ``stop``."""
    import ahrs

    log = sim.log
    gyr = log.gyro_rps[:stop]
    acc = -log.accel_mps2[:stop]
    freq = 1.0 / float(np.median(np.diff(log.imu_time_s)))
    out = {}
    out["ahrs-EKF"] = ahrs.filters.EKF(gyr=gyr, acc=acc, frequency=freq, frame="NED", q0=q0).Q
    out["Madgwick"] = ahrs.filters.Madgwick(gyr=gyr, acc=acc, frequency=freq, q0=q0).Q
    return out


def evaluate(sim: SimulatedFlight, methods: tuple[str, ...] = METHODS) -> dict[str, dict[str, float]]:
    tr = sim.truth
    ev = tr.events
    cfg = estimator_config_from_rocket(sim.config, axis=None)
    cfg = replace(cfg, axis=None)
    results: dict[str, dict[str, float]] = {}
    sel = (tr.time_s >= ev["liftoff_s"]) & (tr.time_s <= ev["apogee_s"])
    i_apo = int(np.searchsorted(tr.time_s, ev["apogee_s"]))
    tilt_true = tr.tilt_deg()
    axis_true = tr.rocket_axis_b
    estimates: dict[str, Estimate] = {}
    attitudes: dict[str, np.ndarray] = {}
    for method in [m for m in ("eskf", "eskf-causal", "seed", "gyro") if m in methods]:
        kind = "eskf" if method == "eskf-causal" else method
        est = run(sim.log, config=replace(cfg, filter=kind), hindsight=method == "eskf")
        estimates[method] = est
        attitudes[method] = est.q_nb
    pad = slice(0, int(np.searchsorted(tr.time_s, ev["liftoff_s"])))
    f_pad = sim.log.accel_mps2[pad][-100:].mean(axis=0)
    q0, _ = initial_attitude(f_pad, axis_true, launch_azimuth_deg=cfg.launch_azimuth_deg)
    if "Madgwick" in methods:
        attitudes.update(peers(sim, q0, i_apo + 1))
    for method in methods:
        q = attitudes[method]
        m = min(len(q), len(tr.time_s))
        s = sel[:m]
        axis = estimates[method].rocket_axis_b if method in estimates else axis_true
        tilt_err = np.abs(_tilt_deg(q[:m], axis) - tilt_true[:m])[s]
        att_err = np.degrees(quat.angle_between(tr.q_nb[:m], q[:m]))[s]
        point = float(
            np.degrees(
                math.acos(
                    np.clip(
                        _nose(q[i_apo : i_apo + 1], axis)[0]
                        @ _nose(tr.q_nb[i_apo : i_apo + 1], axis_true)[0],
                        -1,
                        1,
                    )
                )
            )
        )
        r = {
            "tilt_rms_deg": float(np.sqrt(np.mean(tilt_err**2))),
            "tilt_max_deg": float(tilt_err.max()),
            "att_rms_deg": float(np.sqrt(np.mean(att_err**2))),
            "att_max_deg": float(att_err.max()),
            "point_apogee_deg": point,
        }
        if method in estimates:
            est = estimates[method]
            r["apogee_m_err"] = _err(est.events.apogee_m, ev["apogee_m"])
            r["apogee_pct_err"] = 100.0 * r["apogee_m_err"] / ev["apogee_m"]
            r["apogee_s_err"] = _err(est.events.apogee_s, ev["apogee_s"])
            r["liftoff_s_err"] = _err(est.events.liftoff_s, ev["liftoff_s"])
            r["landing_m_err"] = _landing_error(est, ev)
            if method.startswith("eskf"):
                dq = quat.multiply(tr.q_nb, quat.conjugate(est.q_nb))
                e = quat.log(dq)[sel]
                cov = est.attitude_cov_rad2[sel]
                nees = np.einsum("ni,nij,nj->n", e, np.linalg.inv(cov), e)
                r["nees_mean"] = float(np.mean(nees))
        results[method] = r
    if methods == METHODS:
        results["eskf"]["landing_m_err_noaz"] = _landing_error(
            run(sim.log, config=replace(cfg, launch_azimuth_deg=None)), ev
        )
    results["_series"] = {
        "time": tr.time_s,
        "tilt_true": tilt_true,
        "q": attitudes,
        "sel": sel,
        "axis": axis_true,
    }
    return results


def _landing_error(est: Estimate, ev: dict) -> float:
    """Horizontal distance between the estimated and the true landing point (m); NaN if either is missing."""
    if est.events.landing_s is None or ev["landing_s"] is None:
        return math.nan
    return math.hypot(
        est.events.landing_north_m - ev["landing_north_m"], est.events.landing_east_m - ev["landing_east_m"]
    )


def _err(got: float | None, want: float | None) -> float:
    return math.nan if got is None or want is None else float(got - want)


def _fmt(v: float, width: int = 8, prec: int = 2) -> str:
    return f"{v:{width}.{prec}f}" if math.isfinite(v) else f"{'—':>{width}}"


def _run_set(name: str, plan, make, methods) -> list:
    rows = []
    t0 = time.perf_counter()
    for k, (preset, seed, rate, axis, wind) in enumerate(plan):
        sim = make(preset, seed, rate, axis, wind)
        res = evaluate(sim, methods)
        rows.append(((preset, seed, rate, axis, wind), res))
        e = res["eskf"]
        print(
            f"[{name} {k + 1:2d}/{len(plan)}] {preset:10s} seed {seed} {rate:3.0f} Hz {axis} "
            f"wind×{wind:.1f}: "
            f"eskf tilt rms {e['tilt_rms_deg']:.3f}° max {e['tilt_max_deg']:.3f}°, "
            f"pointing {e['point_apogee_deg']:.2f}°, apogee {e['apogee_pct_err']:+.3f} % "
            f"{e['apogee_s_err']:+.3f} s  ({time.perf_counter() - t0:.0f} s)",
            file=sys.stderr,
            flush=True,
        )
    return rows


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(prog="python -m bench estimator_accuracy")
    parser.add_argument("--quick", action="store_true", help="8 flights of each set instead of 20")
    parser.add_argument("--set", choices=("both", "today", "real-world"), default="both")
    args = parser.parse_args(argv or [])
    sets = {}
    if args.set in ("both", "today"):
        sets["today"] = _run_set("today", flights(args.quick), make_flight, METHODS)
        _print_tables(sets["today"])
        _plots(sets["today"])
    if args.set in ("both", "real-world"):
        sets["real-world"] = _run_set(
            "real-world", real_world_flights(args.quick), make_real_world_flight, REAL_WORLD_METHODS
        )
        _print_per_flight(sets["real-world"], "real-world set")
    print(side_by_side(sets))


SIDE_BY_SIDE = (
    ("tilt_rms_deg", "tilt RMS °", False),
    ("tilt_max_deg", "tilt max °", False),
    ("point_apogee_deg", "point@apo °", False),
    ("apogee_pct_err", "apogee %", True),
    ("apogee_s_err", "apogee s", True),
)


def side_by_side(sets: dict[str, list]) -> str:
    """Each set, headless (eskf) and live (eskf-causal): median / worst of every metric."""
    head = f"{'set':12s} {'estimate':9s}" + "".join(f"{label:>20s}" for _, label, _ in SIDE_BY_SIDE)
    lines = ["", "Headless and live, liftoff → apogee (median / worst |error|)", head]
    for name, rows in sets.items():
        for method, label in (("eskf", "headless"), ("eskf-causal", "live")):
            cells = []
            for key, _, signed in SIDE_BY_SIDE:
                vals = np.array([r[method][key] for _, r in rows], dtype=float)
                vals = np.abs(vals) if signed else vals
                vals = vals[np.isfinite(vals)]
                cells.append(f"{np.median(vals):9.3f} / {np.max(vals):8.3f}" if len(vals) else "—")
            lines.append(f"{name:12s} {label:9s}" + "".join(f"{c:>20s}" for c in cells))
        lines.append(f"{'':12s} ({len(rows)} flights)")
    return "\n".join(lines)


def _print_per_flight(rows, title: str) -> None:
    print(f"\nPer flight, {title}: headless | live")
    print(
        f"{'preset':10s} {'seed':>4s} {'axis':>4s} "
        + " | ".join(
            f"{'tiltRMS':>8s} {'tiltMax':>8s} {'point':>7s} {'apo%':>8s} {'apo s':>7s}" for _ in range(2)
        )
    )
    for (preset, seed, _rate, axis, _wind), r in rows:
        cells = []
        for method in ("eskf", "eskf-causal"):
            e = r[method]
            cells.append(
                f"{_fmt(e['tilt_rms_deg'], 8, 3)} {_fmt(e['tilt_max_deg'], 8, 3)} "
                f"{_fmt(e['point_apogee_deg'], 7)} {_fmt(e['apogee_pct_err'], 8, 3)} "
                f"{_fmt(e['apogee_s_err'], 7, 3)}"
            )
        print(f"{preset:10s} {seed:4d} {axis:>4s} " + " | ".join(cells))


def _print_tables(rows) -> None:
    metrics = [
        ("tilt_rms_deg", "tilt RMS °"),
        ("tilt_max_deg", "tilt max °"),
        ("att_rms_deg", "att RMS °"),
        ("att_max_deg", "att max °"),
        ("point_apogee_deg", "point@apo °"),
    ]
    print(f"\nEstimator accuracy, liftoff → apogee, {len(rows)} simulated flights (median / worst)")
    print(f"{'method':10s}" + "".join(f"{label:>22s}" for _, label in metrics))
    for method in METHODS:
        cells = []
        for key, _ in metrics:
            vals = np.array([r[method][key] for _, r in rows])
            cells.append(f"{np.median(vals):10.2f} / {np.max(vals):9.2f}")
        print(f"{method:10s}" + "".join(f"{c:>22s}" for c in cells))
    print("\nTrajectory and events (median / worst |error|)")
    tkeys = [
        ("apogee_pct_err", "apogee %"),
        ("apogee_s_err", "apogee s"),
        ("liftoff_s_err", "liftoff s"),
        ("landing_m_err", "landing m"),
    ]
    print(f"{'method':10s}" + "".join(f"{label:>22s}" for _, label in tkeys) + f"{'NEES mean':>14s}")
    for method in ("eskf", "eskf-causal", "seed", "gyro"):
        cells = []
        for key, _ in tkeys:
            vals = np.abs(np.array([r[method][key] for _, r in rows]))
            vals = vals[np.isfinite(vals)]
            cells.append(f"{np.median(vals):10.3f} / {np.max(vals):9.3f}" if len(vals) else "—")
        nees = [r[method].get("nees_mean", math.nan) for _, r in rows]
        nees_txt = f"{np.median(nees):10.2f}" if method.startswith("eskf") else "—"
        print(f"{method:10s}" + "".join(f"{c:>22s}" for c in cells) + f"{nees_txt:>14s}")
    noaz = np.array([r["eskf"]["landing_m_err_noaz"] for _, r in rows])
    noaz = noaz[np.isfinite(noaz)]
    if len(noaz):
        print(
            f"eskf, launch azimuth withheld: landing m {np.median(noaz):.3f} / {np.max(noaz):.3f} "
            f"(median / worst of {len(noaz)} flights)"
        )
    print("\nPer flight, eskf")
    print(
        f"{'preset':10s} {'seed':>4s} {'Hz':>4s} {'axis':>4s} {'wind':>4s} {'tiltRMS':>8s} {'tiltMax':>8s} "
        f"{'point':>8s} {'att':>8s} {'apo%':>8s} {'apo s':>8s} {'land m':>8s} {'no az':>8s} {'NEES':>8s}"
    )
    for (preset, seed, rate, axis, wind), r in rows:
        e = r["eskf"]
        print(
            f"{preset:10s} {seed:4d} {rate:4.0f} {axis:>4s} {wind:4.0f} {_fmt(e['tilt_rms_deg'], 8, 3)} "
            f"{_fmt(e['tilt_max_deg'], 8, 3)} {_fmt(e['point_apogee_deg'])} {_fmt(e['att_max_deg'])} "
            f"{_fmt(e['apogee_pct_err'], 8, 3)} {_fmt(e['apogee_s_err'], 8, 3)} "
            f"{_fmt(e['landing_m_err'], 8, 1)} {_fmt(e['landing_m_err_noaz'], 8, 1)} {_fmt(e['nees_mean'])}"
        )
    goals = {
        "tilt RMS <= 0.5°": all(r["eskf"]["tilt_rms_deg"] <= 0.5 for _, r in rows),
        "tilt max <= 1°": all(r["eskf"]["tilt_max_deg"] <= 1.0 for _, r in rows),
        "pointing at apogee <= 2°": all(r["eskf"]["point_apogee_deg"] <= 2.0 for _, r in rows),
        "apogee within 1 %": all(abs(r["eskf"]["apogee_pct_err"]) <= 1.0 for _, r in rows),
        "apogee time within 0.1 s": all(abs(r["eskf"]["apogee_s_err"]) <= 0.1 for _, r in rows),
    }
    print(
        "\nGoals (every flight): " + ", ".join(f"{k}: {'met' if v else 'NOT met'}" for k, v in goals.items())
    )


def _plots(rows) -> None:
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:
        print("(matplotlib not available: no plots)")
        return
    OUT.mkdir(parents=True, exist_ok=True)
    (preset, seed, rate, axis, wind), res = rows[0]
    s = res["_series"]
    fig, ax = plt.subplots(figsize=(9, 4.5))
    t = s["time"]
    for method in METHODS:
        q = s["q"][method]
        m = min(len(q), len(t))
        ax_b = s["axis"]
        err = np.abs(_tilt_deg(q[:m], ax_b) - s["tilt_true"][:m])
        sel = s["sel"][:m]
        ax.semilogy(t[:m][sel], np.maximum(err[sel], 1e-3), label=method)
    ax.set_xlabel("vehicle time (s)")
    ax.set_ylabel("tilt error (°)")
    ax.set_title(f"tilt error liftoff → apogee: {preset}, {rate:.0f} Hz, axis {axis}")
    ax.legend()
    ax.grid(True, which="both", alpha=0.3)
    path = OUT / "estimator_tilt_error.png"
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    print(f"plot: {path}")


if __name__ == "__main__":
    main(sys.argv[1:])
