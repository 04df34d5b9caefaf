"""estimator.native: the kernels compiled ahead of time give the JIT's results to the bit, without numba.

Each side runs in its own process (a process either uses the build or numba, decided at import):
``APOGEE_NATIVE=0`` is numba's JIT, the default uses the build. A simulated flight (``apogee
simulate``) is estimated both ways, headless with hindsight (``apogee estimate``: est.csv and the
events file compared byte for byte) and live (every FlightState and the final covariance compared
as float64 bytes); the process using the build must never import numba or llvmlite.
"""

from __future__ import annotations

import hashlib
import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from estimator import native

APOGEE = Path(sys.executable).with_name("apogee")

_LIVE = """
import hashlib, json, sys
import numpy as np
from replay.mavio.decode import read_sensor_log
from estimator.config import EstimatorConfig
from estimator.filter import Estimator
log = read_sensor_log(sys.argv[1])
est = Estimator(EstimatorConfig())
digest = hashlib.sha1()
n = 0
for sample in log.samples():
    state = est.step(sample)
    if state is not None:
        n += 1
        for v in (state.q_nb, state.pos_ned_m, state.vel_ned_mps, state.accel_body_mps2, state.gyro_body_rps):
            digest.update(np.asarray(v, dtype=np.float64).tobytes())
        digest.update(np.array([state.tilt_deg, state.predicted_apogee_m, state.seed_accel_mps2]).tobytes())
        digest.update(state.phase.value.encode())
digest.update(est.covariance.tobytes())
print(json.dumps({"states": n, "digest": digest.hexdigest(), "counters": est.counters,
                  "numba": sorted(m for m in ("numba", "llvmlite") if m in sys.modules)}))
"""


@pytest.fixture(scope="module")
def build() -> native.NativeKernels:
    """The build for these sources (made here if ``make`` has not made it: about a minute)."""
    if native.find() is None:
        subprocess.run([sys.executable, "-m", "estimator.native.build"], check=True, timeout=900)
    found = native.find()
    assert found is not None, "python -m estimator.native.build made no usable build"
    return found


@pytest.fixture(scope="module")
def flight(tmp_path_factory) -> Path:
    folder = tmp_path_factory.mktemp("native")
    tlog = folder / "flight.tlog"
    cmd = [str(APOGEE), "simulate", "--out", str(tlog), "--truth", str(folder / "truth.csv")]
    subprocess.run([*cmd, "--pad-time", "20", "--seed", "7", "--quiet"], check=True, timeout=300)
    return tlog


def _env(use_build: bool) -> dict[str, str]:
    env = dict(os.environ)
    env.pop(native.ENV_SWITCH, None)
    if not use_build:
        env[native.ENV_SWITCH] = "0"
    return env


def test_the_build_holds_the_kernels_python_calls(build: native.NativeKernels) -> None:
    assert {
        "estimator.run:run_kernel",
        "estimator.eskf.output:imu_row",
        "estimator.eskf.step:gps_step",
        "estimator.eskf.step:baro_step",
        "replay.csv_text:_rows_kernel",
    } <= build.names


def test_headless_estimate_with_the_build_is_the_jit_estimate_byte_for_byte(build, flight, tmp_path) -> None:
    outputs = {}
    for use_build in (True, False):
        out = tmp_path / f"est-{use_build}.csv"
        subprocess.run(
            [str(APOGEE), "estimate", str(flight), "--out", str(out)],
            check=True,
            timeout=600,
            env=_env(use_build),
            capture_output=True,
        )
        outputs[use_build] = (out.read_bytes(), out.with_suffix(".events.json").read_bytes())
    assert len(outputs[True][0].splitlines()) > 1000, "a flight's worth of rows"
    assert hashlib.sha1(outputs[True][0]).digest() == hashlib.sha1(outputs[False][0]).digest()
    assert outputs[True][1] == outputs[False][1]


