"""Compile the estimator's numba kernels before they are first needed: ``python -m estimator.warmup``.

numba compiles a kernel at its first call and caches the machine code on disk (see
``estimator/__init__.py``: one cache folder per version of the sources). On a fresh checkout that
first call costs most of a minute (measured: the first state of ``apogee demo`` 55 s after start,
6 s once cached), and it would fall on the first thing that calls it. The project's set-up
(``make warm``) runs this once, with ``APOGEE_NATIVE=0`` so that numba compiles even when the
kernels' ahead-of-time build (:mod:`estimator.native`) exists: the build covers the calls the
project makes (the headless run, the live estimator, est.csv), numba's cache the rest (the tests'
calls of the pure forms, other argument types, the seed filter).

It runs the estimator the three ways the project does — headless with hindsight
(:func:`estimator.run.run`), live (:class:`estimator.filter.Estimator`), and the seed's filter —
over a short synthetic vertical flight that reaches every phase: pad, boost, coast, apogee,
drogue."""

from __future__ import annotations

import sys
import time

from estimator.config import EstimatorConfig
from estimator.filter import Estimator
from estimator.run import run
from estimator.synthetic import synthetic_flight


def warm_up(report=print) -> float:
    """Run every estimator path once over :func:`synthetic_flight`; returns the seconds it took."""
    t0 = time.perf_counter()
    log = synthetic_flight()
    config = EstimatorConfig(axis="+x")

    for name, go in (
        ("headless, with hindsight", lambda: run(log, config=config)),
        ("seed filter", lambda: run(log, config=EstimatorConfig(axis="+x", filter="seed"))),
        ("live", lambda: Estimator.warm_up(config, log)),
    ):
        t = time.perf_counter()
        go()
        report(f"  estimator warm-up: {name} compiled and run in {time.perf_counter() - t:.1f} s")
    return time.perf_counter() - t0


def main() -> int:
    print(
        "estimator warm-up: compiling its kernels unless this version of the sources already is …", flush=True
    )
    seconds = warm_up(lambda line: print(line, flush=True))
    print(f"estimator ready ({seconds:.1f} s)", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
