"""The live, causal estimator: one sample in, at most one :class:`FlightState` out.

:class:`Estimator` holds the filter state (:func:`~estimator.eskf.filter_state.new_filter_state`,
as the headless run starts from) and one-row input and output columns, and hands each sample to
the kernels :func:`estimator.run.run` loops over — :func:`~estimator.eskf.output.imu_row`,
:func:`~estimator.eskf.step.gps_step`, :func:`~estimator.eskf.step.baro_step` — so live and
headless agree to the last bit.
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np

from estimator.config import EstimatorConfig
from estimator.eskf.columns import empty_gps, empty_imu, new_cursor, new_outputs, thrust_table
from estimator.eskf.filter_state import new_filter_state
from estimator.eskf.fuse_common import FuseResult
from estimator.eskf.memory import PHASES, counters, gps_origin_deg
from estimator.eskf.output import imu_row
from estimator.eskf.state_layout import BA_I, BG_I, SG_I
from estimator.eskf.step import baro_step, gps_step
from estimator.estimate import ROW_STATE, FlightEvents
from estimator.samples import BaroSample, GpsSample, ImuSample, Sample, SensorLog
from estimator.state import FlightState, Phase
from estimator.synthetic import synthetic_flight


def native_calls() -> list[tuple[Callable, tuple]]:
    """The kernels a live estimator calls from Python, with arguments of its types (for
    :mod:`estimator.native.build`)."""
    return Estimator(EstimatorConfig(axis="+x"))._kernel_calls()


class Estimator:
    """Causal flight estimator for live use (the ground station's worker process).

    Args:
        config: what is known about the flight; default: detect the axis, heading unknown.

    Example::

        est = Estimator(EstimatorConfig(axis="+x", launch_azimuth_deg=90.0))
        for sample in log.samples():
            state = est.step(sample)      # a FlightState per IMU sample once aligned
        print(est.events.apogee_m)
    """

    def __init__(self, config: EstimatorConfig | None = None) -> None:
        self.config = config or EstimatorConfig()
        if self.config.filter == "seed":
            raise ValueError(
                "Estimator: filter='seed' runs headless only (estimator.run.run); live filters: eskf, gyro"
            )
        self._state = new_filter_state(self.config)
        self._imu = empty_imu(1)
        self._gps = empty_gps(1)
        self._out = new_outputs(1, 1, 1)
        self._cursor = new_cursor()
        self._thrust = thrust_table(self.config)
        self._kernels: tuple[Callable, Callable, Callable] | None = None
        self.last_gps: list[FuseResult] = []
        """The last fix's fuse results (p_N, p_E, p_D, v_N, v_E, v_D)."""
        self.last_baro: FuseResult | None = None

    # --- checkpoints (the server's worker pickles the estimator) ---------------------------------
    def __getstate__(self) -> dict:
        state = dict(self.__dict__)
        del state["_thrust"]  # rebuilt from the config
        state["_kernels"] = None  # machine code: looked up again
        return state

    def __setstate__(self, state: dict) -> None:
        self.__dict__.update(state)
        self._thrust = thrust_table(self.config)

    def _kernel_calls(self) -> list[tuple[Callable, tuple]]:
        """imu_row, gps_step and baro_step with arguments of the types this estimator calls them with."""
        s, out = self._state, self._out
        return [
            (imu_row, (s, self._imu, 0, self._thrust, out, self._cursor)),
            (gps_step, (s, self._gps, 0, out.gps_fuse[0])),
            (baro_step, (s, 0.0, 0.0, out.baro_fuse[0])),
        ]

    def _compiled(self) -> tuple[Callable, Callable, Callable]:
        """imu_row, gps_step and baro_step compiled for this estimator's argument types, to call without
        a per-call type dispatch: for a named tuple holding record arrays (the memory, the params)
        numba's dispatch falls back to Python and costs ~20 µs a call, more than the filter step itself.
        The build's functions (:mod:`estimator.native`) when it has them, else numba's. The arguments
        keep their types (the estimator owns its arrays and passes floats as floats)."""
        if self._kernels is None:
            calls = self._kernel_calls()
            native = [getattr(kernel, "compiled_for", lambda _: None)(args) for kernel, args in calls]
            if all(f is not None for f in native):
                self._kernels = tuple(native)
            else:
                import numba

                typed = [(kernel, tuple(map(numba.typeof, args))) for kernel, args in calls]
                self._kernels = tuple(kernel.compile(types) for kernel, types in typed)
        return self._kernels

    @classmethod
    def warm_up(cls, config: EstimatorConfig | None = None, log: SensorLog | None = None) -> None:
        """Run a throwaway estimator over a short synthetic flight (every phase), so that every
        numba kernel is loaded from its cache (or compiled) before the first real sample: the
        station's worker does this before it reports ready, and a replay's clock waits for it.

        Only ``config.filter`` is taken from ``config``: the synthetic flight's nose is +x.
        """
        warm_config = EstimatorConfig(axis="+x", filter=(config or EstimatorConfig()).filter)
        est = cls(warm_config)
        for sample in (log or synthetic_flight(pad_s=1.0, burn_s=1.0)).samples():
            est.step(sample)

    # --- the one entry point -------------------------------------------------------------------
    def step(self, sample: Sample) -> FlightState | None:
        """Feed one sample (vehicle-time order); returns the state after an IMU sample once aligned."""
        if isinstance(sample, ImuSample):
            return self._imu_sample(sample)
        if isinstance(sample, GpsSample):
            self._gps_sample(sample)
            return None
        if isinstance(sample, BaroSample):
            self._baro_sample(sample)
            return None
        raise ValueError(
            f"Estimator.step: expected ImuSample, GpsSample or BaroSample, got {type(sample).__name__}"
        )

    # --- per sensor ------------------------------------------------------------------------------
    def _imu_sample(self, s: ImuSample) -> FlightState | None:
        imu = self._imu
        imu.time_s[0] = s.time_s
        imu.accel_mps2[0] = s.accel_mps2
        imu.gyro_rps[0] = s.gyro_rps
        imu.mag_gauss[0] = s.mag_gauss
        if self._compiled()[0](self._state, imu, 0, self._thrust, self._out, self._cursor) != ROW_STATE:
            return None
        return self._flight_state()

    def _gps_sample(self, s: GpsSample) -> None:
        g = self._gps
        g.time_s[0] = s.time_s
        g.lat_deg[0] = s.lat_deg
        g.lon_deg[0] = s.lon_deg
        g.alt_m[0] = s.alt_m
        g.vel_ned_mps[0] = s.vel_ned_mps
        g.fix_type[0] = s.fix_type
        g.satellites[0] = s.satellites
        g.h_acc_m[0] = s.h_acc_m
        g.v_acc_m[0] = s.v_acc_m
        g.vel_acc_mps[0] = s.vel_acc_mps
        res = self._out.gps_fuse[0]
        self._compiled()[1](self._state, g, 0, res)
        self.last_gps = [FuseResult.from_row(r) for r in res]

    def _baro_sample(self, s: BaroSample) -> None:
        res = self._out.baro_fuse[0]
        self._compiled()[2](self._state, float(s.time_s), float(s.pressure_pa), res)
        self.last_baro = FuseResult.from_row(res)

    def _flight_state(self) -> FlightState:
        """The FlightState of output row 0 (and the bias-corrected IMU of the sample)."""
        out = self._out
        x = self._state.x
        axis = self._state.axis_b
        f_b = self._imu.accel_mps2[0] - x[BA_I : BA_I + 3]
        w_b = self._imu.gyro_rps[0] - x[BG_I : BG_I + 3]
        w_b = w_b - x[SG_I] * float(axis @ w_b) * axis
        pred = out.predicted[0]
        pred_land = None
        if math.isfinite(pred[2]) and math.isfinite(pred[3]):
            pred_land = (float(pred[2]), float(pred[3]))
        return FlightState(
            time_s=float(self._imu.time_s[0]),
            q_nb=out.q[0].copy(),
            pos_ned_m=out.pos[0].copy(),
            vel_ned_mps=out.vel[0].copy(),
            phase=PHASES[int(out.phase[0])],
            tilt_deg=math.degrees(out.tilt[0, 0]),
            tilt_sigma_deg=math.degrees(out.tilt[0, 1]),
            accel_body_mps2=f_b,
            gyro_body_rps=w_b,
            predicted_apogee_m=float(pred[0]),
            predicted_apogee_s=float(pred[1]),
            predicted_landing_ne_m=pred_land,
            seed_accel_mps2=float(out.seed[0, 0]),
        )

    # --- what the server shows -------------------------------------------------------------------
    @property
    def events(self) -> FlightEvents:
        """The events so far (liftoff, burnouts, apogee, deployments, landing)."""
        return FlightEvents.from_memory(self._state.mem)

    @property
    def phase(self) -> Phase:
        return PHASES[int(self._state.mem[0]["phase"])]

    @property
    def aligned(self) -> bool:
        return bool(self._state.mem[0]["aligned"])

    @property
    def attitude_available(self) -> bool:
        """False while the gyro has never changed its reading (axial-only IMU, dead or stuck gyro):
        altitude and phases stand, the attitude is the pad's (see :attr:`Estimate.attitude_available`)."""
        return bool(self._state.mem[0]["gyro_moved"])

    @property
    def rocket_axis_b(self) -> np.ndarray:
        """The rocket axis in the body frame (configured, or detected at alignment; zeros before)."""
        return self._state.axis_b.copy()

    @property
    def counters(self) -> dict[str, int]:
        """Bad-input and fusion counters (NaN samples, time going backwards, gaps, rejected fixes …)."""
        return counters(self._state.mem)

    @property
    def origin_deg(self) -> tuple[float, float, float] | None:
        """The pad: the GNSS origin of the local NED frame (lat °, lon °, alt m MSL), None before a fix."""
        return gps_origin_deg(self._state.mem)

    @property
    def max_altitude_m(self) -> float:
        v = float(self._state.mem[0]["max_alt_m"])
        return v if math.isfinite(v) else 0.0

    @property
    def covariance(self) -> np.ndarray:
        """A copy of the error covariance P (NE × NE, :mod:`estimator.eskf.state_layout`)."""
        return self._state.P.copy()

    @property
    def nominal_state(self) -> np.ndarray:
        """A copy of the nominal state x (NX, :mod:`estimator.eskf.state_layout`)."""
        return self._state.x.copy()