def test_live_estimator_with_the_build_is_the_jit_estimator_bit_for_bit_and_never_imports_numba(
    build, flight
) -> None:
    results = {}
    for use_build in (True, False):
        done = subprocess.run(
            [sys.executable, "-c", _LIVE, str(flight)],
            check=True,
            timeout=600,
            env=_env(use_build),
            capture_output=True,
            text=True,
        )
        results[use_build] = json.loads(done.stdout.splitlines()[-1])
    native_run, jit_run = results[True], results[False]
    assert native_run["states"] > 1000
    assert native_run["numba"] == [], "the build's process imported numba"
    assert jit_run["numba"] == ["llvmlite", "numba"]
    assert native_run["digest"] == jit_run["digest"]
    assert native_run["counters"] == jit_run["counters"]


def test_argument_spec_tells_apart_what_numba_types_apart() -> None:
    a = np.zeros((3, 2))
    assert native.argument_spec(a) != native.argument_spec(a.T), "C and F layouts"
    assert native.argument_spec(a) != native.argument_spec(a[:, :1]), "a strided view"
    assert native.argument_spec(a) != native.argument_spec(a.astype(np.float32))
    rec = np.zeros(1, dtype=[("x", np.float64), ("y", np.int64)])
    other = np.zeros(1, dtype=[("y", np.int64), ("x", np.float64)])
    assert native.argument_spec(rec) != native.argument_spec(other), "record fields and offsets"
    assert native.argument_spec(1) != native.argument_spec(1.0)
    assert native.argument_spec((a, 1.0)) != native.argument_spec((a, 1.0, 1.0))
    assert native.argument_spec(object()) is None and native.argument_spec((a, object())) is None


def test_a_stale_or_switched_off_build_is_never_used(build, tmp_path, monkeypatch) -> None:
    import shutil

    copy = tmp_path / "native-copy"
    shutil.copytree(native.build_dir(), copy)
    monkeypatch.setattr(native, "build_dir", lambda: copy)
    assert native.find() is not None, "the copy is a build for these sources"
    manifest = json.loads((copy / native.MANIFEST).read_text())

    def with_manifest(change) -> native.NativeKernels | None:
        edited = json.loads(json.dumps(manifest))
        change(edited)
        (copy / native.MANIFEST).write_text(json.dumps(edited))
        return native.find()

    assert with_manifest(lambda m: m["sources"].update({"replay/csv_text.py": "0" * 40})) is None
    assert with_manifest(lambda m: m["toolchain"].update(numba="0.0.0")) is None
    assert with_manifest(lambda m: None) is not None
    monkeypatch.setenv(native.ENV_SWITCH, "0")
    assert native.find() is None


def test_every_kernel_takes_its_decorator_from_estimator_jit() -> None:
    """A module decorating with numba's own njit would import numba in every process, and its kernels,
    compiled by numba where the build is in use, could not call the build's kernels (numba cannot type
    an :class:`estimator.jit.Kernel`): the decorator comes from estimator.jit, numba is imported only
    by it, by the build, lazily by the live estimator's fallback and by the cache's set-up when numba
    is already in."""
    import ast

    repo = Path(__file__).resolve().parents[2]
    allowed = {f"estimator/{name}" for name in ("__init__.py", "jit.py", "filter.py", "native/build.py")}
    bad = []
    for path in sorted([*(repo / "estimator").rglob("*.py"), *(repo / "replay").rglob("*.py")]):
        rel = path.relative_to(repo).as_posix()
        for node in ast.walk(ast.parse(path.read_text(), filename=rel)):
            names = []
            if isinstance(node, ast.Import):
                names = [alias.name for alias in node.names]
            elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
                names = [node.module]
            if any(name.split(".")[0] == "numba" for name in names) and rel not in allowed:
                bad.append(f"{rel}:{node.lineno}")
    assert not bad, (
        "numba imported outside estimator.jit (use `from estimator.jit import njit`): " + ", ".join(bad)
    )
